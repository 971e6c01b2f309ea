"""Trainers on tiny runs: they work end to end, are seeded, and use the budget-constrained target."""

import json

import numpy as np
import pytest
import torch

from chute_mapper.cli import main
from chute_mapper.learning.model_io import ModelError, load_model, read_manifest
from chute_mapper.learning.qnet import NetShape, SharedQNet
from chute_mapper.learning.training.config import ConfigError, TrainConfig, default_train_config, load_train_config
from chute_mapper.learning.training.controller import VDNController
from chute_mapper.learning.training.curves import CurveLog
from chute_mapper.learning.training.groups import BanditGroups, EpisodeGroups, ExhaustiveGroups
from chute_mapper.learning.training.learner import VDNLearner
from chute_mapper.learning.training.loop import linear_schedule, reward_scale, train_vdn
from chute_mapper.learning.training.replay import Batch, ReplayBuffer, Transition, transition_buffer
from chute_mapper.learning.training.train import ALGOS, TRAINERS, TrainJob, parse_groups, run_job
from chute_mapper.mapping.allocation import allocate, objective
from sim_node.floor import FEATURE_NAMES, agent_rewards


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


@pytest.mark.parametrize("td", ["joint", "per_agent"])
def test_chute_price_charges_each_chute_taken_in_the_td_target(td):
    """At the day's end (no bootstrap) the target is r_i - chute_price * a_i: the loss the update reports says so."""
    torch.manual_seed(3)
    rng = np.random.default_rng(3)
    shape = NetShape(3, len(FEATURE_NAMES), 3, 2, (4,))
    s = rng.normal(size=(4, 3, len(FEATURE_NAMES))).astype(np.float32)
    a = rng.integers(0, 3, size=(4, 3))
    r = -rng.random((4, 3)).astype(np.float32)
    batch = Batch(s, a, r, s, np.full(4, 2), np.ones(4, dtype=np.float32), np.zeros(4, dtype=np.int64),
                  np.zeros((4, 3), dtype=np.int64))
    for price in (0.0, 0.25):
        net = SharedQNet(shape)
        with torch.no_grad():
            q_a = np.take_along_axis(net(torch.from_numpy(s)).numpy(), a[..., None], axis=-1)[..., 0]
        y = r - price * a
        want = ((q_a.sum(1) - y.sum(1)) ** 2).mean() if td == "joint" else ((q_a - y) ** 2).mean()
        loss = VDNLearner(net, TrainConfig(td=td, chute_price=price)).update(batch)
        assert loss == pytest.approx(float(want), rel=1e-5)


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


def test_checkpoint_ties_are_broken_by_the_other_statistic_when_asked():
    from chute_mapper.learning.training.loop import selection_score

    checkpoints = [{"worst": 0.0312, "mean": 0.0111}, {"worst": 0.0400, "mean": 0.0050},
                   {"worst": 0.0312, "mean": 0.0097}, {"worst": 0.0312, "mean": 0.0097}]

    def chosen(select, break_ties):  # min keeps the first of equals, as the training loop does
        scores = [selection_score(c, select, break_ties) for c in checkpoints]
        return scores.index(min(scores))

    assert chosen("worst", False) == 0 and chosen("worst", True) == 2
    assert chosen("mean", False) == 1 and chosen("mean", True) == 1
    assert TrainConfig().break_ties is False and default_train_config("simplified").break_ties is True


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
    p.write_text("chute_price: -0.1\n")
    with pytest.raises(ConfigError, match="chute_price must be >= 0, got -0.1"):
        load_train_config(p)
    p.write_text("cb: {episodes: 7}\n")
    assert load_train_config(p).cb.episodes == 7
    p.write_text("cb: {feedback: partial}\n")
    with pytest.raises(ConfigError, match="feedback must be one of bandit, full, got 'partial'"):
        load_train_config(p)


