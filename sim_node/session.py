"""One simulated day as the simulator node runs it, without ROS: which day it is, which answers count,
and what the floor applies at each step.

The node only publishes and spins; everything it decides is decided here, so it is unit-tested with
exact counts (test/test_session.py) instead of over DDS. An answer for (day, step) is

* ``accepted``: the first well-formed answer to the step being awaited;
* ``stale``: for another day or step, or when no step is awaited;
* ``duplicate``: a second answer to a step that already has one;
* ``malformed``: it breaks the topic contract (it names no step that could be trusted).

Each ignored message (stale, duplicate, malformed) is counted once, under its verdict. When the step closes,
an accepted answer is applied if the floor finds it feasible (the floor validates it: once per step);
otherwise the fallback is applied: the reactive rule (``fallback: reactive``) or no new chutes (``none``),
and the step is counted once, under its cause (``CAUSES``): missing (no well-formed answer to it, also when
only malformed or stale ones came) or infeasible (over the budget, outside the action range). So
``fallback_steps`` is the sum of the per-cause counts.

A day stopped before its last step (SIGINT/SIGTERM) is *aborted*: the step in flight is closed as usual, no
end-of-day clock is published, and its metrics say ``aborted`` and ``steps_run`` (``day_end_ns``).
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field

import numpy as np

from sim_node.config import ConfigError, FloorConfig
from sim_node.fallback import reactive_action
from sim_node.floor import Floor, FloorObservation, InfeasibleActionError, StepOutcome
from sim_node.induction import GroupSet, InductionDistribution
from sim_node.scenario import Scenario
from sim_node.seeds import day_seed
from sim_node.topics import step_time_ns

FALLBACKS = ("reactive", "none")
SOURCES = ("group", "history")
MESSAGE_COUNTS = ("stale_assignments", "duplicate_assignments", "malformed_assignments")  # one per ignored answer
CAUSES = ("infeasible_assignments", "missing_assignments")  # one per fallback step
COUNTS = MESSAGE_COUNTS + CAUSES


@dataclass(frozen=True)
class DayInfo:
    day: int  # index of the day in this run
    date: dt.date
    group: int  # 0-based induction group; -1: none of the scenario's (an ``induction`` override)
    label: str


def out_of_set_distribution(scenario: Scenario, name: str) -> InductionDistribution:
    """The scenario's out-of-set distribution ``name`` (``SyntheticHistory.out_of_set_distributions``: its history
    one year further on, ``Y5 w01-13`` ...): what the sim's ``induction`` parameter names."""
    hist = scenario.history
    if hist is None:
        raise ConfigError(f"parameter induction = {name!r}: scenario '{scenario.name}' has no history, so it has no "
                          "out-of-set distributions (leave induction empty)")
    dists = {d.name: d for d in hist.out_of_set_distributions()}
    if name not in dists:
        raise ConfigError(f"parameter induction = {name!r}: must be empty (the group's distribution) or one of "
                          f"{', '.join(dists)}")
    return dists[name]


class DaySource:
    """Which day is day ``d`` of a run: a fresh day of one group (``group``), or a history day (``history``).

    ``induction`` (source group only) names an out-of-set distribution (``out_of_set_distribution``) that every day
    is drawn from instead of the group's, as the in-process evaluator draws it (``evaluate --out-of-set``): day ``d``
    of seed ``s`` is the same day in both. Its days belong to no group of the scenario (``DayInfo.group`` -1)."""

    def __init__(self, scenario: Scenario, source: str, group: int, seed: int, start_date: str,
                 history_dates: list[str] | tuple[str, ...] = (), induction: str = ""):
        if source not in SOURCES:
            raise ConfigError(f"parameter source must be group or history, got {source!r}")
        self.scenario, self.source, self.seed = scenario, source, int(seed)
        self.group = scenario.group_index(int(group)) if source == "group" else 0
        try:
            self.start_date = dt.date.fromisoformat(start_date)
        except (TypeError, ValueError):
            raise ConfigError(f"start_date must be an ISO date, got {start_date!r}") from None
        self.history_days = self._history_days([d for d in history_dates if d]) if source == "history" else []
        if induction and source != "group":
            raise ConfigError(f"parameter induction = {induction!r} needs source group (history days are replayed "
                              "as recorded)")
        self.override = out_of_set_distribution(scenario, induction) if induction else None

    def floor(self) -> Floor:
        """The floor to run the days on: the scenario's, or one whose only group is the ``induction`` override."""
        if self.override is None:
            return self.scenario.floor()
        return Floor(self.scenario.config.floor, GroupSet([self.override]))

    def _history_days(self, dates: list[str]) -> list:
        hist = self.scenario.history
        if hist is None:
            raise ConfigError(f"scenario '{self.scenario.name}' has no history: source history needs one")
        by_date = {d.date.isoformat(): d for d in hist.days}
        for s in dates:
            if s not in by_date:
                span = f"{hist.days[0].date}..{hist.days[-1].date}"
                raise ConfigError(f"history_dates: {s} is not a day of the history ({span})")
        if not dates:
            raise ConfigError("source history needs history_dates (ISO dates of history days)")
        return [by_date[s] for s in dates]

    @property
    def n_days(self) -> int | None:
        """How many days this source has (None: as many as asked for)."""
        return len(self.history_days) if self.source == "history" else None

    def start(self, floor: Floor, day: int) -> tuple[DayInfo, FloorObservation]:
        """Reset ``floor`` (``self.floor()``) to day ``day``: the same day the in-process runner simulates for that
        seed."""
        if self.source == "history":
            hd = self.history_days[day]
            obs = floor.reset_recorded(self.scenario.history.day_counts(hd), label=f"history day {hd.date}")
            return DayInfo(day, hd.date, hd.group, self.scenario.groups.labels[hd.group]), obs
        date = self.start_date + dt.timedelta(days=day)
        if self.override is not None:
            return DayInfo(day, date, -1, self.override.name), floor.reset(day_seed(self.seed, day), 0)
        obs = floor.reset(day_seed(self.seed, day), self.group)
        return DayInfo(day, date, self.group, self.scenario.groups.labels[self.group]), obs


