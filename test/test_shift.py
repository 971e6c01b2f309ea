"""The shift monitor (issue 11, part 1): weights recovery, calibrated false alarms, detection, bad input.

Tolerances (measured on fixed seeds, with margin):
* large floor, end of day: a single group's weights within L1 0.15 (measured: at most 0.10 over 100 days);
  a two-group mixture's within L1 0.1 in the median and 0.4 on every day (measured over 100 days: median
  0.05, 91 % under 0.15, at most 0.36: two groups of one year can be hard to tell apart);
* mixtures of all 21 groups (Dirichlet 0.5) are not identifiable weight by weight from one day
  (neighbouring weeks are nearly collinear: L1 0.4 in the median even at the exact maximum likelihood), so
  for them the test is on what is identified: the mixture's distribution within total variation 0.01 of
  the true one (measured up to 0.004), each year's total weight within L1 0.1 (0.03), and the fit is the
  maximum of the likelihood (an independent EM cannot improve it);
* false alarms on fresh in-set days within 3 binomial standard errors of alpha, counting the calibration's
  own sampling error as well as the fresh days'.
"""

import json
import math

import numpy as np
import pytest
import yaml

from chute_mapper.mapping.shift import (
    Calibration,
    InSetDays,
    MixtureFit,
    ShiftConfig,
    ShiftGroups,
    ShiftInputError,
    ShiftMonitor,
    calibrate,
    in_set_day,
)
from sim_node.errors import InputError
from sim_node.induction import InductionDistribution, normal_destination_probabilities

FRESH_SEED = 424242  # fresh in-set days: not the calibration's seed


def _fit_day(groups: ShiftGroups, counts: np.ndarray) -> MixtureFit:
    fit = MixtureFit(groups, ShiftConfig())
    for t, row in enumerate(counts):
        fit.add(t, row.astype(np.float64))
    return fit


def _day(groups: ShiftGroups, weights: np.ndarray, seed: list[int]) -> np.ndarray:
    return groups.distribution(weights).sample_day(np.random.default_rng(seed))


@pytest.fixture(scope="module")
def large_groups(large_scale):
    return ShiftGroups.of(large_scale.groups)


@pytest.fixture(scope="module")
def simple_groups(simplified):
    return ShiftGroups.of(simplified.groups)


@pytest.fixture(scope="module")
def simple_calibration(simple_groups):
    return calibrate(simple_groups, alpha=0.05, days=400)


@pytest.fixture(scope="module")
def large_calibration(large_groups):
    """The default alpha on the large floor; about 25 s, so only the slow tests use it."""
    return calibrate(large_groups, alpha=0.01, days=1000)


# ---------------------------------------------------------------------------------------------- the estimator
@pytest.mark.parametrize("group", [0, 4, 9, 15, 20])
def test_a_single_group_is_recovered_on_the_large_floor(large_groups, group):
    G = large_groups.shape[0]
    w = np.eye(G)[group]
    fit = _fit_day(large_groups, _day(large_groups, w, [7, group]))
    assert np.abs(fit.weights - w).sum() < 0.15, np.round(fit.weights, 3)
    assert int(np.argmax(fit.weights)) == group


def test_two_group_mixture_weights_are_recovered_on_the_large_floor(large_groups):
    G = large_groups.shape[0]
    errors = []
    for day in range(10):
        rng = np.random.default_rng([8, day])
        w = np.zeros(G)
        w[rng.choice(G, 2, replace=False)] = rng.dirichlet([1.0, 1.0])
        fit = _fit_day(large_groups, _day(large_groups, w, [9, day]))
        errors.append(float(np.abs(fit.weights - w).sum()))
    assert np.median(errors) < 0.1 and max(errors) < 0.4, np.round(errors, 3)


def _end_of_day_table(groups: ShiftGroups, counts: np.ndarray, block: int):
    """The whole day's cells as the monitor pools them (blocks x destinations), built independently."""
    G, T, D = groups.shape
    starts = np.arange(0, T, block)
    n = np.add.reduceat(counts.astype(np.float64), starts, axis=0).ravel()
    a = np.add.reduceat(groups.expected, starts, axis=1).reshape(G, -1).T
    return n, a


def _em(n, a, w, iterations):
    """The textbook EM for mixture proportions: monotone in the likelihood, independent of the monitor's Newton."""
    total = n.sum()
    for _ in range(iterations):
        w = w * (a.T @ (n / np.maximum(a @ w, 1e-300))) / total
        w = w / w.sum()
    return w


def _loglik(n, a, w):
    return float(n @ np.log(np.maximum(a @ w, 1e-300)))


