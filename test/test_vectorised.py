"""Issue 10's levers: days in lockstep equal days one after the other, the reactive_hint observation, the warm
start from the tuned reactive rule, resuming a vectorised run."""

import csv

import numpy as np
import pytest
import torch

from chute_mapper.learning.learned_policy import VDNPolicy
from chute_mapper.learning.model_io import ModelError, load_model, read_manifest
from chute_mapper.learning.observation import HINT_FEATURE, Observation, training_observation
from chute_mapper.learning.qnet import SharedQNet
from chute_mapper.learning.training.config import ConfigError, default_train_config
from chute_mapper.learning.training.controller import VDNController
from chute_mapper.learning.training.groups import EpisodeGroups, ExhaustiveGroups
from chute_mapper.learning.training.learner import margin_loss
from chute_mapper.learning.training.loop import net_shape, reward_scale, train_vdn
from chute_mapper.learning.training.resume import CHECKPOINT
from chute_mapper.learning.training.train import TrainJob, run_job
from chute_mapper.mapping.baselines import ReactivePolicy
from chute_mapper.mapping.evaluation import evaluate, summarise
from chute_mapper.mapping.tuning import load_tuned
from sim_node.fallback import reactive_action
from sim_node.seeds import VALIDATION_SEED
from training_helpers import Stop, resumable_run, stop_after


def _frozen(scenario, **kw):
    """No updates and no exploration: what a day does depends on the network alone, not on the day order."""
    base = dict(episodes=8, learning_starts=10**9, eps_start=0.0, eps_end=0.0, eval_every=0, checkpoint_every=0,
                buffer_size=2000)
    return default_train_config(scenario.name).with_overrides(**{**base, **kw})


def _buffer(res_parts):
    return [arr[: res_parts.size].copy() for arr in res_parts.arrays]


@pytest.mark.parametrize("name", ["simplified", "large_scale"])
def test_days_in_lockstep_equal_the_same_days_one_after_the_other(name, simplified, large_scale, monkeypatch):
    scenario = simplified if name == "simplified" else large_scale
    episodes = 8 if name == "simplified" else 3
    buffers = {}
    import chute_mapper.learning.training.loop as loop

    original = loop._parts

    def keep(*args, **kw):
        parts = original(*args, **kw)
        buffers[len(buffers)] = parts["buffer"]
        return parts

    monkeypatch.setattr(loop, "_parts", keep)
    one = train_vdn(scenario, _frozen(scenario, episodes=episodes), EpisodeGroups([0, 2, 4]), 5, progress=False)
    many = train_vdn(scenario, _frozen(scenario, episodes=episodes, n_envs=3), EpisodeGroups([0, 2, 4]), 5,
                     progress=False)
    keys = ("episode", "group", "train_return", "train_recirculation_rate", "train_throughput", "env_steps")
    # the buffer holds the same transitions, ordered step by step across days instead of day by day
    assert [{k: r[k] for k in keys if k != "env_steps"} for r in one.curves] == \
        [{k: r[k] for k in keys if k != "env_steps"} for r in many.curves]
    assert one.env_steps == many.env_steps == episodes * scenario.config.floor.n_steps
    a, b = buffers[0], buffers[1]
    assert a.size == b.size
    T = scenario.config.floor.n_steps
    for arr_a, arr_b in zip(a.arrays, b.arrays):
        order = []  # lockstep round r holds days 3r..3r+2, interleaved step by step
        for start in range(0, episodes, 3):
            K = min(3, episodes - start)
            order += [start * T + k * T + t for t in range(T) for k in range(K)]
        assert np.array_equal(arr_a[: a.size][order], arr_b[: b.size])


def test_act_batch_of_greedy_days_is_each_days_greedy_action(large_scale):
    sc = large_scale
    net = SharedQNet(net_shape(sc, default_train_config(sc.name)))
    ctl = VDNController(net, sc.config.floor, "q_noise", seed=1)
    floors = [sc.floor() for _ in range(4)]
    obs = [f.reset([3, k], k) for k, f in enumerate(floors)]
    for _ in range(5):  # a few steps in, so budgets and features differ
        for k, f in enumerate(floors):
            f.step(ctl.greedy(obs[k]))
            obs[k] = f.observe()
    feats = ctl.observation.batch(obs)
    batch = ctl.act_batch(obs, feats, 0.0)
    for k in range(4):
        assert np.array_equal(batch[k], ctl.greedy(obs[k]))
    noisy = ctl.act_batch(obs, feats, 0.5)  # exploring: still feasible
    assert all(noisy[k].sum() <= obs[k].budget and noisy[k].min() >= 0 for k in range(4))


