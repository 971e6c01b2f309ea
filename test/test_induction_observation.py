"""The ``induction`` observation set (issue 10, "Observation"): the previous step's new packages per destination,
as the floor keeps them in process and as the mapper hears them on ``floor/induction`` (it waits for them, and
decides with zeros, counted, when one never comes)."""

import dataclasses

import numpy as np
import pytest

from chute_mapper.learning.learned_policy import VDNPolicy
from chute_mapper.learning.model_io import read_manifest
from chute_mapper.learning.observation import HINT_FEATURE, INDUCTION_FEATURE, Observation, training_observation
from chute_mapper.learning.training.config import default_train_config
from chute_mapper.learning.training.train import TrainJob, run_job
from chute_mapper.mapping.runner import run_day
from chute_mapper.ros.guarded_mapper import DayRecord, GuardedMapper
from sim_node import topics as T
from sim_node.fallback import reactive_action
from sim_node.floor import FloorObservation
from sim_node.seeds import day_seed


def test_the_floor_keeps_the_previous_steps_arrivals(simplified):
    floor = simplified.floor()
    obs = floor.reset([0, 0], 1)
    assert obs.arrived_last is not None and not obs.arrived_last.any()
    for _ in range(5):
        out = floor.step(reactive_action(obs, simplified.config.floor))
        obs = floor.observe()
        np.testing.assert_array_equal(obs.arrived_last, out.arrivals[0] if out.arrivals.ndim == 2 else out.arrivals)
    assert obs.arrived_last.sum() > 0


def test_the_induction_set_is_the_hint_set_plus_arrivals_per_chute(large_scale):
    cfg = large_scale.config.floor
    obs_set, hint_set = (training_observation(n, "large_scale") for n in ("induction", "reactive_hint"))
    assert obs_set.names == (*hint_set.names, INDUCTION_FEATURE) and obs_set.names[-2] == HINT_FEATURE
    assert obs_set.needs_induction and not hint_set.needs_induction and not Observation().needs_induction
    floor = large_scale.floor()
    obs = floor.reset([1], 6)
    for _ in range(15):
        floor.step(reactive_action(obs, cfg))
        obs = floor.observe()
    f = obs_set.features(obs)
    assert f.shape == (120, obs_set.n_features)
    np.testing.assert_array_equal(f[:, :-1], hint_set.features(obs))
    np.testing.assert_allclose(f[:, -1], obs.arrived_last / cfg.chute_capacity, rtol=1e-6)
    batched = floor.step_all_groups(np.zeros(120, dtype=np.int64))
    bf = obs_set.state_features(floor.dyn, batched.state)
    assert np.array_equal(bf[7], obs_set.features(FloorObservation.of(floor.dyn, batched.state, 7)))
    assert not np.array_equal(bf[7][:, -1], bf[3][:, -1])  # each group's own arrivals
    with pytest.raises(ValueError, match="needs the previous step's induction"):
        obs_set.features(dataclasses.replace(obs, arrived_last=None))


@pytest.fixture(scope="module")
def induction_model(tmp_path_factory, simplified):
    """A small induction model (an untrained network decides through every feature, arrivals included)."""
    cfg = default_train_config(simplified.name).with_overrides(
        episodes=1, observation="induction", learning_starts=10**9, eval_every=0, checkpoint_every=0)
    run = run_job(TrainJob("marl", simplified, cfg, 0, tmp_path_factory.mktemp("m") / "m", summary_days=0,
                           progress=False))
    return run.path, VDNPolicy.load(run.path, simplified.config.floor)


def test_an_induction_model_records_its_set_and_decides_on_the_arrivals(simplified, induction_model):
    path, policy = induction_model
    m = read_manifest(path)
    assert m.floor.observation[-1] == INDUCTION_FEATURE and "observation_hint" in m.extra
    assert policy.observation.name == "induction"
    floor = simplified.floor()
    obs = floor.reset([0, 0], 2)
    for _ in range(5):
        floor.step(policy.act(obs))
        obs = floor.observe()
    q = policy.q_values(policy.observation.features(obs))
    q_zero = policy.q_values(policy.observation.features(dataclasses.replace(obs, arrived_last=0 * obs.arrived_last)))
    assert not np.allclose(q, q_zero)  # the arrivals reach Q'


def _induction(step, day, arrived):
    return T.table_msg(T.INDUCTION_FIELDS, {"step": step, "day": day, "arrived": arrived}, len(arrived))


def test_the_mapper_fed_the_sims_tables_maps_an_induction_model_as_in_process(simplified, induction_model):
    """States as parsed from ``floor/state`` (no arrivals) plus ``floor/induction`` after each step: the same day as
    the in-process runner, and each state waits for the previous step's induction."""
    path, policy = induction_model
    warnings = []
    mapper = GuardedMapper(policy, simplified.config, path, "tuned_reactive", {"seed": 0}, warnings.append)
    assert mapper.needs_induction
    floor = simplified.floor()
    day, group = 0, 3
    obs = floor.reset(day_seed(0, day), group)
    waited = 0
    while not floor.done:
        step = obs.step
        waited += mapper.waits_for_induction(day, step)
        table_obs = dataclasses.replace(obs, arrived_last=None)  # what observation_from_table gives
        out = floor.step(mapper.decide(day, step, table_obs).action)
        assert not mapper.waits_for_induction(day, step)  # its own step's induction is not needed yet
        mapper.on_induction(_induction(step, day, out.arrivals[0] if out.arrivals.ndim == 2 else out.arrivals))
        assert step + 1 == simplified.config.floor.n_steps or not mapper.waits_for_induction(day, step + 1)
        obs = floor.observe()
    assert waited == 0  # in the sim's order the induction is always there in time
    assert floor.metrics().to_dict() == run_day(simplified.floor(), policy, group, 0, day).to_dict()
    reports = [x.values for x in mapper.drain() if isinstance(x, DayRecord)]
    assert reports and reports[-1]["induction_missing"] == 0
    assert not [w for w in warnings if "no usable induction" in w]


