"""The one interface every chute-mapping policy implements: an observation in, a joint action out.

Baselines and the learned VDN policy implement it, and the ROS mapper node serves one, so any of them can
drive the floor in-process, over ROS, or in a replay.
"""

from __future__ import annotations

import abc

import numpy as np

from sim_node.floor import FloorObservation


class Policy(abc.ABC):
    name: str = "policy"

    def reset(self, seed, group: int | None = None) -> None:
        """Called at the start of each day; ``seed`` seeds any randomness the policy has.

        ``group`` (0-based) is given only by evaluation harnesses; only oracles such as the group-specific
        MARL policies use it (a deployed policy never knows the day's group).
        """

    @abc.abstractmethod
    def act(self, obs: FloorObservation) -> np.ndarray:
        """Joint action: new chutes per destination, int64 (D,), within 0..action_max and the budget."""
