import datetime as dt

import numpy as np
import pytest
from scipy.optimize import nnls

from chute_mapper.mapping.baselines import forecast_distribution, make_baseline
from chute_mapper.mapping.runner import run_day
from sim_node.history import group_labels, group_of, week_blocks


def test_calendar_is_four_iso_years_of_days(large_scale):
    h = large_scale.history
    assert len(h.days) == 4 * 52 * 7
    d = h.days[0]
    assert d.date == dt.date(2021, 1, 4) and d.iso_week == 1 and d.weekday == 0 and d.year == 1
    for day in h.days[::97]:
        iso = day.date.isocalendar()
        assert (iso.week, iso.weekday - 1) == (day.iso_week, day.weekday)
        assert iso.year == 2020 + day.year


def test_days_are_grouped_by_week_number_5_6_5_5(large_scale):
    h = large_scale.history
    assert h.n_groups == 21 and len(large_scale.groups) == 21
    years = large_scale.years()
    assert [years.count(y) for y in (1, 2, 3, 4)] == [5, 6, 5, 5]
    for g in range(21):
        days = h.days_in_group(g)
        assert {d.year for d in days} == {years[g]}
        weeks = sorted({d.iso_week for d in days})
        assert weeks == list(range(weeks[0], weeks[-1] + 1))  # contiguous week numbers
    assert sum(len(b) for b in week_blocks(6)) == 52
    assert group_of(1, 1, (5, 6, 5, 5)) == 0 and group_of(4, 52, (5, 6, 5, 5)) == 20
    assert group_labels((5, 6, 5, 5))[5] == "Y2 w01-09"
    with pytest.raises(ValueError, match="outside"):
        group_of(5, 1, (5, 6, 5, 5))


def test_a_day_regenerates_identically_and_has_the_daily_volume(large_scale):
    h = large_scale.history
    day = h.days[400]
    a, b = h.day_counts(day), h.day_counts(day)
    np.testing.assert_array_equal(a, b)
    assert a.sum() == 200_000 and a.shape == (132, 120)
    assert not np.array_equal(a, h.day_counts(h.days[401]))


def test_no_package_arrives_after_its_destinations_final_departure(large_scale):
    from sim_node.floor import FloorDynamics

    last = FloorDynamics.build(large_scale.config.floor).last_departure
    p = large_scale.groups.probs()
    after = np.arange(132)[:, None] > last[None, :]
    assert p[:, after].sum() == 0


def test_group_distributions_are_saa_of_their_days(large_scale):
    h = large_scale.history
    g = 7
    counts = sum(h.day_counts(d) for d in h.days_in_group(g))
    np.testing.assert_allclose(large_scale.groups.probs()[g], counts / counts.sum())


def test_the_history_has_weekly_and_seasonal_structure(large_scale):
    h = large_scale.history
    weekday = h.expected_probs(4, 10, 2).sum(axis=0)
    sunday = h.expected_probs(4, 10, 6).sum(axis=0)
    assert weekday[h.business].sum() > 1.5 * sunday[h.business].sum()
    peak = h.expected_probs(4, 49, 2).sum(axis=0)
    assert peak[h.residential].sum() > weekday[h.residential].sum()


def test_the_shift_is_real_a_year4_plan_does_worse_on_years_1_to_3(large_scale):
    """Static plans: tuned on Year 4 vs tuned on the group itself, one day per group, same seeds."""
    floor, cfg = large_scale.floor(), large_scale.config.floor
    years = large_scale.years()
    y4 = forecast_distribution(large_scale.groups, years, "year4", 0)
    worse, on_y4 = [], []
    for g in range(21):
        own = run_day(floor, make_baseline("static", cfg, large_scale.groups.distributions[g]), g, 0).recirculation_rate
        plan4 = run_day(floor, make_baseline("static", cfg, y4), g, 0).recirculation_rate
        (worse if years[g] < 4 else on_y4).append((plan4, own))
    worse = np.array(worse)
    assert worse[:, 0].mean() > worse[:, 1].mean() + 0.05  # the Year-4 plan loses on older years
    assert worse[:, 0].mean() > np.array(on_y4)[:, 0].mean() + 0.05  # and is worse there than on Year 4


def _distance_to_hull(P: np.ndarray, p: np.ndarray) -> float:
    """min over the simplex of ||sum_g q_g P_g - p||_1 / 2 via NNLS with a heavy sum-to-one row."""
    A = np.vstack([P.reshape(len(P), -1).T, 1e3 * np.ones(len(P))])
    b = np.concatenate([p.ravel(), [1e3]])
    q, _ = nnls(A, b, maxiter=5000)
    return 0.5 * float(np.abs(np.tensordot(q, P, axes=1) - p).sum())


def test_out_of_set_distributions_are_not_mixtures_of_the_groups(large_scale):
    P = large_scale.groups.probs()
    rng = np.random.default_rng(0)
    inside = large_scale.groups.mixture(rng.dirichlet(np.ones(21)))
    assert _distance_to_hull(P, inside.probs) < 1e-3
    outside = large_scale.history.out_of_set_distributions()
    assert len(outside) >= 3
    for d in outside:
        assert _distance_to_hull(P, d.probs) > 0.05, d.name