def test_reactive_hint_is_the_tuned_rule_in_the_features(large_scale):
    obs_set = training_observation("reactive_hint", "large_scale")
    assert obs_set.hint == load_tuned("large_scale") and obs_set.names[-1] == HINT_FEATURE
    floor = large_scale.floor()
    obs = floor.reset([1], 6)
    for _ in range(20):
        floor.step(reactive_action(obs, large_scale.config.floor))
        obs = floor.observe()
    f = obs_set.features(obs)
    assert f.shape == (120, obs_set.n_features)
    assert np.array_equal(f[:, :-1], obs.features())
    want = reactive_action(obs, large_scale.config.floor, obs_set.hint) / large_scale.config.floor.action_max
    assert np.allclose(f[:, -1], want) and want.sum() > 0
    batched = floor.step_all_groups(np.zeros(120, dtype=np.int64))
    bf = obs_set.state_features(floor.dyn, batched.state)
    assert bf.shape == (len(large_scale.groups), 120, obs_set.n_features)
    from sim_node.floor import FloorObservation

    assert np.array_equal(bf[4], obs_set.features(FloorObservation.of(floor.dyn, batched.state, 4)))
    with pytest.raises(ConfigError, match="observation must be one of"):
        Observation("induction_oracle")


def test_margin_loss_is_zero_only_when_the_demonstration_leads_by_the_margin():
    q = torch.tensor([[[0.0, 1.0, 0.2], [0.5, 0.0, 0.0]]])
    a = torch.tensor([[1, 0]])
    assert margin_loss(q, a, 0.1).item() == 0.0
    assert margin_loss(q, a, 0.6).item() == pytest.approx((0.0 + (0.6 - 0.5)) / 2)  # agent 0 leads by 0.8
    assert margin_loss(q, torch.tensor([[2, 0]]), 0.1).item() > 0


def test_a_warm_started_hint_model_imitates_the_tuned_rule_and_round_trips(tmp_path, simplified):
    """After the warm start alone (no episode's updates count: learning starts later than the run), the greedy
    policy does what the tuned rule does on validation days, the model records its observation, and it loads."""
    sc = simplified
    cfg = default_train_config(sc.name).with_overrides(
        episodes=2, observation="reactive_hint", warm_start_days=20, warm_start_updates=600, learning_starts=10**9,
        eval_every=1, select="mean", imitation_margin=0.2)
    run = run_job(TrainJob("marl", sc, cfg, 3, tmp_path / "m", summary_days=0, progress=False))
    m = read_manifest(run.path)
    assert m.floor.observation[-1] == HINT_FEATURE and m.extra["observation_hint"] == load_tuned(sc.name).to_dict()
    policy = VDNPolicy.load(run.path, sc.config.floor)
    assert policy.observation.name == "reactive_hint"
    floor = sc.floor()
    rule = ReactivePolicy(sc.config.floor, load_tuned(sc.name))
    groups = list(range(len(sc.groups)))
    learned = summarise(evaluate(floor, policy, groups, 2, [VALIDATION_SEED], sc.groups.labels))
    tuned = summarise(evaluate(floor, rule, groups, 2, [VALIDATION_SEED], sc.groups.labels))
    assert learned["mean"] == pytest.approx(tuned["mean"], abs=0.01)
    assert m.training.extra["selected_episode"] in (0, 1, 2)
    # a paper-observation floor signature does not fit this model's features, and a damaged hint is refused
    data = (run.path / "manifest.json").read_text().replace('"observation_hint"', '"observation_hint_gone"')
    (run.path / "manifest.json").write_text(data)
    with pytest.raises(ModelError, match="observation_hint"):
        load_model(run.path, sc.config.floor)


