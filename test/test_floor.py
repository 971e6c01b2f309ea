import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from chute_mapper.mapping.baselines import RandomPolicy, ReactivePolicy
from sim_node.config import FloorConfig
from sim_node.floor import FEATURE_NAMES, Floor, FloorDynamics, InfeasibleActionError
from sim_node.induction import GroupSet, InductionDistribution


def _policy_actions(floor, policy, steps=None):
    obs = floor.observe()
    out = []
    while not floor.done and (steps is None or len(out) < steps):
        a = policy.act(obs)
        out.append(a)
        floor.step(a)
        obs = floor.observe()
    return out


@pytest.mark.parametrize("name", ["simplified", "large_scale"])
@pytest.mark.parametrize("policy_cls", [ReactivePolicy, RandomPolicy])
def test_packages_are_conserved_at_every_step(request, name, policy_cls):
    sc = request.getfixturevalue(name)
    floor = sc.floor()
    policy = policy_cls(sc.config.floor)
    for group in (0, len(sc.groups) - 1):
        obs = floor.reset([7, group], group)
        policy.reset(3)
        while not floor.done:
            floor.step(policy.act(obs))
            obs = floor.observe()
            assert floor.conservation_error() == 0
            s = floor.state
            assert (s.sorted == s.shipped + s.vehicle_load).all()
            assert floor.budget() >= 0
        m = floor.metrics()
        assert m.throughput + m.unsorted_end == m.arrived
        assert m.arrived == sc.groups.volume * (sc.config.floor.n_steps if sc.groups.mode == "per_step" else 1)


def test_simplified_day_splits_exactly_into_throughput_and_recirculation(simplified):
    """App. C / Table 1: recirculated packages leave the floor, so throughput + recirc amount = 12,000."""
    floor = simplified.floor()
    floor.reset(0, 4)
    _policy_actions(floor, ReactivePolicy(simplified.config.floor))
    m = floor.metrics()
    assert m.arrived == 12000
    assert m.throughput + m.recirculation_amount == 12000
    assert m.recirculation_rate == pytest.approx(m.recirculation_amount / 12000)


@pytest.mark.parametrize("name", ["simplified", "large_scale"])
def test_same_seed_and_actions_give_the_identical_trajectory(request, name):
    sc = request.getfixturevalue(name)
    a, b = sc.floor(), sc.floor()
    a.reset([5, 1], 2)
    b.reset([5, 1], 2)
    pol = RandomPolicy(sc.config.floor, seed=1)
    while not a.done:
        act = pol.act(a.observe())
        oa, ob = a.step(act), b.step(act)
        assert a.state.equals(b.state)
        np.testing.assert_array_equal(oa.rewards, ob.rewards)
    c = sc.floor()
    c.reset([5, 2], 2)
    c.step(np.zeros(sc.config.floor.n_destinations, dtype=int))
    a.reset([5, 1], 2)
    a.step(np.zeros(sc.config.floor.n_destinations, dtype=int))
    assert not np.array_equal(a.state.arrived, c.state.arrived)  # another seed is another day


def test_over_budget_action_raises_naming_step_budget_and_total(large_scale):
    floor = large_scale.floor()
    floor.reset(0, 0)
    cfg = large_scale.config.floor
    a = np.full(cfg.n_destinations, 2)  # 240 > 187
    before = floor.state.copy()
    with pytest.raises(InfeasibleActionError) as exc:
        floor.step(a)
    msg = str(exc.value)
    assert "step 0" in msg and "240" in msg and "187" in msg
    assert floor.state.equals(before)  # nothing applied


@pytest.mark.parametrize(
    "action, match",
    [
        (lambda D: np.full(D, 11), "outside 0..10"),
        (lambda D: np.concatenate([[-1], np.zeros(D - 1)]).astype(int), "outside 0..10"),
        (lambda D: np.zeros(D - 1, dtype=int), "one entry per destination"),
        (lambda D: np.full(D, 0.5), "integers"),
        (lambda D: np.full(D, np.nan), "integers"),
    ],
)
def test_actions_outside_the_range_or_shape_are_refused(large_scale, action, match):
    floor = large_scale.floor()
    floor.reset(0, 0)
    with pytest.raises(InfeasibleActionError, match=match):
        floor.step(action(large_scale.config.floor.n_destinations))


def test_whole_float_actions_are_accepted(simplified):
    floor = simplified.floor()
    floor.reset(0, 0)
    floor.step(np.array([1.0] * 5 + [0.0] * 15))
    assert floor.budget() == 5


@pytest.mark.parametrize("name", ["simplified", "large_scale"])
def test_snapshot_restore_gives_back_the_same_future(request, name):
    sc = request.getfixturevalue(name)
    floor = sc.floor()
    floor.reset(11, 1)
    pol = ReactivePolicy(sc.config.floor)
    _policy_actions(floor, pol, steps=3)
    snap = floor.snapshot()
    first = _policy_actions(floor, pol, steps=4)
    state_after = floor.state.copy()
    floor.restore(snap)
    assert floor.state.equals(snap.state)
    for a in first:
        floor.step(a)
    assert floor.state.equals(state_after)