@dataclass(frozen=True)
class AppliedStep:
    step: int
    action: np.ndarray  # what the floor applied
    used_fallback: bool
    cause: str | None  # "missing_assignments" / "infeasible_assignments" when the fallback was used
    outcome: StepOutcome
    reason: str = ""  # why an answer was infeasible


@dataclass
class DaySession:
    """Arbitrates a mapper's answers during one day and applies one joint action per step."""

    floor: Floor
    fallback: str = "reactive"
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(COUNTS, 0))
    round_trips_ms: list[float] = field(default_factory=list)
    fallback_steps: int = 0
    steps_run: int = 0  # steps closed (applied) this day

    def __post_init__(self):
        if self.fallback not in FALLBACKS:
            raise ConfigError(f"parameter fallback must be reactive or none, got {self.fallback!r}")
        self.day = -1
        self.awaiting: tuple[int, int] | None = None
        self._answer: np.ndarray | None = None
        self._answered: set[tuple[int, int]] = set()
        self._sent = 0.0

    def begin_day(self, day: int) -> None:
        self.day = day
        self.counts = dict.fromkeys(COUNTS, 0)
        self.round_trips_ms, self.fallback_steps, self.steps_run = [], 0, 0
        self._answered, self.awaiting, self._answer = set(), None, None

    def open_step(self, step: int, now: float) -> None:
        """The state of ``step`` is being sent at ``now`` (seconds): answers for (day, step) count from here."""
        self.awaiting, self._answer, self._sent = (self.day, step), None, now

    @property
    def answered(self) -> bool:
        return self._answer is not None

    def offer(self, day: int, step: int, new_chutes: np.ndarray, now: float) -> str:
        """An answer arrived at ``now``; returns its verdict (accepted / stale / duplicate)."""
        if (day, step) in self._answered:  # an accepted answer is recorded there at once
            self.counts["duplicate_assignments"] += 1
            return "duplicate"
        if self.awaiting != (day, step):
            self.counts["stale_assignments"] += 1
            return "stale"
        self._answer = np.asarray(new_chutes).astype(np.int64)
        self._answered.add((day, step))
        self.round_trips_ms.append(1e3 * (now - self._sent))
        return "accepted"

    def offer_malformed(self) -> str:
        """A message that breaks the contract arrived: counted, and it answers no step (the sim keeps waiting)."""
        self.counts["malformed_assignments"] += 1
        return "malformed"

    def close_step(self, obs: FloorObservation) -> AppliedStep:
        """Apply the accepted answer, or the fallback (and say why); ``obs`` is the state that was sent."""
        answer, self.awaiting, self._answer = self._answer, None, None
        self.steps_run += 1
        cause, reason = None, ""
        if answer is None:
            cause = "missing_assignments"
        else:
            try:
                return AppliedStep(obs.step, answer, False, None, self.floor.step(answer))
            except InfeasibleActionError as exc:
                cause, reason = "infeasible_assignments", str(exc)
        self.counts[cause] += 1
        self.fallback_steps += 1
        action = self.fallback_action(obs)
        return AppliedStep(obs.step, action, True, cause, self.floor.step(action), reason)

    def fallback_action(self, obs: FloorObservation) -> np.ndarray:
        if self.fallback == "reactive":
            return reactive_action(obs, self.floor.cfg)
        return np.zeros(self.floor.cfg.n_destinations, dtype=np.int64)

    @property
    def aborted(self) -> bool:
        """The day stopped before its last step."""
        return self.steps_run < self.floor.cfg.n_steps

    def summary(self) -> dict:
        """The arbitration counts, round-trip percentiles and steps run that go into the day's metrics."""
        rt = np.asarray(self.round_trips_ms) if self.round_trips_ms else np.asarray([np.nan])
        return {
            "aborted": self.aborted, "steps_run": self.steps_run,
            **self.counts,
            "round_trip_p50_ms": round(float(np.nanpercentile(rt, 50)), 4),
            "round_trip_p99_ms": round(float(np.nanpercentile(rt, 99)), 4),
        }


def day_end_ns(date: dt.date, steps_run: int, cfg: FloorConfig) -> tuple[int | None, int | None]:
    """How a day ends in simulated time: (the end-of-day ``/clock`` to publish, the day metrics' stamp).

    A complete day ends at step ``n_steps``: the clock shows it and the metrics carry it. A stopped (aborted) day
    publishes no end-of-day clock: its recording ends at the last step that ran, whose time stamps its metrics. A
    day stopped before any step ran publishes neither (None, None)."""
    if steps_run >= cfg.n_steps:
        end = step_time_ns(date, cfg.n_steps, cfg.step_minutes)
        return end, end
    if steps_run <= 0:
        return None, None
    return None, step_time_ns(date, steps_run - 1, cfg.step_minutes)
