"""What the launcher does when one of its nodes dies, ROS-free (like ROS launch's ``respawn``).

* The simulator's death ends the run: the day it was running is gone.
* A dead mapper or recorder is started again after ``delay_s``, at most ``retries`` times in a run; meanwhile the
  day goes on (the sim applies its fallback to every step the mapper does not answer; a recorder's gap is lost).
* A node that exits with status 2 (a bad parameter) or 3 (it refused the floor or its model) is not restarted:
  it would fail the same way. Neither is one whose restarts are used up. The launcher then goes on without it
  and the run's exit status is non-zero.

A restarted recorder writes a new bag segment (``segment_path``: ``<bag>_1``, ``<bag>_2``, ...): the one it was
writing when it died is torn and ``chute-mapper bag recover`` repairs it.
"""

from __future__ import annotations

import signal
from dataclasses import dataclass, field
from pathlib import Path

RESPAWNABLE = ("mapper_node", "recorder")
NOT_RESTARTED = {2: "a bad parameter", 3: "it refused the floor or its model"}  # a restart would fail the same way


def describe_exit(code: int) -> str:
    """``-9`` -> ``killed by SIGKILL``; ``1`` -> ``exited with status 1``."""
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with status {code}"


def segment_path(bag: Path, n: int) -> Path:
    """The bag directory of the recorder's ``n``-th start in a run: the bag itself, then ``<bag>_1``, ``<bag>_2``."""
    return bag if n == 0 else bag.with_name(f"{bag.name}_{n}")


@dataclass(frozen=True)
class Verdict:
    """What the launcher does about one death: ``end_run``, ``respawn`` (at ``at``, monotonic seconds) or
    ``give_up``; ``message`` is the line it prints."""

    name: str
    action: str
    message: str
    at: float = 0.0


@dataclass
class Supervisor:
    retries: int = 3
    delay_s: float = 1.0
    respawnable: tuple[str, ...] = RESPAWNABLE
    restarts: dict[str, int] = field(default_factory=dict)  # name -> restarts done
    due: dict[str, float] = field(default_factory=dict)  # name -> when its restart is due
    given_up: dict[str, str] = field(default_factory=dict)  # name -> why

    def __post_init__(self):
        if self.retries < 0 or self.delay_s < 0:
            raise ValueError(f"respawn retries and delay must be >= 0, got {self.retries} and {self.delay_s}")
        self.restarts = {name: 0 for name in self.respawnable} | self.restarts

    def handled(self, name: str) -> bool:
        """The death of ``name`` is known: a restart is due, or the launcher gave up on it."""
        return name in self.due or name in self.given_up

    def died(self, name: str, code: int, now: float, during: str = "") -> Verdict | None:
        """``name`` was found dead with exit status ``code`` at ``now`` (``during``: what the launcher was doing);
        None when that death is already handled."""
        if self.handled(name):
            return None
        how = describe_exit(code)
        if name not in self.respawnable:
            when = f" while {during}" if during else ""
            return Verdict(name, "end_run", f"{name} {how}{when}: the run ends (only the mapper and the recorder "
                                            "are restarted)")
        done = self.restarts[name]
        if code in NOT_RESTARTED:
            why = f"{how} ({NOT_RESTARTED[code]}): not restarted, a restart would fail the same way"
        elif done >= self.retries:
            why = f"{how} after {done} restart(s): --respawn-retries {self.retries} used up, not restarted"
        else:
            self.due[name] = now + self.delay_s
            return Verdict(name, "respawn", f"{name} {how}; restarting it in {self.delay_s:g} s "
                                            f"(restart {done + 1} of at most {self.retries})", self.due[name])
        self.given_up[name] = why
        return Verdict(name, "give_up", f"{name} {why}; the run goes on without it")

    def due_now(self, now: float) -> list[str]:
        """The names whose restart is due at ``now``, in the order they died."""
        return [name for name, at in self.due.items() if at <= now]

    def respawned(self, name: str) -> int:
        """``name`` was started again; returns its restart count (which numbers a recorder's bag segment)."""
        del self.due[name]
        self.restarts[name] += 1
        return self.restarts[name]

    def failures(self) -> list[str]:
        """One line for each node the launcher gave up on: the run failed."""
        return [f"{name} {why}" for name, why in self.given_up.items()]