def test_a_missing_induction_is_waited_for_then_counted_and_decided_with_zeros(simplified, induction_model):
    path, policy = induction_model
    warnings = []
    mapper = GuardedMapper(policy, simplified.config, path, "off", {"seed": 0}, warnings.append)
    floor = simplified.floor()
    obs = floor.reset(day_seed(0, 1), 0)
    assert not mapper.waits_for_induction(1, 0)
    out = floor.step(mapper.decide(1, 0, dataclasses.replace(obs, arrived_last=None)).action)
    obs = floor.observe()
    assert mapper.waits_for_induction(1, 1)  # step 0's induction has not come
    got = mapper.decide(1, 1, dataclasses.replace(obs, arrived_last=None)).action  # waited long enough
    want = policy.decide(dataclasses.replace(obs, arrived_last=np.zeros_like(obs.arrived_last))).action
    np.testing.assert_array_equal(got, want)
    assert mapper.induction_missing == 1
    assert sum("no usable induction of step 0" in w for w in warnings) == 1
    mapper.on_induction(_induction(0, 1, out.arrivals.reshape(-1)))  # late: it does not count as step 1's
    assert mapper.waits_for_induction(1, 2)


def test_the_induction_hint_set_asks_the_tuned_induction_rule(large_scale):
    from chute_mapper.mapping.induction_rule import InductionParams, induction_action
    from chute_mapper.mapping.tuning import load_tuned
    from sim_node.config import ConfigError
    from sim_node.fallback import ReactiveParams

    cfg = large_scale.config.floor
    obs_set = training_observation("induction_hint", "large_scale")
    assert obs_set.hint == load_tuned("large_scale", rule="induction") and obs_set.needs_induction
    assert obs_set.names[-2:] == (INDUCTION_FEATURE, "induction_new_chutes")
    floor = large_scale.floor()
    obs = floor.reset([2], 9)
    for _ in range(12):
        floor.step(induction_action(obs, cfg, obs_set.hint))
        obs = floor.observe()
    f = obs_set.features(obs)
    want = induction_action(obs, cfg, obs_set.hint) / cfg.action_max
    np.testing.assert_allclose(f[:, -1], want, rtol=1e-6)
    assert want.sum() > 0
    np.testing.assert_allclose(f[:, -2], obs.arrived_last / cfg.chute_capacity, rtol=1e-6)
    assert Observation("induction_hint").hint == InductionParams()
    with pytest.raises(ConfigError, match="asks the induction rule"):
        Observation("induction_hint", ReactiveParams())
    back = Observation.from_manifest(obs_set.names, obs_set.to_manifest(), "m")
    assert back == obs_set


def test_a_model_warm_started_on_the_induction_rule_imitates_it(tmp_path, simplified):
    """``demonstrator: tuned_induction``: the warm start's days are the tuned induction rule's, and a model that only
    imitated them (no RL updates) maps validation days as that rule does."""
    from chute_mapper.mapping.baselines import make_baseline
    from chute_mapper.mapping.evaluation import evaluate, summarise
    from sim_node.seeds import VALIDATION_SEED

    sc = simplified
    cfg = default_train_config(sc.name).with_overrides(
        episodes=1, observation="induction_hint", demonstrator="tuned_induction", warm_start_days=20,
        warm_start_updates=600, learning_starts=10**9, eval_every=1, select="mean", imitation_margin=0.2)
    run = run_job(TrainJob("marl", sc, cfg, 3, tmp_path / "m", summary_days=0, progress=False))
    policy = VDNPolicy.load(run.path, sc.config.floor)
    assert policy.observation.name == "induction_hint"
    assert read_manifest(run.path).training.config["demonstrator"] == "tuned_induction"
    rule = make_baseline("tuned_induction", sc.config.floor, scenario=sc.name)
    groups = list(range(len(sc.groups)))
    learned = summarise(evaluate(sc.floor(), policy, groups, 2, [VALIDATION_SEED], sc.groups.labels))
    tuned = summarise(evaluate(sc.floor(), rule, groups, 2, [VALIDATION_SEED], sc.groups.labels))
    assert learned["mean"] == pytest.approx(tuned["mean"], abs=0.01)


def test_the_warm_start_demonstrates_the_rule_it_is_told_to(large_scale):
    from chute_mapper.learning.training.loop import WARM_SEED_TAG, demonstrations
    from chute_mapper.mapping.baselines import make_baseline

    fcfg = large_scale.config.floor
    obs_set = training_observation("induction_hint", "large_scale")
    acts = {}
    for rule in ("tuned_induction", "tuned_reactive"):
        cfg = default_train_config("large_scale").with_overrides(warm_start_days=1, demonstrator=rule)
        trs = list(demonstrations(large_scale, cfg, 4, [6], obs_set))
        assert len(trs) == fcfg.n_steps and trs[-1].done
        acts[rule] = np.stack([tr.a for tr in trs])
        policy, floor = make_baseline(rule, fcfg, scenario="large_scale"), large_scale.floor()
        obs = floor.reset([4, WARM_SEED_TAG, 0], 6)
        for tr in trs:
            np.testing.assert_array_equal(tr.a, policy.act(obs))
            np.testing.assert_array_equal(tr.s, obs_set.features(obs))
            floor.step(tr.a)
            obs = floor.observe()
    assert not np.array_equal(acts["tuned_induction"], acts["tuned_reactive"])
