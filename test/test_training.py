"""Trainers on tiny runs: they work end to end, are seeded, and use the budget-constrained target."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from chute_mapper.mapping.allocation import allocate, objective
from chute_mapper.cli import main
from chute_mapper.learning.model_io import load_model, read_manifest
from chute_mapper.learning.qnet import NetShape, SharedQNet
from chute_mapper.learning.training.config import ConfigError, TrainConfig, default_train_config, load_train_config
from chute_mapper.learning.training.controller import VDNController
from chute_mapper.learning.training.groups import BanditGroups, ExhaustiveGroups
from chute_mapper.learning.training.learner import VDNLearner
from chute_mapper.learning.training.loop import reward_scale, train_vdn
from chute_mapper.learning.training.groups import EpisodeGroups
from chute_mapper.learning.training.train import parse_groups, train
from sim_node.floor import FEATURE_NAMES


def _tiny_cfg(scenario, **kw):
    base = dict(episodes=3, learning_starts=5, batch_size=8, buffer_size=64)
    return default_train_config(scenario.name).with_overrides(**{**base, **kw})


@pytest.mark.parametrize("td", ["joint", "per_agent", "priced"])
def test_td_target_maximises_over_feasible_joint_actions_only(td):
    """Two agents that each want 1 chute, budget 1: the target is the DP value, not the sum of maxima."""
    torch.manual_seed(7)
    shape = NetShape(2, len(FEATURE_NAMES), 2, 2, (4,))
    net = SharedQNet(shape)
    learner = VDNLearner(net, TrainConfig(td=td, gamma=1.0, target_update=10**9))
    s2 = np.random.default_rng(0).normal(size=(1, 2, len(FEATURE_NAMES))).astype(np.float32)
    with torch.no_grad():
        q = learner.target(torch.from_numpy(s2)).double().numpy()[0]
    for budget in (0, 1, 2):
        best = objective(q, allocate(q, budget))
        assert learner.target_values(s2, np.array([budget]))[0] == pytest.approx(best, abs=1e-5)
    unconstrained = q.max(axis=1).sum()
    assert learner.target_values(s2, np.array([0]))[0] <= unconstrained + 1e-5  # float32 targets


@pytest.mark.parametrize("exploration", ["uniform_joint", "per_agent", "q_noise"])
def test_exploration_is_always_feasible(large_scale, exploration):
    cfg = large_scale.config.floor
    net = SharedQNet(NetShape(cfg.n_destinations, len(FEATURE_NAMES), cfg.action_max + 1, 4, (8,)))
    ctl = VDNController(net, cfg, exploration, seed=1)
    floor = large_scale.floor()
    obs = floor.reset(0, 0)
    for eps in (1.0, 0.5, 0.05, 0.0, 1.0, 0.3):
        a = ctl.act(obs, eps)
        assert a.sum() <= obs.budget and a.min() >= 0 and a.max() <= cfg.action_max
        floor.step(a)
        obs = floor.observe()


def test_training_is_seeded_and_logs_curves(tmp_path, simplified):
    cfg = _tiny_cfg(simplified)
    a = train_vdn(simplified, cfg, EpisodeGroups([0, 1]), seed=3, curves_csv=tmp_path / "c.csv", progress=False)
    b = train_vdn(simplified, cfg, EpisodeGroups([0, 1]), seed=3, progress=False)
    for k, v in a.net.state_dict().items():
        assert torch.equal(v, b.net.state_dict()[k])
    lines = (tmp_path / "c.csv").read_text().splitlines()
    assert lines[0].startswith("episode,env_steps") and len(lines) == 1 + cfg.episodes
    assert a.env_steps == 3 * simplified.config.floor.n_steps and a.updates > 0


def test_checkpoint_selection_keeps_the_best_validation_score(simplified):
    cfg = _tiny_cfg(simplified, episodes=4, eval_every=1, select="worst")
    res = train_vdn(simplified, cfg, EpisodeGroups(list(range(9))), seed=0, eval_groups=list(range(9)), progress=False)
    worst = [r["eval_worst_recirculation_rate"] for r in res.curves]
    assert res.selected_episode == 1 + int(np.argmin(worst))


def test_exhaustive_selection_commits_the_true_worst_group(simplified, large_scale):
    for sc, mode in ((simplified, "reward"), (large_scale, "return")):
        floor = sc.floor()
        floor.reset(1, 0)
        cfg = sc.config.floor
        value = (lambda f, b: -np.asarray(b, dtype=float)) if mode == "return" else None
        sel = ExhaustiveGroups(mode, 0.9, reward_scale(sc), value)
        a = np.zeros(cfg.n_destinations, dtype=int)
        a[:3] = 1
        snap = floor.snapshot()
        _, score = sel.scores(floor, a)
        floor.restore(snap)
        out = sel.step(floor, floor.observe().features(), a)
        assert out.group == int(np.argmin(score)) and out.simulated_steps == len(sc.groups)


def test_bandit_selection_is_the_argmin_of_q_cb(simplified):
    from chute_mapper.learning.qnet import BanditNet

    cfg = simplified.config.floor
    cb = BanditNet(NetShape(cfg.n_destinations, len(FEATURE_NAMES), cfg.action_max + 1, 4, (8,)), 9)
    sel = BanditGroups(cb)
    floor = simplified.floor()
    obs = floor.reset(0, 4)
    a = np.zeros(20, dtype=int)
    pred = sel.predict(obs.features(), a)
    out = sel.step(floor, obs.features(), a)
    assert out.group == int(np.argmin(pred)) and floor.group == 4


def test_parse_groups(large_scale):
    assert parse_groups("all", large_scale) == list(range(21))
    assert parse_groups("year4", large_scale) == [16, 17, 18, 19, 20]
    assert parse_groups("1,3", large_scale) == [0, 2]
    for bad in ("0", "22", "year9", "x,y"):
        with pytest.raises(ConfigError):
            parse_groups(bad, large_scale)


def test_train_config_yaml_errors_name_the_field(tmp_path):
    p = tmp_path / "t.yaml"
    p.write_text("gamma: 2.0\n")
    with pytest.raises(ConfigError, match="gamma"):
        load_train_config(p)
    p.write_text("learning_rate: 0.1\n")
    with pytest.raises(ConfigError, match="learning_rate"):
        load_train_config(p)
    p.write_text("cb: {episodes: 7}\n")
    assert load_train_config(p).cb.episodes == 7


def test_every_algorithm_writes_a_loadable_model(tmp_path, simplified, capsys):
    cfg = simplified.config.floor
    args = ["--scenario", "simplified", "--episodes", "2", "--seed", "1", "--no-progress", "--summary-days", "1"]
    assert main(["train", "--algo", "marl", "--out", str(tmp_path / "marl"), *args]) == 0
    assert main(["train", "--algo", "cb", "--marl-model", str(tmp_path / "marl"), "--out", str(tmp_path / "cb"), *args]) == 0
    for sel in ("cb", "random", "exhaustive"):
        extra = ["--cb-model", str(tmp_path / "cb")] if sel == "cb" else []
        assert main(["train", "--algo", "drmarl", "--group-selection", sel, *extra, "--out", str(tmp_path / sel), *args]) == 0
    assert main(["train", "--algo", "group-marl", "--groups", "1,2", "--out", str(tmp_path / "gm"), *args]) == 0
    out = capsys.readouterr().out
    assert "worst group" in out
    for name in ("marl", "cb", "random", "exhaustive"):
        m = read_manifest(tmp_path / name)
        assert m["training"]["seed"] == 1 and m["training"]["command"].startswith("chute-mapper train")
        assert m["code_version"]["package"] and m["scenario"]["name"] == "simplified"
        assert m["floor"]["observation"] == list(FEATURE_NAMES) and m["floor"]["action_max"] == 1
        load_model(tmp_path / name, cfg)
    assert read_manifest(tmp_path / "exhaustive")["training"]["simulated_steps"] == 9 * read_manifest(tmp_path / "exhaustive")["training"]["env_steps"]
    assert read_manifest(tmp_path / "gm")["members"] == {"0": "group_01", "1": "group_02"}
    assert main(["evaluate", "--scenario", "simplified", "--model", str(tmp_path / "random"), "--model", str(tmp_path / "gm"),
                 "--groups", "1,2", "--days", "1", "--out", str(tmp_path / "ev"), "--json"]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert set(ev["policies"]) == {"drmarl-random", "group-specific"}
    assert (tmp_path / "ev" / "evaluation.csv").exists() and (tmp_path / "ev" / "recirculation_rate.png").exists()


def test_drmarl_cb_without_a_predictor_trains_the_prerequisites(tmp_path, simplified):
    args = ["--scenario", "simplified", "--episodes", "2", "--no-progress", "--summary-days", "1"]
    cfg_file = tmp_path / "cfg.yaml"
    cfg_file.write_text("cb: {episodes: 2}\n")
    assert main(["train", "--algo", "drmarl", "--group-selection", "cb", "--config", str(cfg_file), "--out", str(tmp_path / "d"), *args]) == 0
    m = read_manifest(tmp_path / "d")
    assert m["training"]["prerequisite_wall_s"] > 0
    assert read_manifest(tmp_path / "d" / "prereq_cb")["kind"] == "cb"


def test_bad_train_requests_are_one_line_errors(tmp_path, capsys, simplified):
    assert main(["train", "--algo", "drmarl", "--out", str(tmp_path / "x"), "--episodes", "1"]) == 2
    assert "group-selection" in capsys.readouterr().err
    assert main(["train", "--algo", "cb", "--marl-model", str(tmp_path / "none"), "--out", str(tmp_path / "y"), "--episodes", "1"]) == 2
    assert "does not exist" in capsys.readouterr().err
