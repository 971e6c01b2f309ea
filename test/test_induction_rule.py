"""The induction rule (mapping/induction_rule.py): chutes sized from the previous step's induction, its knobs and
their tuning (mapping/tuning.py, ``--rule induction``); every joint action is feasible."""

import dataclasses

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from chute_mapper.cli import main
from chute_mapper.mapping.baselines import make_baseline
from chute_mapper.mapping.induction_rule import InductionParams, InductionRulePolicy, induction_action
from chute_mapper.mapping.tuning import RULES, grid_params, load_tuned, shipped_path, tune
from sim_node.config import ConfigError
from sim_node.floor import FloorObservation


def _obs(cfg, budget, chutes, arrived, recirc, step=3):
    D = cfg.n_destinations
    z = np.zeros(D, dtype=np.int64)
    return FloorObservation(cfg=cfg, step=step, budget=budget, chutes_assigned=np.asarray(chutes),
                            recirculated_total=np.asarray(recirc), recirculated_last=np.asarray(recirc),
                            vehicle_load=z, steps_to_departure=z + 5, closed=z.astype(bool),
                            arrived_last=np.asarray(arrived))


def test_chutes_go_to_the_load_the_held_chutes_cannot_sort(large_scale):
    cfg = large_scale.config.floor
    k, D = cfg.chute_capacity, cfg.n_destinations
    arrived = np.zeros(D, dtype=np.int64)
    arrived[[2, 5, 7]] = [3 * k, k, 2 * k]
    chutes = np.zeros(D, dtype=np.int64)
    chutes[7] = 2  # already holds enough for its load
    a = induction_action(_obs(cfg, 3, chutes, arrived, 0 * arrived), cfg, InductionParams(recirc_weight=0.0))
    assert a.sum() == 3 and a[2] >= 2 and a[7] == 0 and set(np.flatnonzero(a)) <= {2, 5}
    half = induction_action(_obs(cfg, 10, 0 * chutes, arrived, 0 * arrived), cfg, InductionParams(scale=0.5))
    assert half[2] == 2 and half[5] == 1 and half[7] == 1  # half the load, rounded up to whole chutes
    kept = induction_action(_obs(cfg, 10, 0 * chutes, arrived, 0 * arrived), cfg, InductionParams(reserve=0.5))
    assert kept.sum() <= 5
    recirc = np.zeros(D, dtype=np.int64)
    recirc[9] = k
    assert induction_action(_obs(cfg, 10, 0 * chutes, 0 * arrived, recirc), cfg, InductionParams())[9] == 1
    assert induction_action(_obs(cfg, 10, 0 * chutes, 0 * arrived, recirc), cfg,
                            InductionParams(recirc_weight=0.0)).sum() == 0


def test_it_needs_the_induction_and_sane_knobs(simplified):
    cfg = simplified.config.floor
    obs = dataclasses.replace(_obs(cfg, 3, np.zeros(cfg.n_destinations, dtype=np.int64),
                                   np.ones(cfg.n_destinations, dtype=np.int64), np.zeros(cfg.n_destinations)),
                              arrived_last=None)
    with pytest.raises(ValueError, match="needs the previous step's induction"):
        induction_action(obs, cfg)
    for bad in ({"scale": 0.0}, {"reserve": 1.0}, {"recirc_weight": -1.0}):
        with pytest.raises(ConfigError, match="induction rule parameters out of range"):
            InductionParams(**bad)
    with pytest.raises(ConfigError, match="unknown knob"):
        grid_params({"memory": (1.0,)}, rule="induction")


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_every_joint_action_respects_range_budget_and_reserve(simplified, data):
    cfg = simplified.config.floor
    D, A, k = cfg.n_destinations, cfg.action_max, cfg.chute_capacity
    ints = st.lists(st.integers(0, 4 * k), min_size=D, max_size=D)
    chutes = np.asarray(data.draw(st.lists(st.integers(0, 3), min_size=D, max_size=D)))
    budget = data.draw(st.integers(0, 60))
    params = InductionParams(scale=data.draw(st.floats(0.1, 3.0)), reserve=data.draw(st.floats(0.0, 0.95)),
                             recirc_weight=data.draw(st.floats(0.0, 3.0)))
    a = induction_action(_obs(cfg, budget, chutes, data.draw(ints), data.draw(ints)), cfg, params)
    assert a.dtype == np.int64 and a.shape == (D,) and a.min() >= 0 and a.max() <= A
    assert a.sum() <= budget - int(np.floor(params.reserve * budget))


def test_the_search_and_the_cli_write_a_file_the_baseline_reads(tmp_path, capsys, simplified):
    best, scores = tune(simplified, [0, 4], 1, {"scale": (0.75, 1.0), "reserve": (0.0, 0.25)}, rule="induction")
    assert len(scores) == 4 and best.worst == min(s.worst for s in scores)
    assert all(isinstance(s.params, InductionParams) for s in scores)
    out = tmp_path / "tuned.yaml"
    assert main(["tune-reactive", "--rule", "induction", "--scenario", "simplified", "--groups", "1", "--days", "1",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"tried {len(grid_params(RULES['induction'].grid, 'induction'))} settings of the induction rule" in text
    doc = yaml.safe_load(out.read_text())
    assert doc["format"] == "chute_mapper.tuned_induction/1" and "recirc_weight" in doc["params"]
    assert load_tuned("simplified", out, rule="induction") == InductionParams(**doc["params"])
    with pytest.raises(ConfigError, match="not a tuned reactive rule"):
        load_tuned("simplified", out)  # an induction file is no reactive rule
    with pytest.raises(ConfigError, match="tune-reactive --scenario nowhere --rule induction"):
        load_tuned("nowhere", rule="induction")


@pytest.mark.parametrize("name", ["simplified", "large_scale"])
def test_the_shipped_tuned_induction_rules_load_and_run(request, name):
    sc = request.getfixturevalue(name)
    assert shipped_path(name, "induction").name == f"{name}_induction.yaml"
    pol = make_baseline("tuned_induction", sc.config.floor, scenario=name)
    assert isinstance(pol, InductionRulePolicy) and pol.name == "induction (tuned)"
    assert make_baseline("induction", sc.config.floor).params == InductionParams()
    floor = sc.floor()
    obs = floor.reset([0, 0], 0)
    while not floor.done:
        floor.step(pol.act(obs))
        obs = floor.observe()
    assert floor.metrics().throughput > 0
