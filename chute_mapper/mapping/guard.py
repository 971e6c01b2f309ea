"""The guarded mapper (issue 11): a policy that hands the floor to a rule once today is outside its training set.

``GuardedPolicy(inner, monitor, guard)`` decides with ``inner`` (the learned mapper) and feeds the shift monitor
(mapping/shift.py) each step's inducted packages (``Policy.observe_induction``). The rule:

* the monitor flags the day at the first step whose statistic exceeds its calibrated threshold
  (``ShiftReading.flagged_since``; at the calibrated rate ``alpha`` on in-set days);
* from the next step on, for the rest of the day, ``guard`` decides (``reactive``, ``tuned_reactive`` or
  ``tuned_induction``, mapping/induction_rule.py);
  there is no hysteresis: the flag is sticky for the day, as the monitor's ``flagged_since`` is, so a day
  switches at most once, and ``reset`` (the next day) hands the floor back to ``inner``;
* ``guard`` None (``off``): the monitor runs and reports, ``inner`` decides all day.

Bad input to the monitor (an induction table of the wrong size, a day that starts mid-way, ...) does not stop
the mapper: the policy warns once (``warn``, default ``warnings.warn`` with ``ShiftWarning``; with ``warn_each_day``
once per day, as the ROS mapper does), keeps ``inner`` for the rest of that day and notes the error in the day's
report; the next day the monitor starts afresh.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np

from chute_mapper.mapping.policy import Policy
from chute_mapper.mapping.shift import ShiftInputError, ShiftMonitor, ShiftReading
from sim_node.config import FloorConfig
from sim_node.floor import FloorObservation

GUARDS = ("off", "reactive", "tuned_reactive", "tuned_induction")


class ShiftWarning(UserWarning):
    """The shift monitor could not use an induction table; the guarded policy carried on without it."""


@dataclass(frozen=True)
class Switch:
    """The guard took over: ``flagged_at`` is the step whose induction raised the flag; the guard decides from
    ``from_step`` (``flagged_at + 1``) to the end of the day."""

    flagged_at: int
    from_step: int
    guard: str
    reading: ShiftReading


class GuardedPolicy(Policy):
    def __init__(self, inner: Policy, monitor: ShiftMonitor, guard: Policy | None, name: str | None = None,
                 warn: Callable[[str], None] | None = None, on_switch: Callable[[Switch], None] | None = None,
                 warn_each_day: bool = False):
        self.inner, self.monitor, self.guard = inner, monitor, guard
        self.name = name or (f"{inner.name} + guard ({guard.name})" if guard is not None
                             else f"{inner.name} (monitored)")
        self._warn = warn or (lambda msg: warnings.warn(msg, ShiftWarning, stacklevel=3))
        self.on_switch = on_switch
        self.warn_each_day = warn_each_day
        self.warned = False
        self._day_reset()

    def _day_reset(self) -> None:
        self.switch: Switch | None = None
        self.last_reading: ShiftReading | None = None
        self.monitor_error: str | None = None
        self.statistic_max = -np.inf

    @property
    def active(self) -> Policy:
        """The policy deciding now: the guard once the day has been flagged, else the inner policy."""
        return self.guard if self.switch is not None and self.guard is not None else self.inner

    def reset(self, seed, group: int | None = None) -> None:
        self.inner.reset(seed, group=group)
        if self.guard is not None:
            self.guard.reset(seed, group=group)
        self.monitor.reset()
        self._day_reset()
        if self.warn_each_day:
            self.warned = False

    def act(self, obs: FloorObservation) -> np.ndarray:
        return self.active.act(obs)

    def observe_induction(self, step: int, arrivals: np.ndarray) -> None:
        self.inner.observe_induction(step, arrivals)
        if self.guard is not None:
            self.guard.observe_induction(step, arrivals)
        if self.monitor_error is not None:
            return  # the monitor is off for the rest of the day
        try:
            reading = self.monitor.update(step, arrivals)
        except ShiftInputError as exc:
            self._monitor_failed(str(exc))
            return
        self.last_reading = reading
        self.statistic_max = max(self.statistic_max, reading.statistic)
        if reading.flagged_since is not None and self.switch is None and self.guard is not None:
            self.switch = Switch(reading.flagged_since, reading.flagged_since + 1, self.guard.name, reading)
            if self.on_switch is not None:
                self.on_switch(self.switch)

    def _monitor_failed(self, why: str) -> None:
        self.monitor_error = why
        if not self.warned:
            self.warned = True
            later = "" if self.warn_each_day else "; further monitor errors go to the day report only"
            self._warn(f"{why}; {self.name} keeps {self.active.name} for the rest of the day (the monitor starts "
                       f"again the next day{later})")

    def day_report(self) -> dict:
        """The day's guard record: flag and switch steps (None: none), switches (0 or 1), the largest statistic,
        the threshold, and the monitor's error if it stopped."""
        r = self.last_reading
        return {
            "flagged_at": r.flagged_since if r is not None else None,
            "guard_from": self.switch.from_step if self.switch is not None else None,
            "switches": int(self.switch is not None),
            "statistic_max": float(self.statistic_max) if r is not None else None,
            "threshold": float(r.threshold) if r is not None else None,
            "monitor_error": self.monitor_error,
        }


def make_guard(name: str, cfg: FloorConfig, scenario: str | None = None) -> Policy | None:
    """The guard policy ``name`` (one of ``GUARDS``) for floor ``cfg``; ``off`` is None. The tuned ones need the
    scenario whose tuned knobs they use."""
    from chute_mapper.mapping.baselines import make_baseline

    if name not in GUARDS:
        raise ValueError(f"guard '{name}' is not one of {', '.join(GUARDS)}")
    return None if name == "off" else make_baseline(name, cfg, scenario=scenario)


def guarded(inner: Policy, monitor: ShiftMonitor, guard: str, cfg: FloorConfig, scenario: str | None = None,
            **kwargs) -> GuardedPolicy:
    """``inner`` guarded by the baseline ``guard`` (GUARDS) under ``monitor``, checked against the floor."""
    _, T, D = monitor.groups.shape
    if (T, D) != (cfg.n_steps, cfg.n_destinations):
        raise ShiftInputError(f"the shift monitor's groups are {T} steps x {D} destinations, the floor is "
                              f"{cfg.n_steps} x {cfg.n_destinations}")
    return GuardedPolicy(inner, monitor, make_guard(guard, cfg, scenario), **kwargs)