@pytest.mark.parametrize("name", ["simplified", "large_scale"])
def test_batched_step_equals_the_sequential_step_for_each_group(request, name):
    sc = request.getfixturevalue(name)
    floor = sc.floor()
    floor.reset(21, 0)
    pol = ReactivePolicy(sc.config.floor)
    _policy_actions(floor, pol, steps=5)
    a = pol.act(floor.observe())
    snap = floor.snapshot()
    batched = floor.step_all_groups(a)
    assert floor.state.equals(snap.state)  # the floor itself did not move
    assert batched.state.batch == len(sc.groups)
    for g in range(len(sc.groups)):
        floor.restore(snap)
        out = floor.step(a, group=g)
        got = batched.state.take(g)
        for field in got.ARRAYS:
            np.testing.assert_array_equal(getattr(got, field), getattr(floor.state, field), err_msg=field)
        np.testing.assert_array_equal(batched.outcome.rewards[g], out.rewards)
        np.testing.assert_array_equal(batched.outcome.arrivals[g], out.arrivals)
        assert floor.group == 0  # a one-step override does not change the day's group


def test_commit_continues_from_the_chosen_copy(large_scale):
    floor = large_scale.floor()
    floor.reset(3, 5)
    pol = ReactivePolicy(large_scale.config.floor)
    _policy_actions(floor, pol, steps=10)
    a = pol.act(floor.observe())
    snap = floor.snapshot()
    batched = floor.step_all_groups(a)
    worst = int(np.argmin(batched.outcome.rewards.sum(axis=1)))
    got = floor.commit(batched, worst)
    committed = floor.state.copy()
    floor.restore(snap)
    want = floor.step(a, group=worst)
    for field in committed.ARRAYS:
        np.testing.assert_array_equal(getattr(committed, field), getattr(floor.state, field))
    for field in dataclasses.fields(want):  # commit returns the copy's outcome as step does
        np.testing.assert_array_equal(getattr(got, field.name), getattr(want, field.name), err_msg=field.name)
    assert floor.group == 5


def test_group_switch_changes_the_arrivals(large_scale):
    floor = large_scale.floor()
    floor.reset(0, 0)
    z = np.zeros(large_scale.config.floor.n_destinations, dtype=int)
    snap = floor.snapshot()
    x0 = floor.step(z).arrivals
    floor.restore(snap)
    floor.set_group(20)
    x20 = floor.step(z).arrivals
    assert not np.array_equal(x0, x20)
    with pytest.raises(ValueError, match="0..20"):
        floor.set_group(21)


def test_rewards_follow_the_configured_formula(large_scale, simplified):
    for sc, cost in ((large_scale, 2.0), (simplified, 0.0)):
        floor = sc.floor()
        floor.reset(0, 0)
        a = np.zeros(sc.config.floor.n_destinations, dtype=int)
        a[:3] = 1
        out = floor.step(a)
        np.testing.assert_allclose(out.rewards, -out.recirculated - cost * a)


def _tiny(**overrides) -> tuple[FloorConfig, GroupSet]:
    base = dict(
        n_destinations=2, n_chutes=4, n_steps=6, step_minutes=5, action_max=2, chute_capacity=10,
        vehicle_capacity=25, induct_capacity=None, recirculation_reenters=True, chute_cost=2.0, departures=None,
    )
    base.update(overrides)
    cfg = FloorConfig(**base)
    p = np.zeros((cfg.n_steps, 2))
    p[:, 0] = 1.0  # every package goes to destination 0
    return cfg, GroupSet([InductionDistribution("all-to-0", p, 12, "per_step")])


def test_chutes_persist_until_the_vehicle_is_full():
    cfg, gs = _tiny()
    floor = Floor(cfg, gs)
    floor.reset(0, 0)
    out = floor.step([2, 0])  # 12 arrive, 2 chutes sort 12 -> load 12
    assert out.sorted[0] == 12 and not out.released[0] and floor.budget() == 2
    out = floor.step([0, 0])  # load would be 24 < 25: still held
    assert floor.state.chutes[0, 0] == 2
    out = floor.step([0, 0])  # room for 1 only: vehicle full, chutes released, 11 recirculate
    assert out.sorted[0] == 1 and out.recirculated[0] == 11 and out.released[0]
    assert floor.state.chutes[0, 0] == 0 and floor.budget() == 4
    assert floor.state.vehicle_load[0, 0] == 0 and floor.state.shipped[0, 0] == 25


def test_departures_release_chutes_and_the_final_one_closes_the_destination():
    from sim_node.config import DepartureConfig

    cfg, gs = _tiny(vehicle_capacity=None, departures=DepartureConfig(periods_steps=(3,), seed=0))
    dyn = FloorDynamics.build(cfg)
    floor = Floor(cfg, gs)
    floor.reset(0, 0)
    last = int(dyn.last_departure[0])
    for t in range(cfg.n_steps):
        held_before = floor.state.chutes[0, 0]
        out = floor.step([1 if held_before == 0 else 0, 0])
        assert bool(out.released[0]) == bool(dyn.departs[t, 0] or t >= last)
        if t >= last:
            assert floor.observe().closed[0]
    assert floor.conservation_error() == 0


