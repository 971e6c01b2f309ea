"""The simulator node's decisions without DDS: which answers count, what the floor applies, exact counts."""

import numpy as np
import pytest

from chute_mapper.mapping.baselines import ReactivePolicy
from chute_mapper.mapping.runner import run_day
from sim_node.config import ConfigError
from sim_node.fallback import reactive_action
from sim_node.scenario import Scenario
from sim_node.session import CAUSES, DaySession, DaySource


@pytest.fixture(scope="module")
def simplified():
    return Scenario.load("simplified")


def _session(scenario, fallback="reactive"):
    source = DaySource(scenario, "group", 2, seed=7, start_date="2025-01-06")
    session = DaySession(scenario.floor(), fallback)
    info, obs = source.start(session.floor, 0)
    session.begin_day(0)
    return session, info, obs


def test_answers_are_accepted_stale_or_duplicate_with_exact_counts(simplified):
    session, info, obs = _session(simplified)
    zeros = np.zeros(simplified.config.floor.n_destinations, dtype=np.int64)
    assert session.offer(0, 0, zeros, now=0.0) == "stale"  # nothing awaited yet
    session.open_step(0, now=1.0)
    assert session.offer(0, 5, zeros, now=1.1) == "stale"  # another step
    assert session.offer(1, 0, zeros, now=1.1) == "stale"  # another day
    assert session.offer(0, 0, zeros, now=1.25) == "accepted"
    assert session.offer(0, 0, zeros, now=1.3) == "duplicate"
    assert session.offer_malformed() == "malformed"
    applied = session.close_step(obs)
    assert not applied.used_fallback and applied.cause is None
    np.testing.assert_array_equal(applied.action, zeros)
    assert session.offer(0, 0, zeros, now=2.0) == "duplicate"  # an answer to a closed step
    assert session.counts == {"stale_assignments": 3, "duplicate_assignments": 2, "malformed_assignments": 1,
                              "infeasible_assignments": 0, "missing_assignments": 0}
    assert session.fallback_steps == 0
    assert session.round_trips_ms == pytest.approx([250.0])


def test_missing_and_infeasible_answers_apply_the_reactive_fallback(simplified):
    session, info, obs = _session(simplified)
    cfg = simplified.config.floor
    session.open_step(obs.step, now=0.0)
    applied = session.close_step(obs)  # nothing came
    assert applied.used_fallback and applied.cause == "missing_assignments"
    np.testing.assert_array_equal(applied.action, reactive_action(obs, cfg))
    obs = session.floor.observe()
    session.open_step(obs.step, now=0.0)
    over = np.full(cfg.n_destinations, cfg.action_max, dtype=np.int64)  # far over the budget
    assert session.offer(0, obs.step, over, now=0.001) == "accepted"
    applied = session.close_step(obs)
    assert applied.cause == "infeasible_assignments" and "budget" in applied.reason
    assert session.counts["missing_assignments"] == 1 and session.counts["infeasible_assignments"] == 1
    assert session.fallback_steps == 2


def test_each_fallback_step_is_counted_once_under_one_cause(simplified):
    """A day of malformed, stale, infeasible, missing and good answers: every ignored message is counted once
    under its verdict, every fallback step once under its cause, and fallback_steps is the sum of the causes."""
    session, info, obs = _session(simplified)
    cfg = simplified.config.floor
    zeros = np.zeros(cfg.n_destinations, dtype=np.int64)
    over = np.full(cfg.n_destinations, cfg.action_max, dtype=np.int64)  # far over the budget
    causes = []
    while not session.floor.done:
        t = obs.step
        session.open_step(t, now=0.0)
        if t % 5 == 0:  # only a malformed answer: the sim keeps waiting, the step is missing
            assert session.offer_malformed() == "malformed"
        elif t % 5 == 1:  # only a stale answer (another step): missing
            assert session.offer(0, t + 3, zeros, now=0.001) == "stale"
        elif t % 5 == 2:  # malformed, then an infeasible answer: infeasible
            session.offer_malformed()
            assert session.offer(0, t, over, now=0.001) == "accepted"
        elif t % 5 == 3:  # nothing: missing
            pass
        else:  # malformed, then a good answer: applied, no fallback
            session.offer_malformed()
            assert session.offer(0, t, zeros, now=0.001) == "accepted"
        applied = session.close_step(obs)
        causes.append(applied.cause)
        obs = session.floor.observe()
    assert cfg.n_steps == 10
    assert causes == ["missing_assignments", "missing_assignments", "infeasible_assignments", "missing_assignments",
                      None] * 2
    assert session.counts == {"stale_assignments": 2, "duplicate_assignments": 0, "malformed_assignments": 6,
                              "infeasible_assignments": 2, "missing_assignments": 6}
    assert session.fallback_steps == 8 == sum(session.counts[c] for c in CAUSES)
    assert session.floor.metrics(fallback_steps=session.fallback_steps).fallback_steps == 8


def test_fallback_none_applies_no_new_chutes(simplified):
    session, info, obs = _session(simplified, fallback="none")
    session.open_step(obs.step, now=0.0)
    applied = session.close_step(obs)
    assert applied.used_fallback and int(applied.action.sum()) == 0