def test_a_stopped_vectorised_run_resumes_to_the_same_model(tmp_path, simplified):
    cfg = default_train_config("simplified").with_overrides(
        episodes=12, n_envs=4, learning_starts=20, eval_every=4, checkpoint_every=4, select="worst",
        buffer_size=500, observation="reactive_hint", warm_start_days=2, warm_start_updates=5)

    def run(run_dir, stop_at=None):
        return resumable_run(simplified, cfg, run_dir, stop_at)

    whole = run(tmp_path / "whole")
    with pytest.raises(Stop):
        run(tmp_path / "parts", stop_at=9)  # stops in the third round, after the checkpoint at episode 8
    assert (tmp_path / "parts" / CHECKPOINT / "state.json").is_file()
    resumed = run(tmp_path / "parts")
    for k, v in whole.net.state_dict().items():
        assert torch.equal(v, resumed.net.state_dict()[k])
    assert resumed.selected_episode == whole.selected_episode and resumed.updates == whole.updates > 0

    def rows(p):
        with open(p) as fh:
            return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(fh)]

    assert rows(tmp_path / "parts" / "curves.csv") == rows(tmp_path / "whole" / "curves.csv")


def test_exhaustive_selection_scores_next_states_in_the_networks_features(large_scale):
    cfg = default_train_config("large_scale").with_overrides(episodes=1, observation="reactive_hint",
                                                             learning_starts=10**9, eval_every=0)
    sel = ExhaustiveGroups("return", cfg.gamma, reward_scale(large_scale), None)
    res = train_vdn(large_scale, cfg, sel, 0, progress=False)
    assert sel.observation.name == "reactive_hint" and res.shape.n_features == sel.observation.n_features


def test_warm_start_settings_are_checked():
    with pytest.raises(ConfigError, match="warm_start_days"):
        default_train_config("simplified").with_overrides(warm_start_updates=10)
    with pytest.raises(ConfigError, match="n_envs"):
        default_train_config("simplified").with_overrides(n_envs=0)


def _online_selector(sc, cfg, seed=4, probe_every=3):
    from chute_mapper.learning.qnet import BanditNet
    from chute_mapper.learning.training.online_cb import OnlineBanditGroups

    torch.manual_seed(seed)
    cb = BanditNet(net_shape(sc, cfg, tuple(cfg.cb.hidden)), len(sc.groups))
    return OnlineBanditGroups(cb, cfg.with_cb(probe_every=probe_every), reward_scale(sc), seed=[seed, 6])