@pytest.mark.parametrize("day", range(3))
def test_random_mixtures_of_all_groups_are_recovered_where_identified(large_scale, large_groups, day):
    G = large_groups.shape[0]
    w = np.random.default_rng([10, day]).dirichlet(np.full(G, 0.5))
    counts = _day(large_groups, w, [11, day])
    fit = _fit_day(large_groups, counts)
    P = large_groups.expected.reshape(G, -1) / large_groups.volume
    assert 0.5 * np.abs((fit.weights - w) @ P).sum() < 0.01  # the mixture itself
    years = np.asarray(large_scale.years())
    per_year = sum(abs(fit.weights[years == y].sum() - w[years == y].sum()) for y in set(years))
    assert per_year < 0.1
    # the maximum of the likelihood: EM from the fit gains nothing, EM from uniform ends no higher
    n, a = _end_of_day_table(large_groups, counts, ShiftConfig().block_steps)  # full day: the future cell is empty
    mine = _loglik(n, a, fit.weights)
    assert _loglik(n, a, _em(n, a, fit.weights, 300)) - mine < 0.5
    assert _loglik(n, a, _em(n, a, np.full(G, 1.0 / G), 3000)) - mine < 0.5
    assert mine >= _loglik(n, a, w) - 0.5  # at least as likely as the true weights


def test_a_single_group_is_recovered_on_the_simplified_floor(simple_groups):
    G = simple_groups.shape[0]
    P = simple_groups.expected.reshape(G, -1) / simple_groups.expected.sum(axis=(1, 2))[:, None]
    for g in range(G):
        w = np.eye(G)[g]
        fit = _fit_day(simple_groups, _day(simple_groups, w, [12, g]))
        assert int(np.argmax(fit.weights)) == g
        assert 0.5 * np.abs((fit.weights - w) @ P).sum() < 0.02


def test_weights_stay_on_the_simplex_through_the_day(large_groups):
    G, T, _ = large_groups.shape
    counts = _day(large_groups, np.random.default_rng(13).dirichlet(np.ones(G)), [14])
    fit = MixtureFit(large_groups, ShiftConfig())
    for t in range(T):
        fit.add(t, counts[t].astype(np.float64))
        assert fit.weights.min() >= 0 and math.isclose(fit.weights.sum(), 1.0, abs_tol=1e-9)


# ---------------------------------------------------------------------------------------------- calibration
def _false_alarms(monitor, groups, seed, days, plan=None):
    return [monitor.run_day(in_set_day(groups, seed, d, plan)[1])[-1].flagged_since is not None for d in range(days)]


def _binomial_band(alpha, calibration_days, fresh_days):
    """3 standard errors of the fresh-day rate around alpha: the fresh days' and the calibration's own error."""
    return 3 * math.sqrt(alpha * (1 - alpha) * (1 / calibration_days + 1 / fresh_days))


def test_calibrated_false_alarm_rate_holds_on_fresh_days_simplified(simple_groups, simple_calibration):
    cal = simple_calibration
    monitor = ShiftMonitor(simple_groups, cal)
    rate = float(np.mean(_false_alarms(monitor, simple_groups, FRESH_SEED, 1000)))
    assert abs(rate - cal.alpha) <= _binomial_band(cal.alpha, cal.days, 1000), rate


@pytest.mark.slow
def test_calibrated_false_alarm_rate_holds_on_fresh_days_large(large_groups, large_calibration):
    cal = large_calibration
    monitor = ShiftMonitor(large_groups, cal)
    rate = float(np.mean(_false_alarms(monitor, large_groups, FRESH_SEED, 1000)))
    assert abs(rate - cal.alpha) <= _binomial_band(cal.alpha, cal.days, 1000), rate


def test_calibration_threshold_is_the_quantile_of_the_day_maxima(simple_groups, simple_calibration):
    """Rerunning the calibration days: the share of them above the threshold is at most alpha, and just so."""
    cal = simple_calibration
    monitor = ShiftMonitor(simple_groups, cal)
    flagged = _false_alarms(monitor, simple_groups, cal.seed, cal.days)
    assert cal.alpha - 2 / cal.days <= np.mean(flagged) <= cal.alpha


def test_calibration_round_trips_through_yaml_and_json(simple_groups, simple_calibration):
    cal = simple_calibration
    for text in (yaml.safe_dump(cal.to_dict()), json.dumps(cal.to_dict())):
        back = Calibration.from_dict(yaml.safe_load(text))
        assert back.threshold == cal.threshold and back.plan == cal.plan and back.config == cal.config
        np.testing.assert_array_equal(back.center, cal.center)
        x = in_set_day(simple_groups, 5, 0)[1]
        a, b = ShiftMonitor(simple_groups, cal).run_day(x), ShiftMonitor(simple_groups, back).run_day(x)
        assert [r.statistic for r in a] == [r.statistic for r in b]


