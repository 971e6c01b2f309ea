"""Progress of a running day on the launcher's console (issue 12: nothing printed for minutes in realtime runs).

ROS-free: the launcher feeds it the (day, step, fallback) of each ``floor/outcome`` it hears and asks, while it
waits, whether a line is due; a line at most every ``every_s`` seconds of wall time, never two for one step.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class DayProgress:
    n_steps: int
    every_s: float = 10.0
    day: int | None = None
    step: int = -1
    fallback: int = 0
    _last_line_at: float | None = field(default=None, repr=False)
    _last_step_said: int = -1

    def outcome(self, day: int, step: int, fallback: bool) -> None:
        """One step's outcome: a new day resets the counts."""
        if day != self.day:
            self.day, self.step, self.fallback, self._last_step_said = day, -1, 0, -1
        self.step = max(self.step, step)
        self.fallback += int(bool(fallback))

    def line(self, now: float) -> str | None:
        """The line to print now, or None (too soon, or nothing new)."""
        if self._last_line_at is None:
            self._last_line_at = now
        if self.day is None or self.step == self._last_step_said or now - self._last_line_at < self.every_s:
            return None
        self._last_line_at, self._last_step_said = now, self.step
        return f"day {self.day}: step {self.step + 1}/{self.n_steps}, {self.fallback} on the fallback so far"
