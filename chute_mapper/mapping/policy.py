"""The one interface every chute-mapping policy implements: an observation in, a joint action out.

Baselines and the learned VDN policy implement it, and the ROS mapper node serves one, so any of them can
drive the floor in-process, over ROS, or in a replay.

A day, as a policy sees it: ``reset`` at its start; then per step ``act`` (the step's decision) and, once the
floor has run the step, ``observe_induction`` with the packages inducted in it (the in-process runner passes
``StepOutcome.arrivals``; the ROS mapper node ``/floor/induction``'s ``arrived``); after the day,
``day_report`` (what the policy has to say about it; the evaluator keeps it next to the day's metrics).
Both are optional hooks: most policies ignore them.
"""

from __future__ import annotations

import abc

import numpy as np

from sim_node.floor import FloorObservation


class Policy(abc.ABC):
    name: str = "policy"
    needs_induction: bool = False  # act() reads ``obs.arrived_last`` (the previous step's floor/induction)

    def reset(self, seed, group: int | None = None) -> None:
        """Called at the start of each day; ``seed`` seeds any randomness the policy has.

        ``group`` (0-based) is given only by evaluation harnesses; only oracles such as the group-specific
        MARL policies use it (a deployed policy never knows the day's group).
        """

    @abc.abstractmethod
    def act(self, obs: FloorObservation) -> np.ndarray:
        """Joint action: new chutes per destination, int64 (D,), within 0..action_max and the budget."""

    def observe_induction(self, step: int, arrivals: np.ndarray) -> None:
        """The packages inducted per destination in ``step`` (int (D,)), after the floor ran it; steps come in
        order from 0 after ``reset``. Default: ignored (the guarded policy, mapping/guard.py, feeds its shift
        monitor). It must not raise on bad input: a policy that checks it warns and carries on."""

    def day_report(self) -> dict:
        """What the policy has to say about the day just run (e.g. the guard's switch), as plain values; the
        evaluator keeps it with the day (``GroupResult.reports``). Default: nothing."""
        return {}
