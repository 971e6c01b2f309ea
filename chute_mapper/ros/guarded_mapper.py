"""What ``mapper_node`` decides about the shift monitor and its guard, ROS-free (issue 11; docs/topics.md, "The shift
monitor and the guard").

``GuardedMapper`` wraps the policy the mapper serves (the VDN model) and hears ``floor/induction``:

* **Monitor.** ``load_monitor(model_dir, floor)``: the groups the model was trained on and its cached calibration.
  A model without them (no ``shift_calibration.json``, groups that do not fit the floor, ...) is served unguarded:
  ``monitor_off`` says why, and ``mapper/info``'s ``shift_monitor`` says ``status: off`` with that reason. The mapper
  does not calibrate (2000 simulated days, minutes): ``chute-mapper shift-calibrate --model DIR`` does.
* **Guard.** ``guard`` (``off | reactive | tuned_reactive``): the rule that maps the rest of a flagged day
  (``GuardedPolicy``: from the step after the flag, no hysteresis); ``off`` monitors and reports only. A scenario
  without tuned knobs is guarded by ``reactive`` instead (``guard_note`` says so).
* **Days.** The day served is the latest day heard on ``floor/state`` or ``floor/induction``; a new one resets the
  guarded policy (the monitor starts afresh, the model decides again) and closes the previous day's report if its
  last induction never came (``complete: false``). An induction of an earlier day is ignored; a malformed table is
  ignored; a wrong-sized table, a day that starts mid-way (its first induction after step 0) or a step that goes
  missing stop the monitor for the rest of that day (``GuardedPolicy``), and the model maps it unguarded. Each is
  warned about once per day, and nothing raises.
* **Order.** In process the decision of step t + 1 sees the induction of step t. Over DDS the two come on
  different topics, so ``waits_for_induction`` says when a state should wait for it (at most ``INDUCTION_WAIT_S``):
  only while the guard could still take over and exactly that induction is missing.
* **Induction in the observation.** A model whose observation set has the previous step's new packages
  (``learning/observation.py``, ``induction``) needs step t - 1's induction to decide step t, guarded or not:
  the state waits for it as above, and if it does not come within ``INDUCTION_WAIT_S`` the model decides with
  zeros there (counted in the day report's ``induction_missing``, warned about once a day).
* **Out.** What the node publishes is queued in ``outbox`` (``drain``): a ``ShiftRow`` per monitored step
  (``mapper/shift``), an ``Announcement`` per switch (``mapper/info``), a ``DayRecord`` per day
  (``mapper/day_report``: the day's switch count and guard record).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from chute_mapper.learning.learned_policy import Decision, VDNPolicy
from chute_mapper.learning.monitor_io import load_monitor
from chute_mapper.mapping.guard import GuardedPolicy, Switch, make_guard
from chute_mapper.mapping.policy import Policy
from chute_mapper.mapping.shift import ShiftReading
from sim_node import topics as T
from sim_node.config import ConfigError, ScenarioConfig
from sim_node.errors import InputError
from sim_node.seeds import policy_seed

INDUCTION_WAIT_S = 0.25  # longest a state waits for the previous step's induction: it comes within a ms on loopback;
# room for a loaded machine (a miss costs a decision made with zeros), well inside the sim's 2 s assignment timeout


@dataclass(frozen=True)
class ShiftRow:
    """One ``mapper/shift`` table: ``columns`` for ``T.table_msg(T.SHIFT_FIELDS, columns, n, float64=True)``."""

    columns: dict[str, Any]
    n: int


@dataclass(frozen=True)
class Announcement:
    """The guard took over: ``switch`` goes on ``mapper/info`` (with the rest of the mapper's summary)."""

    switch: dict[str, Any]


@dataclass(frozen=True)
class DayRecord:
    """A day's ``mapper/day_report``: ``values`` (MAPPER_REPORT_TYPES), stamped ``stamp_ns`` (0: unknown)."""

    values: dict[str, Any]
    stamp_ns: int


class GuardedMapper:
    def __init__(self, policy: VDNPolicy, scenario: ScenarioConfig, model_dir: str | Path, guard: str,
                 sim: Mapping[str, Any] | None = None, warn: Callable[[str], None] | None = None):
        self.policy, self.cfg, self.scenario = policy, policy.cfg, scenario
        self.sim = dict(sim) if isinstance(sim, Mapping) else {}
        self._warn = warn or (lambda msg: None)
        self.guard_used, self.guard_note = guard, None
        self.monitor_off: str | None = None
        self.guarded: GuardedPolicy | None = None
        self.outbox: list[ShiftRow | Announcement | DayRecord] = []
        self.day: int | None = None
        self._warned: set[tuple[int | None, str]] = set()
        try:
            monitor = load_monitor(model_dir, self.cfg)
        except InputError as exc:  # ModelError, ShiftInputError: no calibration, groups of another floor, ...
            self.monitor_off = str(exc)
        else:
            self.guarded = GuardedPolicy(policy, monitor, self._guard_rule(guard), warn=self._monitor_warning,
                                         on_switch=self._switched, warn_each_day=True)
        self._new_day()

    def _guard_rule(self, guard: str) -> Policy | None:
        try:
            return make_guard(guard, self.cfg, self.scenario.name)
        except ConfigError as exc:  # no tuned knobs for this scenario
            if guard not in ("tuned_reactive", "tuned_induction"):
                raise
            self.guard_used, self.guard_note = "reactive", f"{exc}: guarding with reactive instead"
            return make_guard("reactive", self.cfg)

    def _new_day(self) -> None:
        self.reported = False
        self.last_step = -1  # the last step heard today (state or induction)
        self.observed = self.decisions = self.guard_decisions = self.induction_missing = 0
        self.arrived: tuple[int, np.ndarray] | None = None  # today's latest induction: (step, new packages)

    # ------------------------------------------------------------------ what the node asks
    def monitor_info(self) -> dict[str, Any]:
        """``mapper/info``'s ``shift_monitor``: on or off (and why), the guard, and the labels ``mapper/shift``'s
        ``group_index`` points into."""
        out: dict[str, Any] = {"status": "off" if self.guarded is None else "on", "guard": self.guard_used}
        if self.guard_note:
            out["guard_note"] = self.guard_note
        if self.guarded is None:
            out["reason"] = self.monitor_off
            return out
        mon = self.guarded.monitor
        cal = mon.calibration
        return {**out, "threshold": round(float(cal.threshold), 4), "alpha": cal.alpha,
                "groups_digest": cal.groups_digest, "top": min(cal.config.top, mon.groups.shape[0]),
                "groups": list(mon.groups.labels)}

    @property
    def guard_active(self) -> bool:
        return self.guarded is not None and self.guarded.active is not self.policy

    @property
    def needs_induction(self) -> bool:
        """The model's observation, or the guard (the induction rule), reads the previous step's induction."""
        guard = self.guarded.guard if self.guarded is not None else None
        return self.policy.needs_induction or (guard is not None and guard.needs_induction)

    def _has_induction(self, day: int, step: int) -> bool:
        return self.day == day and self.arrived is not None and self.arrived[0] == step

    def waits_for_induction(self, day: int, step: int) -> bool:
        """Should the state of (day, step) wait for an induction before it is decided? Yes when the model's
        observation needs step - 1's induction and it has not come; when the guard could still take over today and
        only step - 1's induction is missing; and at the first state of a new day while the previous day's last
        induction is missing (its day report would be incomplete)."""
        if self.needs_induction and step > 0 and (self.day is None or day >= self.day) \
                and not self._has_induction(day, step - 1):
            return True
        if self.day is not None and day > self.day:
            return step == 0 and not self.reported and self.last_step == self.cfg.n_steps - 1
        g = self.guarded
        return (g is not None and g.guard is not None and day == self.day and step > 0 and g.switch is None
                and g.monitor_error is None and g.monitor.next_step == step - 1)

    def decide(self, day: int, step: int, obs) -> Decision:
        """The decision for the state of (day, step): the model's, or the guard's once it took over today (its
        time is ``solve_ms``; ``qnet_ms`` 0). A state of an earlier day is decided by the model (the sim ignores
        the answer as stale)."""
        today = self._enter(day)
        if self.needs_induction:
            obs = replace(obs, arrived_last=self._arrived_before(day, step))
        if not today or not self.guard_active:
            decision = self.policy.decide(obs)
        else:
            t0 = time.perf_counter()
            action = self.guarded.act(obs)
            decision = Decision(action, 0.0, 1e3 * (time.perf_counter() - t0))
            self.guard_decisions += 1
        if today:
            self.decisions += 1
            self.last_step = max(self.last_step, step)
        return decision

    def _arrived_before(self, day: int, step: int) -> np.ndarray:
        """Step - 1's new packages for the observation (zeros at step 0, and, counted, when it never came)."""
        if step > 0 and self._has_induction(day, step - 1):
            return self.arrived[1]
        if step > 0 and day == self.day:
            self.induction_missing += 1
            self._warn_once("induction missing", f"step {step}: no usable induction of step {step - 1} within "
                            f"{INDUCTION_WAIT_S * 1e3:.0f} ms (missing, late or not one count per destination); "
                            "the model decides with zeros for it")
        return np.zeros(self.cfg.n_destinations, dtype=np.int64)

    def on_induction(self, msg) -> None:
        """A ``floor/induction`` message: feed the monitor, queue its reading (and a switch, a day's report)."""
        try:
            table = T.parse_table(msg, T.INDUCTION_FIELDS)
            step, day = T.step_day(table)
        except (T.TopicError, IndexError, ValueError) as exc:
            self._warn_once("malformed", f"ignoring a floor/induction table that breaks the contract: {exc}")
            return
        if not self._enter(day):
            self._warn_once("other day", f"ignoring floor/induction of day {day} (step {step}): day {self.day} is "
                            "being served (an earlier day's table, heard late)")
            return
        self.last_step = max(self.last_step, step)
        self.observed += 1
        arrived = np.asarray(table["arrived"], dtype=np.int64)
        if arrived.shape == (self.cfg.n_destinations,) and (self.arrived is None or step > self.arrived[0]):
            self.arrived = (step, arrived)
        if self.guarded is not None:
            before = self.guarded.last_reading
            self.guarded.observe_induction(step, table["arrived"])
            reading = self.guarded.last_reading
            if reading is not None and reading is not before:
                self.outbox.append(ShiftRow(self._shift_columns(reading), len(reading.top_groups)))
        if step == self.cfg.n_steps - 1 and not self.reported:
            self._report(complete=True)

    def drain(self) -> list[ShiftRow | Announcement | DayRecord]:
        out, self.outbox = self.outbox, []
        return out

    # ------------------------------------------------------------------ days, readings, reports
    def _enter(self, day: int) -> bool:
        """Serve ``day`` from now on if it is later than the day served; False for an earlier day."""
        if self.day is not None and day <= self.day:
            return day == self.day
        if self.day is not None and not self.reported and self.last_step >= 0:
            self._report(complete=False)
        self.day = day
        self._new_day()
        seed = policy_seed(int(self.sim.get("seed") or 0), day)  # as the in-process runner seeds the day
        if self.guarded is not None:
            self.guarded.reset(seed)  # the model, the guard and the monitor
        else:
            self.policy.reset(seed)
        return True

    def _shift_columns(self, r: ShiftReading) -> dict[str, Any]:
        return {"step": r.step, "day": self.day, "group_index": [g for g, _, _ in r.top_groups],
                "weight": [w for _, _, w in r.top_groups], "deviance": r.deviance, "statistic": r.statistic,
                "threshold": r.threshold, "out_of_set": float(r.out_of_set),
                "flagged_since": -1 if r.flagged_since is None else r.flagged_since,
                "guarded": float(self.guard_active)}

    def _switched(self, switch: Switch) -> None:
        r = switch.reading
        tops = ", ".join(f"{label} {w:.2f}" for _, label, w in r.top_groups)
        self._warn(f"day {self.day}: the shift monitor flagged the day at step {switch.flagged_at} (statistic "
                   f"{r.statistic:.2f} > threshold {r.threshold:.2f}; nearest mixture {tops}): today is outside the "
                   f"model's training set, so {self.guard_used} maps the rest of the day from step {switch.from_step}")
        self.outbox.append(Announcement({"day": self.day, "step": switch.flagged_at, "guard_from": switch.from_step,
                                         "guard": self.guard_used, "statistic": round(float(r.statistic), 4),
                                         "threshold": round(float(r.threshold), 4)}))

    def _monitor_warning(self, msg: str) -> None:
        self._warn(f"day {self.day}: {msg}")  # ShiftInputError's text starts "shift monitor: "

    def _warn_once(self, kind: str, msg: str) -> None:
        if (self.day, kind) not in self._warned:
            self._warned.add((self.day, kind))
            self._warn(f"day {self.day}: {msg} (warned once a day)")

    def _report(self, complete: bool) -> None:
        """Queue the day's ``mapper/day_report``, stamped at the end of the last step heard (a complete day: its
        end, as the sim's day metrics)."""
        rep = self.guarded.day_report() if self.guarded is not None else {
            "flagged_at": None, "guard_from": None, "switches": 0, "statistic_max": None, "threshold": None,
            "monitor_error": self.monitor_off}
        date = T.day_date(self.sim, self.day)
        stamp = T.step_time_ns(date, self.last_step + 1, self.cfg.step_minutes) if date is not None else 0
        values = {"day": self.day, "date": date.isoformat() if date is not None else None, "guard": self.guard_used,
                  "monitor": "off" if self.guarded is None else "on", **rep, "steps_observed": self.observed,
                  "decisions": self.decisions, "guard_decisions": self.guard_decisions,
                  **({"induction_missing": self.induction_missing} if self.needs_induction else {}),
                  "complete": complete}
        self.outbox.append(DayRecord(values, stamp))
        self.reported = True