def test_bad_calibration_files_are_named(simple_calibration):
    data = simple_calibration.to_dict()
    with pytest.raises(ShiftInputError, match="not a shift calibration"):
        Calibration.from_dict({**data, "format": "something else"}, "cal.yaml")
    with pytest.raises(ShiftInputError, match=r"cal.yaml: missing field\(s\) \['threshold'\]"):
        Calibration.from_dict({k: v for k, v in data.items() if k != "threshold"}, "cal.yaml")
    with pytest.raises(ShiftInputError, match="cal.yaml"):
        Calibration.from_dict({**data, "config": {"block_steps": 0}}, "cal.yaml")


def test_calibrate_refuses_too_few_days_and_bad_alpha(simple_groups):
    with pytest.raises(ShiftInputError, match="at least 1000 days"):
        calibrate(simple_groups, alpha=0.01, days=200)
    with pytest.raises(ShiftInputError, match="alpha"):
        calibrate(simple_groups, alpha=0.7, days=200)


# ---------------------------------------------------------------------------------------------- detection
def _flags(monitor, dist: InductionDistribution, days: int, seed: int):
    return [monitor.run_day(dist.sample_day(np.random.default_rng([seed, d])))[-1].flagged_since for d in range(days)]


def test_a_group_outside_the_set_is_flagged_on_the_simplified_floor(simplified, simple_groups, simple_calibration):
    """N(8, 2) over destinations: every mixture of the N(-4..4, 2) groups falls off beyond destination 4."""
    floor = simplified.config.floor
    p = normal_destination_probabilities(8.0, 2.0, floor.n_destinations)
    outside = InductionDistribution("mu=8", np.tile(p, (floor.n_steps, 1)), int(simple_groups.volume), "per_step")
    flags = _flags(ShiftMonitor(simple_groups, simple_calibration), outside, 20, 15)
    assert all(f is not None and f <= 1 for f in flags), flags


def test_a_destination_that_grows_fourfold_is_flagged(simple_groups, simple_calibration):
    probs = simple_groups.distribution(np.eye(simple_groups.shape[0])[4]).probs.copy()  # mu = 0
    probs[:, 5] *= 4
    probs /= probs.sum(axis=1, keepdims=True)
    grown = InductionDistribution("grown", probs, int(simple_groups.volume), "per_step")
    flags = _flags(ShiftMonitor(simple_groups, simple_calibration), grown, 20, 16)
    assert all(f is not None for f in flags), flags


def test_in_set_days_keep_their_reading_below_the_threshold_mostly(simple_groups, simple_calibration):
    """The flag is not simply always on: in-set days end with their statistic under the threshold."""
    monitor = ShiftMonitor(simple_groups, simple_calibration)
    ends = [monitor.run_day(in_set_day(simple_groups, FRESH_SEED + 1, d)[1])[-1] for d in range(50)]
    assert np.mean([r.out_of_set for r in ends]) < 0.2
    assert all(len(r.top_groups) == 3 and r.top_groups[0][2] >= r.top_groups[1][2] for r in ends)


@pytest.mark.slow
def test_year5_distributions_are_flagged_within_two_hours(large_scale, large_groups, large_calibration):
    monitor = ShiftMonitor(large_groups, large_calibration)
    step_hours = large_scale.config.floor.step_minutes / 60
    flags = [f for i, d in enumerate(large_scale.history.out_of_set_distributions()) for f in _flags(monitor, d, 5, i)]
    assert all(f is not None for f in flags), flags
    assert np.median(flags) * step_hours <= 2.0, flags


@pytest.mark.slow
def test_a_volume_surge_is_flagged_on_the_large_floor(large_groups, large_calibration):
    """A day 20 % busier than the groups' volume, with an in-set mixture's shape."""
    mix = large_groups.distribution(np.random.default_rng(17).dirichlet(np.ones(large_groups.shape[0])))
    surge = InductionDistribution("surge", mix.probs, int(1.2 * large_groups.volume), "per_day")
    flags = _flags(ShiftMonitor(large_groups, large_calibration), surge, 5, 18)
    assert all(f is not None for f in flags), flags


