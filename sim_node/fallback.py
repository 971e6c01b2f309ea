"""The rule a floor runs when no mapper answers: the reactive rule (docs/model.md, "Baseline policies").

Each step the free chutes go to the destinations with the most recirculation per chute in the last step,
each asking for as many chutes as would have sorted what it recirculated. It lives with the simulator
because the simulator applies it itself (a missing or infeasible answer); chute_mapper's ``reactive``
baseline is this same function behind the Policy interface.
"""

from __future__ import annotations

import numpy as np

from sim_node.config import FloorConfig
from sim_node.floor import FloorObservation


def take_top_units(marginal: np.ndarray, budget: int) -> np.ndarray:
    """Joint action that takes the ``budget`` best positive unit gains.

    ``marginal[i, k]`` is the gain of destination i's (k+1)-th new chute; rows must be non-increasing,
    so the best units of each row form a prefix and the result is a valid action. Ties go to the lower
    destination index, which keeps every rule built on it deterministic.
    """
    D, A = marginal.shape
    flat = marginal.ravel()
    candidates = np.flatnonzero(flat > 0)
    if budget <= 0 or candidates.size == 0:
        return np.zeros(D, dtype=np.int64)
    order = candidates[np.lexsort((candidates, -flat[candidates]))][:budget]
    return np.bincount(order // A, minlength=D).astype(np.int64)


def reactive_action(obs: FloorObservation, cfg: FloorConfig) -> np.ndarray:
    A = cfg.action_max
    k = np.arange(1, A + 1)[None, :]
    recirc = obs.recirculated_last.astype(np.float64)[:, None]
    need = np.ceil(recirc / cfg.chute_capacity)
    held = obs.chutes_assigned[:, None]
    marginal = np.where(k <= need, recirc / (held + k), 0.0)
    return take_top_units(marginal, obs.budget)