@pytest.mark.parametrize("feedback", ["bandit", "full"])
def test_online_q_cb_learns_during_drmarl_logs_its_hit_rate_and_resumes(tmp_path, simplified, feedback):
    sc = simplified
    cfg = default_train_config("simplified").with_overrides(episodes=8, n_envs=2, learning_starts=20, eval_every=4,
                                                            checkpoint_every=4, buffer_size=500
                                                            ).with_cb(feedback=feedback)
    before = {k: v.clone() for k, v in _online_selector(sc, cfg).cb.state_dict().items()}
    sel = _online_selector(sc, cfg)
    whole = train_vdn(sc, cfg, sel, 7, eval_groups=[0, 4, 8], curves_csv=tmp_path / "w.csv", progress=False,
                      run_dir=tmp_path / "whole")
    assert any(not torch.equal(before[k], v) for k, v in sel.cb.state_dict().items())  # Q_CB was refitted
    rates = [r["group_hit_rate"] for r in whole.curves]
    assert all(0.0 <= r <= 1.0 for r in rates) and sel.probes == -(-8 * sc.config.floor.n_steps // 3)
    assert whole.simulated_steps == 8 * 10 + sel.probes * (len(sc.groups) - 1)  # a probe runs every group
    if feedback == "full":  # every probe's targets for all groups are kept and fitted
        assert len(sel.full_buffer) == sel.probes and sel.full_buffer.arrays[3].shape[1:] == (len(sc.groups),)
    else:
        assert sel.full_buffer is None

    sel2 = stop_after(_online_selector(sc, cfg), 5)
    with pytest.raises(Stop):
        train_vdn(sc, cfg, sel2, 7, eval_groups=[0, 4, 8], progress=False, run_dir=tmp_path / "parts")
    resumed_sel = _online_selector(sc, cfg)
    resumed = train_vdn(sc, cfg, resumed_sel, 7, eval_groups=[0, 4, 8], progress=False, run_dir=tmp_path / "parts")
    for k, v in whole.net.state_dict().items():
        assert torch.equal(v, resumed.net.state_dict()[k])
    for k, v in sel.cb.state_dict().items():
        assert torch.equal(v, resumed_sel.cb.state_dict()[k])
    assert resumed_sel.hits == sel.hits and resumed_sel.probes == sel.probes


@pytest.mark.parametrize("probes, steps_probed", [("every", {0}), ("random", set(range(10)))])
def test_online_q_cb_probes_every_step_of_the_day_only_at_random(simplified, probes, steps_probed):
    """The simplified floor's days have 10 steps: "every" 10th step is the first step of each day, again and again;
    "random" probes (chance 1 / probe_every) reach every step of the day, at about the same rate."""
    sc = simplified
    cfg = default_train_config("simplified").with_cb(probes=probes)
    sel = _online_selector(sc, cfg, probe_every=10)
    observation = training_observation(cfg.observation, sc.name)
    sel.bind(observation, None)
    floor, probed = sc.floor(), []
    for day in range(40):
        obs = floor.reset([3, day], day % len(sc.groups))
        while not floor.done:
            step = floor.step_index
            res = sel.step(floor, observation.features(obs), reactive_action(obs, sc.config.floor))
            if res.simulated_steps > 1:
                probed.append(step)
            obs = floor.observe()
    assert set(probed) == steps_probed
    assert sel.probes == len(probed) and 20 <= len(probed) <= 60  # one step in 10 of 400, either way


def test_probe_schedule_is_checked():
    with pytest.raises(ConfigError, match="probes must be one of every, random, got 'sometimes'"):
        default_train_config("simplified").with_cb(probes="sometimes")


def test_the_selected_policy_keeps_the_online_q_cb_that_guided_it_and_a_resumed_run_too(tmp_path, simplified):
    """Checkpoint selection keeps an early policy; the Q_CB returned with it is Q_CB as it was then (not the one
    training ended with, which guided later policies), also after a stop and a resume in between."""
    import copy

    sc = simplified
    cfg = default_train_config("simplified").with_overrides(episodes=8, learning_starts=20, eval_every=2,
                                                            checkpoint_every=2, buffer_size=500, select="worst")
    snapshots = []

    def recording(sel):
        original = sel.episode_done

        def episode_done(group, rate):  # after each day, before its validation
            original(group, rate)
            snapshots.append(copy.deepcopy(sel.cb.state_dict()))

        sel.episode_done = episode_done
        return sel

    sel = recording(_online_selector(sc, cfg))
    whole = train_vdn(sc, cfg, sel, 7, eval_groups=[0, 4, 8], progress=False, run_dir=tmp_path / "whole")
    picked = whole.selected_episode
    assert picked < cfg.episodes  # this seed selects an early checkpoint, so the two states differ
    for k, v in sel.cb.state_dict().items():
        assert torch.equal(v, snapshots[picked - 1][k])
    assert any(not torch.equal(v, snapshots[-1][k]) for k, v in sel.cb.state_dict().items())

    with pytest.raises(Stop):
        train_vdn(sc, cfg, stop_after(_online_selector(sc, cfg), picked + 2), 7, eval_groups=[0, 4, 8],
                  progress=False, run_dir=tmp_path / "parts")
    resumed_sel = _online_selector(sc, cfg)
    resumed = train_vdn(sc, cfg, resumed_sel, 7, eval_groups=[0, 4, 8], progress=False, run_dir=tmp_path / "parts")
    assert resumed.selected_episode == picked
    for k, v in sel.cb.state_dict().items():
        assert torch.equal(v, resumed_sel.cb.state_dict()[k])


def test_drmarl_with_online_q_cb_saves_the_refitted_predictor(tmp_path, simplified):
    cfg = default_train_config("simplified").with_overrides(episodes=3, learning_starts=10).with_cb(episodes=2)
    run = run_job(TrainJob("drmarl", simplified, cfg, 1, tmp_path / "d", group_selection="cb_online",
                           summary_days=1, progress=False))
    assert read_manifest(run.path).group_selection == "cb_online"
    refit = read_manifest(run.path / "q_cb_online")
    assert refit.kind == "cb" and 0.0 <= refit.evaluation["argmin_hit_rate"] <= 1.0
    assert refit.training.extra["steps"] == 3 * simplified.config.floor.n_steps
    load_model(run.path / "q_cb_online", simplified.config.floor, kind="cb")


def test_dqfd_keeps_the_imitation_loss_on_demonstrations_during_rl(simplified, monkeypatch):
    """With imitation_weight_rl, the RL updates also fit the demonstrations: a run that starts from the same warm
    start agrees with the rule on more demonstrated actions than one without."""
    import chute_mapper.learning.training.loop as loop
    from chute_mapper.learning.qnet import q_values

    base = dict(episodes=6, observation="reactive_hint", warm_start_days=10, warm_start_updates=200,
                learning_starts=10, eval_every=0, imitation_margin=0.2, lr=3e-3)
    made = []
    original = loop._parts
    monkeypatch.setattr(loop, "_parts", lambda *a, **kw: made.append(original(*a, **kw)) or made[-1])
    agree = {}
    for w in (0.0, 5.0):
        cfg = default_train_config("simplified").with_overrides(**base, imitation_weight_rl=w)
        res = train_vdn(simplified, cfg, EpisodeGroups([0, 4, 8]), 2, progress=False)
        demos = made[-1]["demos"]
        q = q_values(res.net, demos.arrays[0][: demos.size])
        agree[w] = float((q.argmax(-1) == demos.arrays[1][: demos.size]).mean())
    assert agree[5.0] > agree[0.0]


def test_group_dro_over_days_raises_the_weight_of_the_groups_whose_days_go_worst():
    from chute_mapper.learning.training.groups import GroupDROEpisodes

    sel = GroupDROEpisodes(3, eta=0.5)
    rng = np.random.default_rng(0)
    assert np.allclose(sel.probabilities(), 1 / 3)
    g = sel.episode_group(rng, 3)
    sel.episode_done(g, 0.3)  # log-weight += eta * loss / (the probability it was drawn with, 1/3)
    assert sel.log_w[g] == pytest.approx(0.5 * 0.3 * 3) and sel.drawn == []
    losses = {0: 0.3, 1: 0.0, 2: 0.05}
    for _ in range(200):
        drawn = [sel.episode_group(rng, 3) for _ in range(4)]  # a lockstep round: four days drawn, then done
        for d in drawn:
            sel.episode_done(d, losses[d])
    p = sel.probabilities()
    assert p[0] > 0.9 and p[1] < p[2]


def test_drmarl_with_group_dro_over_days_keeps_each_days_group_and_resumes(tmp_path, simplified):
    from chute_mapper.learning.training.groups import GroupDROEpisodes

    sc = simplified
    cfg = default_train_config("simplified").with_overrides(episodes=8, n_envs=2, learning_starts=20, eval_every=4,
                                                            checkpoint_every=4, buffer_size=500, group_dro_eta=2.0)
    sel = GroupDROEpisodes(len(sc.groups), cfg.group_dro_eta)
    whole = train_vdn(sc, cfg, sel, 7, eval_groups=[0, 4, 8], progress=False, run_dir=tmp_path / "whole")
    assert whole.simulated_steps == 8 * sc.config.floor.n_steps  # one group per step: the day's own
    assert (sel.log_w > 0).sum() == len({r["group"] for r in whole.curves})  # every drawn day moved its group
    sel2 = stop_after(GroupDROEpisodes(len(sc.groups), cfg.group_dro_eta), 5)
    with pytest.raises(Stop):
        train_vdn(sc, cfg, sel2, 7, eval_groups=[0, 4, 8], progress=False, run_dir=tmp_path / "parts")
    resumed_sel = GroupDROEpisodes(len(sc.groups), cfg.group_dro_eta)
    resumed = train_vdn(sc, cfg, resumed_sel, 7, eval_groups=[0, 4, 8], progress=False, run_dir=tmp_path / "parts")
    for k, v in whole.net.state_dict().items():
        assert torch.equal(v, resumed.net.state_dict()[k])
    np.testing.assert_array_equal(resumed_sel.log_w, sel.log_w)
