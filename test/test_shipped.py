"""What ships with the package and the repository: default models and the recordings in bags/."""

from pathlib import Path

import pytest

from chute_mapper.bag.recorded import read_days
from chute_mapper.learning.model_io import load_model, resolve_model
from chute_mapper.learning.training.offline import load_recorded

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", ["simplified", "large_scale"])
def test_the_default_models_are_drmarl_fit_their_floor_and_say_how_they_were_chosen(request, name):
    sc = request.getfixturevalue(name)
    m = load_model(resolve_model("default", name), sc.config.floor)
    mf = m.manifest
    assert mf.kind == "vdn" and mf.algo == "drmarl" and mf.group_selection in ("cb", "cb_online", "exhaustive")
    assert mf.scenario_digest == sc.config.digest()
    shipped = mf.extra["shipped"]
    if "selection" in shipped:  # chosen by the shipping rule among candidates on validation days
        rows = shipped["selection"]["candidates"]
        chosen = next(r for r in rows if r["path"] == shipped["copied_from"])
        pool = ([r for r in rows if r.get("beats_every_tuned_rule")] or [r for r in rows if r["beats_tuned_reactive"]]
                or rows)
        assert (chosen["worst"], chosen["mean"]) == min((r["worst"], r["mean"]) for r in pool)
        # the report that trains the candidates: the levers' runs (large floor), the results report's (simplified)
        report = {"large_scale": "chute_mapper.reports.levers", "simplified": "chute_mapper.reports.results"}[name]
        assert report in shipped["reproduce"]
        assert all(r["path"].startswith("runs/levers/" if name == "large_scale" else "runs/report/") for r in rows)
    else:
        assert shipped["reproduce"].startswith("chute-mapper train --algo drmarl --group-selection cb")
    assert mf.evaluation["mean_recirculation_rate"] > 0
    assert (resolve_model("default", name) / "weights.safetensors").stat().st_size < 200_000


def test_the_shipped_bags_are_small_and_readable():
    total = sum(f.stat().st_size for f in (ROOT / "bags").rglob("*") if f.is_file())
    assert total < 20 * 2**20
    demo = read_days(ROOT / "bags" / "demo")
    assert len(demo) == 1 and demo[0].metrics["group"] == 21 and demo[0].metrics["fallback_steps"] == 0


def test_training_from_the_history_bags_finds_the_21_groups_again(large_scale):
    data = load_recorded(ROOT / "bags" / "history", strict=True)
    assert data.scenario.groups.labels == large_scale.groups.labels
    assert len(data.days) == 42 and sorted(set(data.day_groups)) == list(range(21))
