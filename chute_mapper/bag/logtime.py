"""The log time the recorder gives each message, ROS-free: the simulated time of the step it belongs to.

The rule (docs/topics.md, "Time"):

* a per-step table (``floor/state``, ``chute_assignment``, ``floor/induction``, ``floor/outcome``,
  ``mapper/latency``, ``mapper/shift``) is logged at the start of its step: ``step_time_ns(date of its day, step,
  step_minutes)``, the time ``/clock`` showed when the sim published that step's state. The tables carry their
  (day, step); the date of day ``d`` and ``step_minutes`` come from ``floor/info`` (``sim_node.topics.day_date``).
  So an answer is never logged after the outcome that applied it, however late the recorder hears it;
* ``/clock`` is logged at the time it carries; ``floor/day_metrics`` and ``mapper/day_report`` at their header
  stamp (the end of the day, or of the last step that ran for an aborted day);
* anything else (``floor/info``, ``mapper/info``), and a table whose time is unknown (no usable ``floor/info``,
  a malformed table), at the latest ``/clock`` heard.

A message heard before its time can be known waits (``pending``) and is written as soon as it can be; what
still waits when the recording closes is written at the latest clock, or 0. A table waits for ``floor/info``
only when ``floor/info`` is recorded, and only while fewer than ``max_pending`` messages wait.
"""

from __future__ import annotations

from typing import Any

from sim_node import topics as T

STEP_TABLES = (T.FLOOR_STATE, T.ASSIGNMENT, T.FLOOR_INDUCTION, T.FLOOR_OUTCOME, T.MAPPER_LATENCY, T.MAPPER_SHIFT)


class LogClock:
    """Gives each recorded message its log time; ``offer`` returns what is ready to write, in arrival order."""

    def __init__(self, wait_for_info: bool = True, max_pending: int = 1000):
        self.wait_for_info, self.max_pending = wait_for_info, max_pending
        self.clock_ns: int | None = None  # the latest /clock heard
        self.sim: dict[str, Any] = {}  # floor/info's sim settings (start_date, source, history_dates)
        self.step_minutes: float | None = None
        self.info_problem: str | None = None  # why the last floor/info could not be used
        self.pending: list[tuple[str, Any, bytes]] = []  # (contract topic, message, data) waiting for a time

    def floor_info(self, text: str) -> None:
        """Learn the floor's dates and step length from a ``floor/info`` text; a bad one is noted, not raised."""
        try:
            info = T.parse_floor_info(text)
            cfg = T.scenario_from_info(info).floor
        except T.InputError as exc:
            self.info_problem = str(exc)
            return
        sim = info.get("sim")
        self.sim = dict(sim) if isinstance(sim, dict) else {}
        self.step_minutes = float(cfg.step_minutes)
        self.info_problem = None

    def time_of(self, topic: str, msg: Any) -> int | None:
        """The log time of ``msg`` (on contract topic ``topic``), or None while it cannot be known yet."""
        if topic == T.CLOCK:
            return T.clock_ns(msg)
        if topic in T.DAY_TOPICS:
            stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            if stamp > 0:
                return stamp
        elif topic in STEP_TABLES:
            step_ns = self._step_ns(msg)
            if step_ns is not None:
                return step_ns
            if self.awaiting_info:
                return None  # floor/info has not come yet: it tells the step's time
        return self.clock_ns

    @property
    def awaiting_info(self) -> bool:
        return (self.wait_for_info and self.step_minutes is None and self.info_problem is None
                and len(self.pending) < self.max_pending)

    def _step_ns(self, msg: Any) -> int | None:
        if self.step_minutes is None:
            return None
        try:
            step, day = T.step_day(T.parse_table(msg, ("step", "day")))
        except (T.TopicError, IndexError, ValueError):
            return None  # a malformed table: the latest clock
        date = T.day_date(self.sim, day)
        return None if date is None or step < 0 else T.step_time_ns(date, step, self.step_minutes)

    def offer(self, topic: str, msg: Any, data: bytes) -> list[tuple[str, bytes, int]]:
        """A message heard on ``topic``; returns the (topic, data, log time) now ready to write: this one, and any
        waiting ones that a clock or a floor info lets be timed."""
        if topic == T.CLOCK:
            self.clock_ns = T.clock_ns(msg)
        elif topic == T.FLOOR_INFO:
            self.floor_info(msg.data)
        ready = []
        if topic in (T.CLOCK, T.FLOOR_INFO) and self.pending:
            waiting, self.pending = self.pending, []
            for item in waiting:
                ready += self._take(*item)
        return ready + self._take(topic, msg, data)

    def _take(self, topic: str, msg: Any, data: bytes) -> list[tuple[str, bytes, int]]:
        t = self.time_of(topic, msg)
        if t is None:
            self.pending.append((topic, msg, data))
            return []
        return [(topic, data, t)]

    def flush(self) -> list[tuple[str, bytes, int]]:
        """What still waits (the recording closes): at the latest clock, or 0."""
        out = [(topic, data, self.clock_ns or 0) for topic, _, data in self.pending]
        self.pending = []
        return out
