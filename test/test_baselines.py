from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from chute_mapper.mapping.baselines import (
    RandomPolicy,
    ReactivePolicy,
    StaticPolicy,
    forecast_distribution,
    make_baseline,
    static_targets,
)
from chute_mapper.mapping.runner import simulate
from sim_node.config import FloorConfig
from sim_node.fallback import take_top_units
from sim_node.floor import FloorObservation


def _obs(cfg: FloorConfig, budget, chutes, recirc_last, step=0):
    D = cfg.n_destinations
    return FloorObservation(
        cfg=cfg, step=step, budget=budget, chutes_assigned=np.asarray(chutes),
        recirculated_total=np.asarray(recirc_last), recirculated_last=np.asarray(recirc_last),
        vehicle_load=np.zeros(D, int), steps_to_departure=np.zeros(D, int), closed=np.zeros(D, bool),
    )


@pytest.mark.parametrize("name", ["simplified", "large_scale"])
@pytest.mark.parametrize("policy", ["static", "reactive", "random"])
def test_every_baseline_acts_feasibly_all_day(request, name, policy):
    sc = request.getfixturevalue(name)
    cfg = sc.config.floor
    floor = sc.floor()
    for g in (0, len(sc.groups) - 1):
        pol = make_baseline(policy, cfg, sc.groups.distributions[g], seed=1)
        obs = floor.reset(0, g)
        pol.reset(0)
        while not floor.done:
            a = pol.act(obs)
            assert a.dtype == np.int64 and a.min() >= 0 and a.max() <= cfg.action_max
            assert a.sum() <= obs.budget
            floor.step(a)
            obs = floor.observe()


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_baselines_respect_any_budget(large_scale, data):
    cfg = large_scale.config.floor
    D = cfg.n_destinations
    budget = data.draw(st.integers(0, cfg.n_chutes))
    chutes = np.array(data.draw(st.lists(st.integers(0, 3), min_size=D, max_size=D)))
    recirc = np.array(data.draw(st.lists(st.integers(0, 400), min_size=D, max_size=D)))
    obs = _obs(cfg, budget, chutes, recirc)
    for pol in (ReactivePolicy(cfg), StaticPolicy(cfg, large_scale.groups.distributions[3]), RandomPolicy(cfg, 0)):
        a = pol.act(obs)
        assert a.sum() <= budget and a.min() >= 0 and a.max() <= cfg.action_max


def test_static_targets_cover_every_active_destination(large_scale, simplified):
    for sc in (large_scale, simplified):
        cfg = sc.config.floor
        for dist in sc.groups.distributions:
            t = static_targets(cfg, dist)
            assert t.sum() <= cfg.n_chutes
            active = dist.expected_counts().sum(axis=0) >= 1
            if active.sum() <= cfg.n_chutes:
                assert np.all(t[active] >= 1) and np.all(t[~active] == 0)
            share = dist.destination_shares()
            top = int(np.argmax(share))
            assert t[top] == t.max()


def test_static_plan_asks_for_its_deficit_only(large_scale):
    cfg = large_scale.config.floor
    pol = StaticPolicy(cfg, large_scale.groups.distributions[0])
    a = pol.act(_obs(cfg, 187, pol.target, np.zeros(120, int)))
    assert a.sum() == 0  # plan complete: nothing more
    held = pol.target.copy()
    held[5] = 0
    a = pol.act(_obs(cfg, 187, held, np.zeros(120, int)))
    assert a[5] == min(pol.target[5], cfg.action_max) and a.sum() == a[5]


def test_reactive_serves_the_most_recirculation_per_chute_first(large_scale):
    cfg = large_scale.config.floor
    recirc = np.zeros(120, int)
    recirc[[3, 7]] = [60, 200]  # 3 and 10 chutes' worth
    a = ReactivePolicy(cfg).act(_obs(cfg, 4, np.zeros(120, int), recirc))
    assert a[7] >= 3 and a.sum() == 4
    a = ReactivePolicy(cfg).act(_obs(cfg, 187, np.zeros(120, int), recirc))
    assert a[3] == 3 and a[7] == 10 and a.sum() == 13
    assert ReactivePolicy(cfg).act(_obs(cfg, 187, np.zeros(120, int), np.zeros(120, int))).sum() == 0


def test_random_policy_is_uniform_over_feasible_joint_actions():
    cfg = FloorConfig(
        n_destinations=3, n_chutes=3, n_steps=1, step_minutes=5, action_max=2, chute_capacity=1,
        vehicle_capacity=None, induct_capacity=None, recirculation_reenters=True, chute_cost=0,
    )
    obs = _obs(cfg, 3, np.zeros(3, int), np.zeros(3, int))
    pol = RandomPolicy(cfg, seed=0)
    feasible = [(a, b, c) for a in range(3) for b in range(3) for c in range(3) if a + b + c <= 3]
    n = 200 * len(feasible)
    counts = Counter(tuple(pol.act(obs)) for _ in range(n))
    assert set(counts) == set(feasible)
    observed = np.array([counts[f] for f in feasible])
    assert stats.chisquare(observed).pvalue > 1e-3
    assert len(feasible) == 17


def test_take_top_units_takes_whole_prefixes_in_gain_order():
    m = np.array([[5.0, 4.0, 0.0], [4.5, 1.0, 0.5]])
    np.testing.assert_array_equal(take_top_units(m, 3), [2, 1])
    np.testing.assert_array_equal(take_top_units(m, 0), [0, 0])
    np.testing.assert_array_equal(take_top_units(m, 99), [2, 3])


def test_forecasts(large_scale):
    years = large_scale.years()
    g = large_scale.groups
    assert forecast_distribution(g, years, "group", 4) is g.distributions[4]
    y4 = forecast_distribution(g, years, "year4", 0)
    np.testing.assert_allclose(y4.probs, g.probs()[16:].mean(axis=0))
    with pytest.raises(ValueError, match="no group belongs to year 9"):
        forecast_distribution(g, years, "year9", 0)
    with pytest.raises(ValueError, match="unknown forecast"):
        forecast_distribution(g, years, "tomorrow", 0)


def test_simulate_reports_one_based_groups_and_repeats(simplified):
    floor = simplified.floor()
    r1 = simulate(floor, ReactivePolicy(simplified.config.floor), 2, 2, 5)
    r2 = simulate(floor, ReactivePolicy(simplified.config.floor), 2, 2, 5)
    assert r1.group == 3 and len(r1.days) == 2
    assert r1.days == r2.days
    assert r1.days[0] != r1.days[1]
