"""The shift monitor's commands (issue 11): evaluate --guard / --out-of-set, shift BAG, shift-calibrate, and what
train --from-bags says about the recorded days and keeps in the model."""

import datetime as dt
import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from chute_mapper.cli import _recorded_days_against_default, main
from chute_mapper.learning.model_io import read_manifest, resolve_model
from chute_mapper.learning.monitor_io import CALIBRATION_FILE, GROUPS_FILE, model_groups
from test_topics_and_offline import record_days

ROOT = Path(__file__).resolve().parents[1]
SIMPLE = ["--scenario", "simplified", "--model", "default", "--days", "1", "--no-progress"]


def test_evaluate_with_a_guard_reports_its_switches(capsys):
    assert main(["evaluate", *SIMPLE, "--groups", "5", "--guard", "reactive", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (name, pol), = out["policies"].items()
    shipped = read_manifest(resolve_model("default", "simplified")).name  # e.g. drmarl-cb_online
    assert name == f"default ({shipped}) + guard (reactive)"
    assert pol["guard"] == {"days": 1, "switched_days": 0, "guard_from_steps": [], "monitor_errors": 0}
    assert main(["evaluate", *SIMPLE, "--groups", "5", "--guard", "reactive"]) == 0
    text = capsys.readouterr().out
    assert f"default ({shipped}) + guard (reactive)" in text and "took over on 0 of 1 test days" in text


def test_evaluate_out_of_set_with_the_tuned_guard(capsys):
    assert main(["evaluate", *SIMPLE, "--out-of-set", "--guard", "tuned_reactive", "--policy", "reactive"]) == 0
    text = capsys.readouterr().out
    assert "per out-of-set case" in text and "surge" in text and "grown" in text
    assert "took over on 2 of 2 test days" in text


@pytest.mark.parametrize("args, words", [
    (["--policy", "reactive", "--guard", "reactive"], "--guard reactive guards the --model policies"),
    (["--model", "default", "--guard", "off", "--out-of-set", "--groups", "1"], "--out-of-set tests on"),
])
def test_evaluate_guard_mistakes_are_one_line(capsys, args, words):
    assert main(["evaluate", "--scenario", "simplified", "--days", "1", "--no-progress", *args]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1


def test_a_model_without_calibration_cannot_be_guarded_and_says_how(tmp_path, capsys):
    model = tmp_path / "m"
    shutil.copytree(resolve_model("default", "simplified"), model)
    (model / CALIBRATION_FILE).unlink()
    assert main(["evaluate", "--scenario", "simplified", "--model", str(model), "--guard", "reactive", "--days", "1",
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"chute-mapper shift-calibrate --model {model}" in err
    assert main(["shift-calibrate", "--model", str(model), "--alpha", "0.05", "--days", "100"]) == 2
    assert "use at least 200 days" in capsys.readouterr().err
    assert main(["shift-calibrate", "--model", str(model), "--alpha", "0.05", "--days", "200"]) == 0
    assert f"wrote {model / CALIBRATION_FILE}" in capsys.readouterr().out
    assert json.loads((model / CALIBRATION_FILE).read_text())["alpha"] == 0.05


def test_shift_on_the_demo_bag_prints_the_day_and_writes_a_png(tmp_path, capsys):
    png = tmp_path / "out" / "demo.png"
    assert main(["shift", str(ROOT / "bags" / "demo"), "--png", str(png)]) == 0
    text = capsys.readouterr().out
    shipped = read_manifest(resolve_model("default", "large_scale")).name  # whichever model is shipped now
    assert f"1 recorded day(s); shift monitor of {shipped}" in text
    assert "day 0 (2025-01-06, group 21): not flagged" in text
    rows = [line for line in text.splitlines() if line.strip()[:5].rstrip().endswith(":00")]
    assert len(rows) == 11 and "Y4 w43-52" in rows[-1]  # every hour of the 11-hour day, the day's group on top
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_demo_bag_holds_the_mappers_live_monitor_and_shift_prints_it_next_to_its_own(capsys):
    from chute_mapper.bag.recorded import read_days

    (day,) = read_days(ROOT / "bags" / "demo")
    assert sorted(day.shift) == list(range(132)) and day.guard_switches == 0
    assert main(["shift", str(ROOT / "bags" / "demo")]) == 0
    text = capsys.readouterr().out
    from chute_mapper.ros.params import MAPPER_PARAMS

    guard = MAPPER_PARAMS["guard"].default  # make bags records the demo with the mapper's defaults
    assert f"recorded by the mapper: guard {guard}, not flagged; 0 switch(es), 0 of 132 decisions by" in text
    rows = [line.split() for line in text.splitlines() if line.strip()[:5].rstrip().endswith(":00")]
    assert len(rows) == 11 and all(r[2] == r[3] for r in rows)  # the mapper's live statistic is the one run here


def test_shift_names_a_bad_bag(tmp_path, capsys):
    assert main(["shift", str(tmp_path)]) == 2
    assert "chute-mapper: error:" in capsys.readouterr().err


def test_recorded_days_outside_the_default_models_set_are_counted(large_scale):
    """One day drawn from a group (in the set) and one from Year 5 (outside)."""
    cfg = large_scale.config
    inside = large_scale.groups.distributions[20].sample_day(np.random.default_rng(1))
    outside = large_scale.history.out_of_set_distributions()[0].sample_day(np.random.default_rng(2))
    days = [SimpleNamespace(arrivals=a, date=dt.date(2025, 1, 6 + k)) for k, a in enumerate((inside, outside))]
    line = _recorded_days_against_default(SimpleNamespace(scenario=SimpleNamespace(config=cfg), days=days))
    assert line.startswith("retraining recommended: 1 of 2 recorded days fall outside the default model's set")
    assert line.endswith(": 2025-01-07")
    line = _recorded_days_against_default(SimpleNamespace(scenario=SimpleNamespace(config=cfg), days=days[:1]))
    assert line.startswith("all 1 recorded days are inside the default model's set")


def test_a_model_trained_from_bags_keeps_its_groups_for_the_monitor(tmp_path, simplified, capsys):
    record_days(tmp_path / "bags" / "b", simplified, [dt.date(2025, 1, 6), dt.date(2025, 1, 7)], group=3)
    out = tmp_path / "model"
    assert main(["train", "--algo", "marl", "--from-bags", str(tmp_path / "bags"), "--episodes", "1",
                 "--summary-days", "0", "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "all 2 recorded days are inside the default model's set" in text
    assert (out / GROUPS_FILE).is_file()
    groups = model_groups(out, simplified.config.floor)
    assert groups.labels == ("2025 w01-13",) and groups.mode == "per_step"
    assert main(["shift-calibrate", "--model", str(out), "--alpha", "0.1", "--days", "100"]) == 0
    capsys.readouterr()
    assert main(["shift", str(tmp_path / "bags" / "b"), "--model", str(out)]) == 0
    assert "2 recorded day(s)" in capsys.readouterr().out
