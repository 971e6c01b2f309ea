"""A shipped model carries its validation figures next to the reactive rules', and says so when it does not beat
the tuned rule: in `chute-mapper evaluate --model default` and on /mapper/info."""

import dataclasses

import pytest

from chute_mapper.cli import main
from chute_mapper.learning.deployment import KEY, beats_every_tuned_rule, warning
from chute_mapper.learning.model_io import read_manifest, resolve_model
from chute_mapper.ros.mapper_node import info_summary


@pytest.mark.parametrize("name", ["simplified", "large_scale"])
def test_the_shipped_models_carry_a_deployment_check_that_agrees_with_its_numbers(name):
    m = read_manifest(resolve_model("default", name))
    check = m.extra[KEY]
    model, tuned = check["model"], check["reactive (tuned)"]
    assert check["beats_tuned_reactive"] == (model["mean"] < tuned["mean"] and model["worst"] < tuned["worst"])
    assert check["command"].startswith(".venv/bin/python -m chute_mapper.reports.ship_models --recheck")
    induction = check["induction (tuned)"]  # both scenarios ship a tuned induction rule
    assert check["beats_tuned_induction"] == (model["mean"] < induction["mean"] and model["worst"] < induction["worst"])
    text = warning(m)
    assert (text is None) == beats_every_tuned_rule(check)
    summary = info_summary("/m", m, "dp", name)
    assert ("warning" in summary) == (not beats_every_tuned_rule(check))


def test_the_warning_follows_the_check():
    m = read_manifest(resolve_model("default", "large_scale"))
    check = dict(m.extra[KEY])

    def with_check(**flags):
        return dataclasses.replace(m, extra={**m.extra, KEY: {**check, **flags}})

    losing = warning(with_check(beats_tuned_reactive=False, beats_tuned_induction=True))
    assert "does not beat the tuned reactive rule" in losing and losing.endswith("better off with `tuned_reactive`")
    to_induction = warning(with_check(beats_tuned_reactive=True, beats_tuned_induction=False))
    assert "does not beat the tuned induction rule" in to_induction and "tuned_induction" in to_induction
    both = warning(with_check(beats_tuned_reactive=False, beats_tuned_induction=False))
    assert "the tuned reactive rule or the tuned induction rule" in both
    assert warning(with_check(beats_tuned_reactive=True, beats_tuned_induction=True)) is None
    older = {k: v for k, v in check.items() if k not in ("beats_tuned_induction", "induction (tuned)")}
    old = dataclasses.replace(m, extra={**m.extra, KEY: {**older, "beats_tuned_reactive": True}})
    assert warning(old) is None  # a check made before the induction rule: judged on tuned reactive alone
    unchecked = dataclasses.replace(m, extra={k: v for k, v in m.extra.items() if k != KEY})
    assert warning(unchecked) is None


def test_evaluate_prints_the_warning_for_a_model_that_does_not_beat_the_tuned_rule(capsys):
    check = read_manifest(resolve_model("default", "simplified")).extra[KEY]
    assert main(["evaluate", "--scenario", "simplified", "--model", "default", "--groups", "1", "--days", "1"]) == 0
    err = capsys.readouterr().err
    assert ("does not beat the tuned" in err) == (not beats_every_tuned_rule(check))


def test_the_readme_quotes_the_shipped_models_check_and_the_levers_test_days():
    """README's "Before deploying a model" figures are the large model's deployment check and the levers report's
    paired differences, not numbers typed once and left behind."""
    import json
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    text = " ".join((root / "README.md").read_text().split())
    check = read_manifest(resolve_model("default", "large_scale")).extra[KEY]
    m, ti, tr = check["model"], check["induction (tuned)"], check["reactive (tuned)"]
    want = (f"{100 * m['mean']:.2f} % mean / {100 * m['worst']:.2f} % worst group against {100 * ti['mean']:.2f} % / "
            f"{100 * ti['worst']:.2f} % (tuned reactive {100 * tr['mean']:.2f} % / {100 * tr['worst']:.2f} %")
    assert want in text
    check = read_manifest(resolve_model("default", "simplified")).extra[KEY]
    m, ti = check["model"], check["induction (tuned)"]
    assert (f"{100 * m['mean']:.2f} % mean / {100 * m['worst']:.2f} % worst group on validation days against "
            f"{100 * ti['mean']:.2f} % / {100 * ti['worst']:.2f} % for the tuned induction rule") in text
    assert ("the learning wins" in text) == beats_every_tuned_rule(check)
    lv = json.loads((root / "docs" / "learning_levers.json").read_text())["levers"]
    shipped = read_manifest(resolve_model("default", "large_scale")).extra["shipped"]["copied_from"]
    slug = Path(shipped).parent.name  # runs/levers/<lever>/seed<k>
    lever = next(v for name, v in lv.items() if name.strip("+ ").replace(" ", "_") == slug)
    mi, wi = lever["mean_minus_tuned_induction"], lever["worst_minus_tuned_induction"]
    quoted = re.search(r"([+-][\d.]+) ± ([\d.]+) points on the mean, ([+-][\d.]+) ± ([\d.]+) on the worst group", text)
    assert quoted is not None
    assert [float(x) for x in quoted.groups()] == [round(100 * v, 2) for v in (mi["mean"], mi["se"], wi["mean"],
                                                                              wi["se"])]


@pytest.mark.parametrize("name", ["simplified", "large_scale"])
def test_the_shipped_models_were_chosen_on_days_no_other_selection_saw(name):
    """Checkpoints are chosen and the rules tuned on [VALIDATION_SEED, day]; the shipping rule measures on another
    seed, so a candidate's or a rule's luck on those days does not decide what ships."""
    import yaml

    from chute_mapper.learning.deployment import SELECTION_DAYS
    from chute_mapper.mapping.tuning import shipped_path
    from sim_node.seeds import SELECTION_SEED, VALIDATION_SEED

    m = read_manifest(resolve_model("default", name))
    assert m.extra[KEY]["seed"] == SELECTION_SEED != VALIDATION_SEED
    assert m.extra[KEY]["days_per_group"] == m.extra["shipped"]["selection"]["days_per_group"] == SELECTION_DAYS
    for rule in ("reactive", "induction"):
        tuned = yaml.safe_load(shipped_path(name, rule).read_text())
        assert tuned["validation"]["seed"] == VALIDATION_SEED