def test_a_day_on_the_fallback_alone_equals_the_in_process_reactive_day(simplified):
    """The session draws day d from the same seed as the in-process runner (one day_seed function)."""
    session, info, obs = _session(simplified)
    while not session.floor.done:
        session.open_step(obs.step, now=0.0)
        session.close_step(obs)
        obs = session.floor.observe()
    ours = session.floor.metrics(fallback_steps=session.fallback_steps)
    theirs = run_day(simplified.floor(), ReactivePolicy(simplified.config.floor), group=1, seed=7, day=0)
    assert ours.recirculation_rate == theirs.recirculation_rate and ours.throughput == theirs.throughput
    assert ours.fallback_steps == simplified.config.floor.n_steps == session.counts["missing_assignments"]


def test_bad_parameters_name_the_parameter(simplified):
    with pytest.raises(ConfigError, match="fallback"):
        DaySession(simplified.floor(), "smart")
    with pytest.raises(ConfigError, match="source"):
        DaySource(simplified, "weather", 1, 0, "2025-01-06")
    with pytest.raises(ConfigError, match="start_date"):
        DaySource(simplified, "group", 1, 0, "yesterday")
    large = Scenario.load("large_scale")
    with pytest.raises(ConfigError, match="history_dates"):
        DaySource(large, "history", 1, 0, "2025-01-06", ["1999-01-01"])
    with pytest.raises(ConfigError, match="history_dates"):
        DaySource(large, "history", 1, 0, "2025-01-06", [""])


def test_a_day_counts_its_steps_and_says_when_it_stopped_early(simplified):
    session, info, obs = _session(simplified)
    for _ in range(3):
        session.open_step(obs.step, now=0.0)
        session.close_step(obs)
        obs = session.floor.observe()
    summary = session.summary()
    assert (summary["steps_run"], summary["aborted"]) == (3, True)
    while not session.floor.done:
        session.open_step(obs.step, now=0.0)
        session.close_step(obs)
        obs = session.floor.observe()
    assert session.steps_run == simplified.config.floor.n_steps and not session.aborted
    session.begin_day(1)
    assert session.steps_run == 0


def test_a_complete_day_ends_with_its_end_clock_a_stopped_one_at_its_last_step(simplified):
    import datetime as dt

    from sim_node.session import day_end_ns
    from sim_node.topics import step_time_ns

    cfg, date = simplified.config.floor, dt.date(2025, 1, 6)
    end = step_time_ns(date, cfg.n_steps, cfg.step_minutes)
    assert day_end_ns(date, cfg.n_steps, cfg) == (end, end)
    # stopped after 4 steps (0..3): no end-of-day clock; the metrics carry step 3's time, where the bag ends
    assert day_end_ns(date, 4, cfg) == (None, step_time_ns(date, 3, cfg.step_minutes))
    assert day_end_ns(date, 0, cfg) == (None, None)  # stopped before any step: no metrics either


def test_the_date_of_each_day_in_floor_info_is_the_one_the_sim_simulates(simplified, large_scale):
    import datetime as dt

    from sim_node.topics import day_date

    src = DaySource(simplified, "group", 2, seed=7, start_date="2025-03-30")
    sim = {"source": "group", "start_date": "2025-03-30", "history_dates": [""]}
    for d in range(3):
        info, _ = src.start(simplified.floor(), d)
        assert day_date(sim, d) == info.date == dt.date(2025, 3, 30) + dt.timedelta(days=d)
    dates = [d.date.isoformat() for d in large_scale.history.days[5:7]]
    src = DaySource(large_scale, "history", 1, seed=0, start_date="2025-01-06", history_dates=dates)
    sim = {"source": "history", "start_date": "2025-01-06", "history_dates": dates}
    for d in range(2):
        info, _ = src.start(large_scale.floor(), d)
        assert day_date(sim, d) == info.date
    assert day_date(sim, 2) is None and day_date({}, 0) is None and day_date({"start_date": "x"}, 0) is None


def test_an_induction_override_draws_each_day_from_a_year_5_distribution_as_the_evaluator_does(large_scale, simplified):
    from sim_node.floor import Floor
    from sim_node.induction import GroupSet
    from sim_node.seeds import day_seed

    y5 = large_scale.history.out_of_set_distributions()[1]
    src = DaySource(large_scale, "group", 1, seed=4, start_date="2025-01-06", induction=y5.name)
    floor = src.floor()
    info, _ = src.start(floor, 2)
    assert (info.group, info.label) == (-1, "Y5 w14-26")
    # the day `evaluate --out-of-set` draws for seed 4, day 2: a floor whose only group is the distribution
    local = Floor(large_scale.config.floor, GroupSet([y5]))
    local.reset(day_seed(4, 2), 0)
    zeros = np.zeros(large_scale.config.floor.n_destinations, dtype=np.int64)
    for _ in range(5):
        assert np.array_equal(floor.step(zeros).arrivals, local.step(zeros).arrivals)
    with pytest.raises(ConfigError, match="induction = 'Y6': must be empty .* or one of Y5 w01-13, Y5 w14-26"):
        DaySource(large_scale, "group", 1, 0, "2025-01-06", induction="Y6")
    with pytest.raises(ConfigError, match="has no history"):
        DaySource(simplified, "group", 1, 0, "2025-01-06", induction="Y5 w01-13")
    dates = [large_scale.history.days[0].date.isoformat()]
    with pytest.raises(ConfigError, match="needs source group"):
        DaySource(large_scale, "history", 1, 0, "2025-01-06", dates, induction="Y5 w01-13")
