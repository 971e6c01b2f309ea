"""A shipped model carries its validation figures next to the reactive rules', and says so when it does not beat
the tuned rule: in `chute-mapper evaluate --model default` and on /mapper/info."""

import dataclasses

import pytest

from chute_mapper.cli import main
from chute_mapper.learning.deployment import KEY, warning
from chute_mapper.learning.model_io import read_manifest, resolve_model
from chute_mapper.ros.mapper_node import info_summary


@pytest.mark.parametrize("name", ["simplified", "large_scale"])
def test_the_shipped_models_carry_a_deployment_check_that_agrees_with_its_numbers(name):
    m = read_manifest(resolve_model("default", name))
    check = m.extra[KEY]
    model, tuned = check["model"], check["reactive (tuned)"]
    assert check["beats_tuned_reactive"] == (model["mean"] < tuned["mean"] and model["worst"] < tuned["worst"])
    assert check["command"].startswith(".venv/bin/python -m chute_mapper.reports.ship_models --recheck")
    text = warning(m)
    assert (text is None) == check["beats_tuned_reactive"]
    summary = info_summary("/m", m, "dp", name)
    assert ("warning" in summary) == (not check["beats_tuned_reactive"])


def test_the_warning_follows_the_check():
    m = read_manifest(resolve_model("default", "large_scale"))
    check = dict(m.extra[KEY])
    losing = dataclasses.replace(m, extra={**m.extra, KEY: {**check, "beats_tuned_reactive": False}})
    winning = dataclasses.replace(m, extra={**m.extra, KEY: {**check, "beats_tuned_reactive": True}})
    unchecked = dataclasses.replace(m, extra={k: v for k, v in m.extra.items() if k != KEY})
    assert "does not beat the tuned reactive rule" in warning(losing)
    assert warning(winning) is None and warning(unchecked) is None


def test_evaluate_prints_the_warning_for_a_model_that_does_not_beat_the_tuned_rule(capsys):
    check = read_manifest(resolve_model("default", "simplified")).extra[KEY]
    assert main(["evaluate", "--scenario", "simplified", "--model", "default", "--groups", "1", "--days", "1"]) == 0
    err = capsys.readouterr().err
    assert ("does not beat the tuned reactive rule" in err) == (not check["beats_tuned_reactive"])