def test_packages_left_at_the_final_departure_miss_the_day():
    cfg, gs = _tiny(vehicle_capacity=None)
    floor = Floor(cfg, gs)
    floor.reset(0, 0)
    for _ in range(cfg.n_steps):
        floor.step([0, 0])  # never any chute: everything recirculates until the day ends
    m = floor.metrics()
    assert m.throughput == 0 and m.missed_departure == m.arrived == 72
    assert m.recirculation_amount == sum(12 * k for k in range(1, 7))  # the backlog recirculates each step


def test_induct_capacity_holds_the_excess_in_the_induct_buffer():
    cfg, gs = _tiny(induct_capacity=5, vehicle_capacity=None)
    floor = Floor(cfg, gs)
    floor.reset(0, 0)
    out = floor.step([2, 0])
    assert out.inducted[0] == 5 and floor.state.induct[0, 0] == 7 and out.sorted[0] == 5


def test_observation_features_have_the_documented_layout(large_scale):
    floor = large_scale.floor()
    obs = floor.reset(0, 0)
    f = obs.features()
    assert f.shape == (120, len(FEATURE_NAMES)) and f.dtype == np.float32
    assert np.all(f[:, FEATURE_NAMES.index("chutes_available")] == 1.0)
    floor.step(np.concatenate([[10], np.zeros(119, dtype=int)]))
    f = floor.observe().features()
    assert f[0, FEATURE_NAMES.index("chutes_assigned")] == pytest.approx(10 / (187 / 120))
    assert f[0, FEATURE_NAMES.index("step_fraction")] == pytest.approx(1 / 132)


def test_the_day_must_be_reset_and_ends(simplified):
    floor = simplified.floor()
    with pytest.raises(RuntimeError, match="reset"):
        floor.observe()
    floor.reset(0, 0)
    for _ in range(10):
        floor.step(np.zeros(20, dtype=int))
    with pytest.raises(RuntimeError, match="day is over"):
        floor.step(np.zeros(20, dtype=int))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), group=st.integers(0, 8), data=st.data())
def test_any_feasible_action_sequence_keeps_the_invariants(simplified, seed, group, data):
    cfg = simplified.config.floor
    floor = simplified.floor()
    floor.reset(seed, group)
    while not floor.done:
        budget = floor.budget()
        picks = data.draw(st.lists(st.integers(0, cfg.n_destinations - 1), max_size=budget, unique=True))
        a = np.zeros(cfg.n_destinations, dtype=int)
        a[picks] = 1
        floor.step(a)
        assert floor.conservation_error() == 0
        assert 0 <= floor.budget() <= cfg.n_chutes
        assert floor.state.chutes.sum() <= cfg.n_chutes


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31), total=st.integers(11, 20))
def test_every_over_budget_action_is_refused_and_changes_nothing(simplified, seed, total):
    floor = simplified.floor()
    floor.reset(seed, 0)
    a = np.zeros(20, dtype=int)
    a[:total] = 1
    before = floor.state.copy()
    with pytest.raises(InfeasibleActionError, match=f"asks for {total} new chutes but only 10"):
        floor.step(a)
    assert floor.state.equals(before)


def test_batched_features_equal_each_copys_observation(large_scale):
    from sim_node.floor import state_features

    floor = large_scale.floor()
    floor.reset(2, 3)
    pol = ReactivePolicy(large_scale.config.floor)
    _policy_actions(floor, pol, steps=100)
    batched = floor.step_all_groups(pol.act(floor.observe()))
    feats = state_features(floor.dyn, batched.state)
    snap = floor.snapshot()
    for g in (0, 7, 20):
        floor.restore(snap)
        floor.commit(batched, g)
        np.testing.assert_array_equal(feats[g], floor.observe().features())


def test_a_recorded_day_replays_exactly(large_scale):
    floor = large_scale.floor()
    floor.reset(4, 6)
    pol = ReactivePolicy(large_scale.config.floor)
    actions = _policy_actions(floor, pol)
    arrivals = floor.state.arrived  # cumulative; rebuild per step below
    m1 = floor.metrics()
    floor.reset(4, 6)
    per_step = []
    for a in actions:
        per_step.append(floor.step(a).arrivals)
    rec = np.stack(per_step)
    assert rec.sum() == arrivals.sum()
    floor.reset_recorded(rec)
    for a in actions:
        floor.step(a)
    assert floor.metrics() == m1
    with pytest.raises(ValueError, match="shaped"):
        floor.reset_recorded(rec[:-1])
    floor.reset_recorded(rec)
    with pytest.raises(ValueError, match="recorded day"):
        floor.step_all_groups(actions[0])
