import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from chute_mapper.mapping.allocation import AllocationError, allocate, allocate_batch, best_values, objective


def _brute(q, budget):
    N, A1 = q.shape
    best = -np.inf
    for a in itertools.product(range(A1), repeat=N):
        if sum(a) <= budget:
            best = max(best, objective(q, np.array(a)))
    return best


def _instances(n, seed=0):
    rng = np.random.default_rng(seed)
    for k in range(n):
        N = int(rng.integers(1, 16))
        A1 = int(rng.integers(2, 7))
        kind = k % 6
        if kind == 5:  # concave rows (diminishing returns) mixed with arbitrary ones: both DP paths
            g = -np.sort(-np.abs(rng.normal(size=(N, A1 - 1))), axis=1)
            q = np.concatenate([rng.normal(size=(N, 1)), g], axis=1).cumsum(axis=1)
            mixed = rng.random(N) < 0.4
            q[mixed] = rng.normal(size=(int(mixed.sum()), A1))
        elif kind == 0:
            q = np.round(rng.normal(size=(N, A1)))  # many ties
        elif kind == 1:
            q = -np.abs(rng.normal(size=(N, A1))) * 5  # all negative
        elif kind == 2:
            q = np.cumsum(rng.normal(size=(N, A1)), axis=1)  # random walks: non-concave
        elif kind == 3:
            q = np.zeros((N, A1))  # everything tied
        else:
            q = rng.normal(size=(N, A1)) * 100
        budget = [0, int(rng.integers(0, N * (A1 - 1) + 1)), N * (A1 - 1) + int(rng.integers(1, 5))][k % 3]
        yield q, budget


def test_dp_and_ortools_agree_on_1000_instances():
    checked = 0
    for q, budget in _instances(1000):
        a_dp, a_or = allocate(q, budget, "dp"), allocate(q, budget, "ortools")
        for a in (a_dp, a_or):
            assert a.dtype == np.int64 and a.shape == (q.shape[0],)
            assert a.sum() <= budget and a.min() >= 0 and a.max() < q.shape[1]
        assert objective(q, a_dp) == pytest.approx(objective(q, a_or), abs=1e-6)
        checked += 1
    assert checked == 1000


def test_dp_is_optimal_against_brute_force():
    for q, budget in _instances(150, seed=1):
        if q.shape[1] ** q.shape[0] > 5000:
            continue
        assert objective(q, allocate(q, budget)) == pytest.approx(_brute(q, budget), abs=1e-9)


def test_large_instance_agrees(large_scale):
    rng = np.random.default_rng(5)
    q = rng.normal(size=(120, 11)) * 10
    for budget in (0, 10, 30, 187):
        assert objective(q, allocate(q, budget)) == pytest.approx(
            objective(q, allocate(q, budget, "ortools")), abs=1e-6
        )


def test_batched_dp_equals_single_dp():
    rng = np.random.default_rng(2)
    q = np.round(rng.normal(size=(50, 9, 4)), 1)
    budgets = rng.integers(0, 30, 50)
    actions, values = allocate_batch(q, budgets)
    for b in range(50):
        single = allocate(q[b], int(budgets[b]))
        assert values[b] == pytest.approx(objective(q[b], single), abs=1e-9)
        assert objective(q[b], actions[b]) == pytest.approx(values[b], abs=1e-9)
        assert actions[b].sum() <= budgets[b]
    np.testing.assert_allclose(best_values(q, budgets), values, atol=1e-9)
    np.testing.assert_allclose(best_values(q, budgets, dtype=np.float32), values, atol=1e-4)


def test_ties_go_to_fewer_chutes():
    q = np.zeros((4, 3))
    np.testing.assert_array_equal(allocate(q, 5), [0, 0, 0, 0])
    q = np.array([[0.0, 1.0, 1.0], [0.0, 1.0, 1.0]])
    np.testing.assert_array_equal(allocate(q, 4), [1, 1])


def test_budget_zero_means_no_chutes_even_for_positive_q():
    np.testing.assert_array_equal(allocate(np.ones((3, 4)) * np.arange(4), 0), [0, 0, 0])


