"""The rule a floor runs when no mapper answers: the reactive rule (docs/model.md, "Baseline policies").

Each step the free chutes go to the destinations with the most recirculation per chute in the last step,
each asking for as many chutes as would have sorted what it recirculated. It lives with the simulator
because the simulator applies it itself (a missing or infeasible answer); chute_mapper's ``reactive``
baseline is this same function behind the Policy interface, and its ``reactive (tuned)`` baseline is the
same rule with its knobs (``ReactiveParams``) set by a search on validation days (mapping/tuning.py).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from sim_node.config import ConfigError, FloorConfig
from sim_node.floor import FloorObservation


@dataclass(frozen=True)
class ReactiveParams:
    """The reactive rule's knobs; the defaults are the plain rule the simulator falls back on.

    * ``scale``: chutes asked per chute's worth of recirculated packages (need = ceil(scale * r / capacity));
    * ``reserve``: share of the free chutes kept back each step for later waves (0: give every one out);
    * ``memory``: weight of the day's average recirculation per step so far next to the last step's
      (0: the last step only), so a destination that recirculated earlier keeps some claim;
    * ``min_recirculated``: a destination asks only when its signal is at least this many packages.
    """

    scale: float = 1.0
    reserve: float = 0.0
    memory: float = 0.0
    min_recirculated: float = 1.0

    def __post_init__(self):
        if not (self.scale > 0 and 0 <= self.reserve < 1 and self.memory >= 0 and self.min_recirculated >= 0):
            raise ConfigError(f"reactive parameters out of range: {self} (need scale > 0, 0 <= reserve < 1, "
                              "memory >= 0, min_recirculated >= 0)")

    def to_dict(self) -> dict:
        return asdict(self)


PLAIN = ReactiveParams()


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


def reactive_action(obs: FloorObservation, cfg: FloorConfig, params: ReactiveParams = PLAIN) -> np.ndarray:
    A = cfg.action_max
    k = np.arange(1, A + 1)[None, :]
    recirc = obs.recirculated_last.astype(np.float64)
    if params.memory:
        recirc = recirc + params.memory * obs.recirculated_total / max(1, obs.step)
    recirc = np.where(recirc >= params.min_recirculated, recirc, 0.0)[:, None]
    need = np.ceil(params.scale * recirc / cfg.chute_capacity)  # scale 1.0 multiplies exactly: the plain rule
    held = obs.chutes_assigned[:, None]
    marginal = np.where(k <= need, recirc / (held + k), 0.0)
    budget = obs.budget - int(np.floor(params.reserve * obs.budget)) if params.reserve else obs.budget
    return take_top_units(marginal, budget)