def test_day_noise_widens_the_null(simple_groups):
    """Days that vary around their group (as recorded history days do) are near the set: their calibration is
    wider, and a monitor calibrated on exact mixtures flags many of them."""
    exact = calibrate(simple_groups, alpha=0.05, days=300)
    noisy_plan = InSetDays(day_noise=0.3)
    noisy = calibrate(simple_groups, alpha=0.05, days=300, plan=noisy_plan)
    assert noisy.deviance_threshold()[-1] > 2 * exact.deviance_threshold()[-1]
    rate = np.mean(_false_alarms(ShiftMonitor(simple_groups, exact), simple_groups, FRESH_SEED, 100, noisy_plan))
    assert rate > 0.5


# ---------------------------------------------------------------------------------------------- bad input
@pytest.fixture
def monitor(simple_groups, simple_calibration):
    return ShiftMonitor(simple_groups, simple_calibration)


def test_shift_errors_are_input_errors():
    assert issubclass(ShiftInputError, InputError)


@pytest.mark.parametrize(
    "counts, match",
    [
        (np.zeros(19), r"shaped \(19,\).*\(20,\) is needed"),
        (np.zeros((2, 20)), r"shaped \(2, 20\)"),
        (np.r_[np.zeros(19), -1], "destination 19 has -1 packages"),
        (np.r_[np.zeros(3), 2.5, np.zeros(16)], "destination 3 has 2.5 packages"),
        (np.r_[np.nan, np.zeros(19)], "destination 0 has nan packages"),
        (["a"] * 20, "not numbers"),
    ],
)
def test_bad_counts_are_named(monitor, counts, match):
    with pytest.raises(ShiftInputError, match=match):
        monitor.update(0, counts)


def test_steps_out_of_order_are_named(monitor, simple_groups):
    x = in_set_day(simple_groups, 3, 0)[1]
    with pytest.raises(ShiftInputError, match=r"day starts mid-way.*steps 0..2 are missing"):
        monitor.update(3, x[3])
    monitor.update(0, x[0])
    monitor.update(1, x[1])
    with pytest.raises(ShiftInputError, match="goes back"):
        monitor.update(1, x[1])
    with pytest.raises(ShiftInputError, match=r"steps 2..3 are missing"):
        monitor.update(4, x[4])
    with pytest.raises(ShiftInputError, match="outside the day's steps 0..9"):
        monitor.update(10, x[0])
    with pytest.raises(ShiftInputError, match="must be an integer"):
        monitor.update(2.0, x[2])
    for t in range(2, 10):
        monitor.update(t, x[t])
    with pytest.raises(ShiftInputError, match="after the day's last step 9"):
        monitor.update(9, x[9])
    monitor.reset()
    assert monitor.update(0, x[0]).step == 0


def test_a_rejected_update_changes_nothing(simple_groups, simple_calibration):
    x = in_set_day(simple_groups, 4, 0)[1]
    clean = ShiftMonitor(simple_groups, simple_calibration).run_day(x)
    m = ShiftMonitor(simple_groups, simple_calibration)
    m.reset()
    out = []
    for t in range(len(x)):
        with pytest.raises(ShiftInputError):
            m.update(t, -x[t] - 1)
        out.append(m.update(t, x[t]))
    assert [r.statistic for r in out] == [r.statistic for r in clean]
    np.testing.assert_array_equal(out[-1].weights, clean[-1].weights)


def test_a_calibration_for_other_groups_is_refused(large_groups, simple_groups, simple_calibration):
    with pytest.raises(ShiftInputError, match="calibration was made for groups"):
        ShiftMonitor(large_groups, simple_calibration)
    shifted = ShiftGroups(simple_groups.expected[::-1].copy(), simple_groups.mode, simple_groups.labels)
    with pytest.raises(ShiftInputError, match="calibrate for these groups"):
        ShiftMonitor(shifted, simple_calibration)


def test_group_tables_are_checked():
    with pytest.raises(ShiftInputError, match=r"\(groups, steps, destinations\)"):
        ShiftGroups(np.ones((3, 4)), "per_day", ("a", "b", "c"))
    uneven = np.ones((2, 3, 4))
    uneven[1] *= 2
    with pytest.raises(ShiftInputError, match="same positive volume"):
        ShiftGroups(uneven, "per_day", ("a", "b"))
    with pytest.raises(ShiftInputError, match="2 labels for 3 groups"):
        ShiftGroups(np.ones((3, 3, 4)), "per_step", ("a", "b"))


def test_groups_from_probabilities_equal_the_group_set(simplified, simple_groups):
    gs = simplified.groups
    again = ShiftGroups.from_probs(gs.probs(), gs.volume, gs.mode, gs.labels)
    assert again.digest() == simple_groups.digest() and again.labels == simple_groups.labels
