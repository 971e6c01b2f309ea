"""The reactive rule's knobs and their tuning: the plain rule is unchanged, each knob does what it says, the
search picks the best worst group on validation days, and the tuned file is checked when read."""

import numpy as np
import pytest
import yaml

from chute_mapper.cli import main
from chute_mapper.mapping.baselines import ReactivePolicy, make_baseline
from chute_mapper.mapping.tuning import grid_params, load_tuned, score, tune
from sim_node.config import ConfigError
from sim_node.fallback import PLAIN, ReactiveParams, reactive_action, take_top_units


def _plain_rule(obs, cfg):
    """The reactive rule as it was written before it had knobs (docs/model.md)."""
    k = np.arange(1, cfg.action_max + 1)[None, :]
    recirc = obs.recirculated_last.astype(np.float64)[:, None]
    need = np.ceil(recirc / cfg.chute_capacity)
    marginal = np.where(k <= need, recirc / (obs.chutes_assigned[:, None] + k), 0.0)
    return take_top_units(marginal, obs.budget)


def _day_observations(scenario, group=3, seed=5):
    floor = scenario.floor()
    obs = floor.reset([seed, 0], group)
    out = []
    while not floor.done:
        out.append(obs)
        floor.step(_plain_rule(obs, scenario.config.floor))
        obs = floor.observe()
    return out


def test_the_default_knobs_are_the_plain_rule_the_simulator_falls_back_on(large_scale):
    cfg = large_scale.config.floor
    for obs in _day_observations(large_scale):
        np.testing.assert_array_equal(reactive_action(obs, cfg), _plain_rule(obs, cfg))
    assert ReactivePolicy(cfg).name == "reactive" and ReactivePolicy(cfg, ReactiveParams(scale=2)).name == \
        "reactive (tuned)"


def test_each_knob_does_what_it_says(large_scale):
    cfg = large_scale.config.floor
    busy = [o for o in _day_observations(large_scale) if o.recirculated_last.sum() > 50 and o.budget > 4]
    assert busy, "the day needs steps with recirculation and free chutes"
    for obs in busy:
        plain = reactive_action(obs, cfg)
        kept = reactive_action(obs, cfg, ReactiveParams(reserve=0.5))
        assert kept.sum() <= obs.budget - obs.budget // 2
        assert (reactive_action(obs, cfg, ReactiveParams(scale=3.0)) >= plain).all() or \
            reactive_action(obs, cfg, ReactiveParams(scale=3.0)).sum() == obs.budget
        picky = reactive_action(obs, cfg, ReactiveParams(min_recirculated=1e9))
        assert picky.sum() == 0
    late = busy[-1]
    remembering = reactive_action(late, cfg, ReactiveParams(memory=1.0))
    assert remembering.sum() >= reactive_action(late, cfg).sum()  # past recirculation keeps its claim


def test_bad_knobs_and_grids_are_refused_by_name():
    with pytest.raises(ConfigError, match="reserve"):
        ReactiveParams(reserve=1.0)
    with pytest.raises(ConfigError, match="unknown knob"):
        grid_params({"speed": (1.0,)})


def test_the_search_picks_the_lowest_worst_group_and_prefers_the_plain_rule_on_ties(simplified):
    grid = {"scale": (1.0, 2.0), "reserve": (0.0, 0.5)}
    best, scores = tune(simplified, [0, 4, 8], 1, grid)
    assert len(scores) == 4
    assert best.worst == min(s.worst for s in scores)
    tied = [s for s in scores if round(s.worst, 9) == round(best.worst, 9) and round(s.mean, 9) == round(best.mean, 9)]
    if any(s.params == PLAIN for s in tied):
        assert best.params == PLAIN
    again = score(simplified, best.params, [0, 4, 8], 1)
    assert (again.mean, again.worst) == (best.mean, best.worst)  # validation days are fixed days


def test_tune_reactive_writes_a_file_the_baseline_reads(tmp_path, capsys, simplified):
    out = tmp_path / "tuned.yaml"
    assert main(["tune-reactive", "--scenario", "simplified", "--groups", "1,9", "--days", "1", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "plain reactive" in text and "tuned reactive" in text
    doc = yaml.safe_load(out.read_text())
    assert doc["command"].startswith("chute-mapper tune-reactive") and doc["validation"]["groups"] == [1, 9]
    assert doc["validation"]["tuned"]["worst"] <= doc["validation"]["plain"]["worst"]
    assert load_tuned("simplified", out) == ReactiveParams(**doc["params"])


def test_a_missing_or_broken_tuned_file_is_a_clear_error(tmp_path, simplified):
    with pytest.raises(ConfigError, match="tune-reactive --scenario nowhere"):
        load_tuned("nowhere")
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: something/1\n")
    with pytest.raises(ConfigError, match="not a tuned reactive rule"):
        load_tuned("simplified", bad)
    bad.write_text("format: chute_mapper.tuned_reactive/1\nparams: {scale: 1.0, speed: 2}\n")
    with pytest.raises(ConfigError, match="speed"):
        load_tuned("simplified", bad)
    with pytest.raises(ValueError, match="needs the scenario"):
        make_baseline("tuned_reactive", simplified.config.floor)


@pytest.mark.parametrize("name", ["simplified", "large_scale"])
def test_the_shipped_tuned_rules_load_for_their_scenarios(request, name):
    sc = request.getfixturevalue(name)
    pol = make_baseline("tuned_reactive", sc.config.floor, scenario=name)
    assert isinstance(pol, ReactivePolicy)
