import math

import numpy as np
import pytest
from scipy import stats

from sim_node.induction import (
    DayNoise,
    GroupSet,
    InductionDistribution,
    arrivals,
    normal_destination_probabilities,
    saa,
    total_variation,
)


@pytest.mark.parametrize("mu", [-4, -3, -2, -1, 0, 1, 2, 3, 4, 7.5, 19.0])
def test_eq14_sums_to_one_and_matches_formula(mu):
    sigma, N = 2.0, 20
    p = normal_destination_probabilities(mu, sigma, N)
    assert p.shape == (N,)
    assert math.isclose(p.sum(), 1.0, abs_tol=1e-12)
    i = np.arange(1, N + 1)
    phi = stats.norm.cdf
    expected = (phi((i - mu) / sigma) - phi((i - 1 - mu) / sigma)) / (phi((N - mu) / sigma) - phi(-mu / sigma))
    np.testing.assert_allclose(p, expected, rtol=1e-9, atol=1e-15)


def test_eq14_low_means_put_volume_on_the_first_destinations():
    p = normal_destination_probabilities(-4, 2.0, 20)
    assert p[0] > 0.7 and p[:3].sum() > 0.98


def test_eq14_rejects_bad_sigma():
    with pytest.raises(ValueError, match="sigma"):
        normal_destination_probabilities(0, 0.0, 20)


def _random_dist(rng, T, D, mode, volume):
    p = rng.gamma(0.5, size=(T, D))
    p = p / p.sum(axis=1, keepdims=True) if mode == "per_step" else p / p.sum()
    return InductionDistribution("known", p, volume, mode)


@pytest.mark.parametrize("mode", ["per_day", "per_step"])
def test_sampled_days_have_the_constant_volume(mode):
    rng = np.random.default_rng(1)
    d = _random_dist(rng, 12, 9, mode, 3000)
    x = d.sample_day(rng)
    assert x.shape == (12, 9) and x.min() >= 0
    if mode == "per_day":
        assert x.sum() == 3000
    else:
        assert np.all(x.sum(axis=1) == 3000)


@pytest.mark.parametrize("mode", ["per_day", "per_step"])
def test_common_random_number_sampler_is_multinomial(mode):
    """Pooled counts of many sampled days pass a chi-square goodness-of-fit test (fixed seed)."""
    rng = np.random.default_rng(2)
    d = _random_dist(rng, 4, 5, mode, 400)
    days = np.stack([d.sample_day(rng) for _ in range(300)])
    observed = days.sum(axis=0).ravel()
    expected = d.expected_counts().ravel() * 300
    keep = expected > 5
    ddof = 0 if mode == "per_day" else 3  # per-step totals are fixed: one constraint per step
    chi2 = ((observed[keep] - expected[keep]) ** 2 / expected[keep]).sum()
    dof = keep.sum() - 1 - ddof
    assert stats.chi2.sf(chi2, dof) > 1e-3


@pytest.mark.parametrize("mode", ["per_day", "per_step"])
def test_saa_recovers_a_known_distribution(mode):
    """Tolerance: E TV(p_hat, p) <= 0.5*sqrt(cells / packages) (Cauchy-Schwarz), summed over steps per step."""
    rng = np.random.default_rng(3)
    T, D, V, n = 12, 10, 5000, 200
    d = _random_dist(rng, T, D, mode, V)
    days = np.stack([d.sample_day(rng) for _ in range(n)])
    est = saa(days, "est", mode)
    if mode == "per_day":
        tol = 0.5 * math.sqrt(T * D / (n * V))
    else:  # every step is its own distribution over D destinations, estimated from n*V packages
        tol = T * 0.5 * math.sqrt(D / (n * V))
    err = total_variation(est.probs, d.probs)
    assert err < tol
    assert est.volume == V
    few = saa(days[:2], "few", mode)
    assert total_variation(few.probs, d.probs) > err  # more days, better estimate


def test_saa_rejects_bad_input():
    with pytest.raises(ValueError, match="shaped"):
        saa(np.zeros((5, 3)), "x", "per_day")
    with pytest.raises(ValueError, match="no packages"):
        saa(np.zeros((2, 3, 4)), "x", "per_day")
    with pytest.raises(ValueError, match="step 0"):
        saa(np.zeros((2, 3, 4)), "x", "per_step")


def test_distribution_validation_names_the_problem():
    with pytest.raises(ValueError, match="sum to"):
        InductionDistribution("bad", np.full((2, 3), 0.1), 10, "per_day")
    with pytest.raises(ValueError, match="step 1"):
        InductionDistribution("bad", np.array([[0.5, 0.5], [0.2, 0.2]]), 10, "per_step")


def test_arrivals_for_a_batch_of_groups_equal_each_group_alone():
    rng = np.random.default_rng(4)
    dists = [_random_dist(rng, 6, 7, "per_day", 2000) for _ in range(5)]
    gs = GroupSet(dists)
    noise = DayNoise.draw(np.random.default_rng(9), "per_day", 2000, 6)
    for t in range(6):
        batch = arrivals(noise, gs.edges[:, t])
        for g in range(5):
            np.testing.assert_array_equal(batch[g], arrivals(noise, gs.edges[g, t]))


def test_a_day_is_the_same_multinomial_however_it_is_read():
    rng = np.random.default_rng(5)
    d = _random_dist(rng, 6, 7, "per_day", 2000)
    noise = DayNoise.draw(np.random.default_rng(9), "per_day", 2000, 6)
    by_step = np.stack([arrivals(noise, d.edges()[t]) for t in range(6)])
    assert by_step.sum() == 2000


def test_mixture_must_be_on_the_simplex():
    rng = np.random.default_rng(6)
    gs = GroupSet([_random_dist(rng, 3, 4, "per_day", 100) for _ in range(3)])
    m = gs.mixture([0.2, 0.3, 0.5])
    np.testing.assert_allclose(m.probs, 0.2 * gs.probs()[0] + 0.3 * gs.probs()[1] + 0.5 * gs.probs()[2])
    with pytest.raises(ValueError, match="summing to 1"):
        gs.mixture([0.5, 0.5, 0.5])
    with pytest.raises(ValueError, match="non-negative"):
        gs.mixture([1.5, -0.5, 0.0])


@pytest.mark.parametrize("mode", ["per_day", "per_step"])
def test_all_group_arrivals_equal_the_generic_search(mode):
    rng = np.random.default_rng(8)
    gs = GroupSet([_random_dist(rng, 6, 7, mode, 1500) for _ in range(4)])
    noise = DayNoise.draw(np.random.default_rng(3), mode, 1500, 6)
    for t in range(6):
        np.testing.assert_array_equal(gs.all_group_arrivals(noise, t), arrivals(noise, gs.edges[:, t]))
