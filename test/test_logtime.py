"""The recorder's log times without DDS (issue 13): each message at the time of the step it belongs to
(chute_mapper/bag/logtime.py), so an answer heard late is never logged after the outcome that applied it."""

import datetime as dt

import numpy as np
import pytest

from chute_mapper.bag.logtime import LogClock
from sim_node import topics as T
from sim_node.floor import FEATURE_NAMES

DATE = dt.date(2025, 1, 6)


@pytest.fixture(scope="module")
def info_text(simplified):
    sim = {"mode": "lockstep", "source": "group", "start_date": DATE.isoformat(), "history_dates": [""]}
    return T.floor_info_text(simplified.config, FEATURE_NAMES, simplified.groups.labels, sim)


def _info(text):
    from std_msgs.msg import String

    return String(data=text)


def _table(fields, step, day, n=20):
    cols = {f: 0 for f in fields} | {"step": step, "day": day}
    return T.table_msg(fields, cols, n)


def _at(step, day=0, minutes=30):
    return T.step_time_ns(DATE + dt.timedelta(days=day), step, minutes)


def _offer(lc, topic, msg):
    return [(tp, t) for tp, _, t in lc.offer(topic, msg, b"x")]


def test_a_late_answer_is_logged_at_its_steps_time_not_the_latest_clock(info_text):
    lc = LogClock()
    assert _offer(lc, T.FLOOR_INFO, _info(info_text)) == []  # no clock yet: it waits
    assert _offer(lc, T.CLOCK, T.clock_msg(_at(3))) == [(T.FLOOR_INFO, _at(3)), (T.CLOCK, _at(3))]
    assert _offer(lc, T.FLOOR_STATE, _table(T.STATE_FIELDS, 3, 0)) == [(T.FLOOR_STATE, _at(3))]
    assert _offer(lc, T.FLOOR_OUTCOME, _table(T.OUTCOME_FIELDS, 3, 0)) == [(T.FLOOR_OUTCOME, _at(3))]
    assert _offer(lc, T.CLOCK, T.clock_msg(_at(4))) == [(T.CLOCK, _at(4))]
    # step 3's answer and latency, heard after step 4's clock: still at step 3's time
    assert _offer(lc, T.ASSIGNMENT, _table(T.ASSIGNMENT_FIELDS, 3, 0)) == [(T.ASSIGNMENT, _at(3))]
    lat = T.table_msg(T.LATENCY_FIELDS, {"step": 3, "day": 0, "latency_ms": 1.0, "qnet_ms": 0.5, "solve_ms": 0.5}, 1,
                      float64=True)
    assert _offer(lc, T.MAPPER_LATENCY, lat) == [(T.MAPPER_LATENCY, _at(3))]
    # day 2 is start_date + 2 days
    assert _offer(lc, T.FLOOR_INDUCTION, _table(T.INDUCTION_FIELDS, 1, 2)) == [(T.FLOOR_INDUCTION, _at(1, day=2))]
    from std_msgs.msg import String

    assert _offer(lc, T.MAPPER_INFO, String(data="x")) == [(T.MAPPER_INFO, _at(4))]  # no step: the latest clock


def test_day_metrics_are_logged_at_their_stamp(info_text, simplified):
    from sim_node.floor import DayMetrics

    lc = LogClock()
    lc.offer(T.CLOCK, T.clock_msg(_at(9)), b"")
    m = DayMetrics(1, 1, 0, 0.0, 0, 0, 0, 0, 0.0)
    msg = T.day_metrics_msg(m, {"day": 0}, _at(10), "simplified")
    assert _offer(lc, T.DAY_METRICS, msg) == [(T.DAY_METRICS, _at(10))]
    unstamped = T.day_metrics_msg(m, {"day": 0}, 0, "simplified")
    assert _offer(lc, T.DAY_METRICS, unstamped) == [(T.DAY_METRICS, _at(9))]


def test_tables_heard_before_floor_info_wait_for_it(info_text):
    lc = LogClock()
    lc.offer(T.CLOCK, T.clock_msg(_at(5)), b"")
    assert _offer(lc, T.ASSIGNMENT, _table(T.ASSIGNMENT_FIELDS, 2, 0)) == []
    assert _offer(lc, T.FLOOR_INFO, _info(info_text)) == [(T.ASSIGNMENT, _at(2)), (T.FLOOR_INFO, _at(5))]


def test_without_a_usable_floor_info_tables_fall_back_to_the_latest_clock(info_text):
    lc = LogClock(wait_for_info=False)  # floor/info is not recorded: nothing waits for it
    lc.offer(T.CLOCK, T.clock_msg(_at(5)), b"")
    assert _offer(lc, T.ASSIGNMENT, _table(T.ASSIGNMENT_FIELDS, 2, 0)) == [(T.ASSIGNMENT, _at(5))]
    lc = LogClock()
    lc.offer(T.CLOCK, T.clock_msg(_at(5)), b"")
    lc.offer(T.FLOOR_INFO, _info("format: something else"), b"")
    assert lc.info_problem and "format" in lc.info_problem
    assert _offer(lc, T.ASSIGNMENT, _table(T.ASSIGNMENT_FIELDS, 2, 0)) == [(T.ASSIGNMENT, _at(5))]
    lc = LogClock(max_pending=3)  # floor/info never comes: the wait is bounded
    lc.offer(T.CLOCK, T.clock_msg(_at(5)), b"")
    got = [_offer(lc, T.FLOOR_STATE, _table(T.STATE_FIELDS, s, 0)) for s in range(4)]
    assert got == [[], [], [], [(T.FLOOR_STATE, _at(5))]]
    assert [t for _, _, t in lc.flush()] == [_at(5)] * 3 and lc.pending == []


def test_a_malformed_table_is_logged_at_the_latest_clock(info_text):
    from std_msgs.msg import Int32MultiArray

    lc = LogClock()
    lc.offer(T.FLOOR_INFO, _info(info_text), b"")
    lc.offer(T.CLOCK, T.clock_msg(_at(7)), b"")
    bad = Int32MultiArray()
    bad.data = np.arange(4, dtype=np.int32).tolist()
    assert _offer(lc, T.ASSIGNMENT, bad) == [(T.ASSIGNMENT, _at(7))]
    assert _offer(lc, T.ASSIGNMENT, _table(T.ASSIGNMENT_FIELDS, 2, -1)) == [(T.ASSIGNMENT, _at(7))]  # no such day


def test_the_mappers_shift_readings_at_their_step_and_its_day_report_at_its_stamp(info_text):
    lc = LogClock()
    lc.offer(T.FLOOR_INFO, _info(info_text), b"")
    lc.offer(T.CLOCK, T.clock_msg(_at(6)), b"")
    cols = {f: 0.0 for f in T.SHIFT_FIELDS} | {"step": 4, "day": 1}
    shift = T.table_msg(T.SHIFT_FIELDS, cols, 3, float64=True, column=T.SHIFT_COLUMN)
    assert _offer(lc, T.MAPPER_SHIFT, shift) == [(T.MAPPER_SHIFT, _at(4, day=1))]
    report = T.mapper_day_report_msg({"day": 1, "switches": 0}, _at(10, day=1), "simplified")
    assert _offer(lc, T.MAPPER_DAY_REPORT, report) == [(T.MAPPER_DAY_REPORT, _at(10, day=1))]