@pytest.mark.slow
def test_every_algorithm_writes_a_loadable_model(tmp_path, simplified, capsys):
    cfg = simplified.config.floor
    args = ["--scenario", "simplified", "--episodes", "2", "--seed", "1", "--no-progress", "--summary-days", "1"]
    assert main(["train", "--algo", "marl", "--out", str(tmp_path / "marl"), *args]) == 0
    assert main(["train", "--algo", "cb", "--marl-model", str(tmp_path / "marl"), "--out", str(tmp_path / "cb"),
                 *args]) == 0
    for sel in ("cb", "random", "exhaustive"):
        extra = ["--cb-model", str(tmp_path / "cb")] if sel == "cb" else []
        assert main(["train", "--algo", "drmarl", "--group-selection", sel, *extra, "--out",
                     str(tmp_path / f"drmarl_{sel}"), *args]) == 0
    assert main(["train", "--algo", "group-marl", "--groups", "1,2", "--out", str(tmp_path / "gm"), *args]) == 0
    out = capsys.readouterr().out
    assert "worst group" in out
    for name in ("marl", "cb", "drmarl_cb", "drmarl_random", "drmarl_exhaustive"):
        m = read_manifest(tmp_path / name)
        assert m.training.seed == 1 and m.training.command.startswith("chute-mapper train")
        assert m.extra["code_version"]["package"] and m.scenario_name == "simplified"
        assert m.floor.observation == tuple(FEATURE_NAMES) and m.floor.action_max == 1
        load_model(tmp_path / name, cfg)
    exhaustive = read_manifest(tmp_path / "drmarl_exhaustive").training
    assert exhaustive.simulated_steps == 9 * exhaustive.extra["env_steps"]
    assert read_manifest(tmp_path / "gm").members == {"0": "group_01", "1": "group_02"}
    assert main(["evaluate", "--scenario", "simplified", "--model", str(tmp_path / "drmarl_random"),
                 "--model", str(tmp_path / "gm"), "--groups", "1,2", "--days", "1", "--out", str(tmp_path / "ev"),
                 "--json"]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert set(ev["policies"]) == {"drmarl-random", "group-specific"}
    assert (tmp_path / "ev" / "evaluation.csv").exists() and (tmp_path / "ev" / "recirculation_rate.png").exists()


TINY_TRAIN = ["--scenario", "simplified", "--episodes", "2", "--no-progress", "--summary-days", "1"]


def _train_drmarl_cb(tmp_path, config: str) -> None:
    """``train --algo drmarl --group-selection cb`` into tmp_path/d, two episodes, with ``config`` as its YAML."""
    cfg_file = tmp_path / "cfg.yaml"
    cfg_file.write_text(config)
    assert main(["train", "--algo", "drmarl", "--group-selection", "cb", "--config", str(cfg_file),
                 "--out", str(tmp_path / "d"), *TINY_TRAIN]) == 0


def test_drmarl_cb_without_a_predictor_trains_the_prerequisites(tmp_path, simplified):
    _train_drmarl_cb(tmp_path, "cb: {episodes: 2}\n")
    m = read_manifest(tmp_path / "d")
    assert m.training.prerequisite_wall_s > 0
    assert read_manifest(tmp_path / "d" / "prereq_cb").kind == "cb"


def test_drmarl_with_group_dro_over_days_trains_from_the_command_line(tmp_path, simplified, capsys):
    args = TINY_TRAIN
    assert main(["train", "--algo", "drmarl", "--group-selection", "group_dro", "--out", str(tmp_path / "d"),
                 *args]) == 0
    m = read_manifest(tmp_path / "d")
    assert m.group_selection == "group_dro" and m.training.config["group_dro_eta"] == 0.1
    assert main(["train", "--algo", "drmarl", "--out", str(tmp_path / "x"), *args]) == 2
    assert "--group-selection cb|cb_online|random|exhaustive|group_dro" in capsys.readouterr().err


def test_q_cb_with_full_feedback_trains_and_records_its_setting(tmp_path, simplified):
    _train_drmarl_cb(tmp_path, "cb: {episodes: 2, feedback: full}\n")
    cb = read_manifest(tmp_path / "d" / "prereq_cb")
    assert cb.kind == "cb" and cb.training.config["cb"]["feedback"] == "full"
    rows = (tmp_path / "d" / "prereq_cb" / "cb_curves.csv").read_text().splitlines()
    assert len(rows) == 1 + 2  # a header and one row per episode


def test_bad_train_requests_are_one_line_errors(tmp_path, capsys, simplified):
    assert main(["train", "--algo", "drmarl", "--out", str(tmp_path / "x"), "--episodes", "1"]) == 2
    assert "group-selection" in capsys.readouterr().err
    assert main(["train", "--algo", "cb", "--marl-model", str(tmp_path / "none"), "--out", str(tmp_path / "y"),
                 "--episodes", "1"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_linear_schedule_decays_then_holds():
    assert linear_schedule(1.0, 0.05, 100, 0) == 1.0
    assert linear_schedule(1.0, 0.05, 100, 50) == 1.0 - 0.95 * 50 / 100
    assert linear_schedule(1.0, 0.05, 100, 10**6) == 0.05
    assert linear_schedule(1.0, 0.1, 1.0, 0.25) == 1.0 - 0.9 * 0.25  # duration 1: t is a share of the run


def test_curve_log_writes_and_flushes_each_row(tmp_path):
    path = tmp_path / "sub" / "c.csv"
    with CurveLog(path, ("a", "b")) as log:
        log.write({"a": 1, "b": ""})
        assert path.read_text().splitlines() == ["a,b", "1,"]  # flushed: readable while training runs
        log.write({"a": 2, "b": 0.5})
    assert path.read_text().splitlines() == ["a,b", "1,", "2,0.5"] and len(log.rows) == 2
    with CurveLog(None, ("a",)) as log:  # no file: rows are only kept
        log.write({"a": 3})
    assert log.rows == [{"a": 3}]


def test_replay_buffer_is_a_typed_ring_that_samples_with_its_generator():
    buf = transition_buffer(3, n_agents=2, n_features=1, seed=[7, 3])
    for k in range(5):  # capacity 3: the first two are overwritten
        s = np.full((2, 1), k, np.float32)
        buf.add(Transition(s, np.array([k, 0]), np.array([-k, 0.5]), s + 1, k, k == 4, k % 2, np.array([0, 0])))
    assert len(buf) == 3
    batch = buf.sample(6)
    idx = np.random.default_rng([7, 3]).integers(0, 3, 6)  # the same draws as the buffer's own generator
    assert isinstance(batch, Batch) and batch.s.shape == (6, 2, 1) and batch.done.dtype == np.float32
    assert np.array_equal(batch.s[:, 0, 0], np.array([3.0, 4.0, 2.0])[idx])
    assert np.array_equal(batch.budget2, np.array([3, 4, 2])[idx]) and set(batch.done.tolist()) <= {0.0, 1.0}
    with pytest.raises(ValueError, match="fields"):
        ReplayBuffer(Batch, 2, {"s": ((1,), np.float32)}, np.random.default_rng(0))


def test_the_floor_and_recorded_transitions_share_one_reward(simplified):
    recirc, a = np.array([[3, 0]]), np.array([[1, 2]])
    assert np.array_equal(agent_rewards(recirc, a, 2.0), np.array([[-5.0, -4.0]]))
    floor = simplified.floor()
    floor.reset(0, 0)
    act = np.zeros(simplified.config.floor.n_destinations, dtype=np.int64)
    act[:2] = 1
    out = floor.step(act)
    assert np.array_equal(out.rewards, agent_rewards(out.recirculated, act, simplified.config.floor.chute_cost))


def test_algorithms_are_a_table_of_trainers(tmp_path, simplified):
    assert ALGOS == tuple(TRAINERS) == ("marl", "group-marl", "cb", "drmarl")
    cfg = _tiny_cfg(simplified, episodes=1)
    job = TrainJob("marl", simplified, cfg, 2, tmp_path / "m", groups=[0], summary_days=0, progress=False)
    run = run_job(job)
    assert run.manifest.algo == "marl" and run.manifest.extra["training_groups"] == [1]
    again = run_job(job.but(out=tmp_path / "w"))
    assert (run.path / "weights.safetensors").read_bytes() == (again.path / "weights.safetensors").read_bytes()
    with pytest.raises(ConfigError, match="unknown algorithm 'ppo'"):
        run_job(job.but(algo="ppo"))
    with pytest.raises(ConfigError, match="group-selection"):
        run_job(job.but(algo="drmarl"))
    with pytest.raises(ModelError, match="not a Q_CB predictor"):
        run_job(job.but(algo="drmarl", group_selection="cb", cb_model=run.path))
