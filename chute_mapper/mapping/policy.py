"""The one interface every chute-mapping policy implements: an observation in, a joint action out.

Baselines, the learned VDN policy, the ROS mapper node and the simulator's fallback all go through it, so
any of them can drive the floor in-process, over ROS, or in a replay.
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


def take_top_units(marginal: np.ndarray, budget: int) -> np.ndarray:
    """Joint action that takes the ``budget`` best positive unit gains.

    ``marginal[i, k]`` is the gain of destination i's (k+1)-th new chute; rows must be non-increasing,
    so the best units of each row form a prefix and the result is a valid action. Ties go to the lower
    destination index, which keeps every baseline deterministic.
    """
    D, A = marginal.shape
    flat = marginal.ravel()
    candidates = np.flatnonzero(flat > 0)
    if budget <= 0 or candidates.size == 0:
        return np.zeros(D, dtype=np.int64)
    order = candidates[np.lexsort((candidates, -flat[candidates]))][:budget]
    return np.bincount(order // A, minlength=D).astype(np.int64)