@pytest.mark.parametrize(
    "q, budget, match",
    [
        (np.array([[1.0, np.nan]]), 1, "non-finite"),
        (np.array([[1.0, np.inf]]), 1, "non-finite"),
        (np.ones(3), 1, "2-d array"),
        (np.ones((0, 3)), 1, "at least one agent"),
        (np.ones((2, 3)), -1, ">= 0"),
        (np.ones((2, 3)), 1.5, "whole number"),
        (np.ones((2, 3)), "3", "whole number"),
    ],
)
def test_bad_input_is_named(q, budget, match):
    with pytest.raises(AllocationError, match=match):
        allocate(q, budget)


def test_bad_batch_input_is_named():
    with pytest.raises(AllocationError, match="one entry per instance"):
        allocate_batch(np.ones((2, 3, 4)), [1])
    with pytest.raises(AllocationError, match=">= 0"):
        allocate_batch(np.ones((2, 3, 4)), [1, -2])
    with pytest.raises(AllocationError, match="unknown solver"):
        allocate(np.ones((2, 3)), 1, solver="gurobi")


@settings(max_examples=200, deadline=None)
@given(
    q=arrays(np.float64, st.tuples(st.integers(1, 12), st.integers(2, 6)), elements=st.floats(-1e3, 1e3)),
    budget=st.integers(0, 80),
)
def test_every_assignment_respects_the_chute_budget(q, budget):
    a = allocate(q, budget)
    assert a.sum() <= budget and a.min() >= 0 and a.max() < q.shape[1]
    # no feasible single-agent change improves it (a necessary condition of optimality)
    base = objective(q, a)
    for i in range(q.shape[0]):
        for alt in range(q.shape[1]):
            if a.sum() - a[i] + alt <= budget:
                assert q[i, alt] - q[i, a[i]] <= 1e-9 * max(1.0, abs(base))


def test_a_batch_of_wide_and_narrow_budgets_gives_every_instance_its_own_answer():
    rng = np.random.default_rng(11)
    q = rng.normal(size=(60, 30, 11))
    q[::7] = np.round(q[::7], 1)  # ties, which go to fewer chutes alone or in a batch
    budgets = np.where(np.arange(60) % 15 == 0, 150, rng.integers(0, 4, 60))  # a few wide, many narrow
    actions, values, price = allocate_batch(q, budgets, marginal=True)
    alone = [allocate_batch(q[b : b + 1], budgets[b : b + 1], marginal=True) for b in range(60)]
    np.testing.assert_array_equal(actions, np.concatenate([a[0] for a in alone]))
    np.testing.assert_array_equal(values, np.concatenate([a[1] for a in alone]))
    np.testing.assert_array_equal(price, np.concatenate([a[2] for a in alone]))
    for b in range(60):
        v = objective(q[b], allocate(q[b], int(budgets[b])))
        assert values[b] == pytest.approx(v, abs=1e-9) and objective(q[b], actions[b]) == pytest.approx(v, abs=1e-9)
        assert price[b] == pytest.approx(objective(q[b], allocate(q[b], int(budgets[b]) + 1)) - v, abs=1e-9)


@settings(max_examples=100, deadline=None)
@given(
    q=arrays(np.float64, st.tuples(st.integers(1, 6), st.integers(1, 10), st.integers(1, 6)),
             elements=st.floats(-1e3, 1e3)),
    data=st.data(),
)
def test_every_batched_assignment_respects_its_budget_and_is_optimal(q, data):
    budgets = np.array(data.draw(st.lists(st.integers(0, 40), min_size=q.shape[0], max_size=q.shape[0])))
    actions, values = allocate_batch(q, budgets)
    for b in range(q.shape[0]):
        assert actions[b].sum() <= budgets[b] and actions[b].min() >= 0 and actions[b].max() < q.shape[2]
        assert objective(q[b], actions[b]) == pytest.approx(values[b], abs=1e-6)
        assert values[b] == pytest.approx(objective(q[b], allocate(q[b], int(budgets[b]))), abs=1e-6)
