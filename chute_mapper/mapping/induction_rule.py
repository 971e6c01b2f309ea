"""The induction rule: a heuristic that sizes chutes from what was just inducted, not from what failed.

The reactive rule (sim_node/fallback.py) sees demand only through recirculation, a signal that arrives after the
failure. A floor controller also knows what it inducted: the simulator publishes each step's new packages per
destination on ``floor/induction`` (docs/topics.md), so before step t the controller knows step t - 1's arrivals.
This rule takes them as the forecast of the next step's load (plus, weighted, what recirculated last step and
re-enters: Section 3.1's floor, recirculation re-enters the induct), and gives every free chute to the destination
whose next chute would sort the most of that load (``take_top_units``), as in ``../shared/notes/headroom.md``'s
greedy reference, with the floor's inputs only (no true arrivals, no induct buffer: the state does not carry it).

Knobs (``InductionParams``), tuned on validation days like the reactive rule's (mapping/tuning.py):

* ``scale``: share of the forecast load a destination asks chutes for; chutes persist until the vehicle departs,
  so asking for less than the whole load leaves chutes for later waves;
* ``reserve``: share of the free chutes kept back each step (0: give every one out);
* ``recirc_weight``: weight of last step's recirculation next to the new packages (0: new packages only).

It is a baseline, not the simulator's fallback: a learned policy with the ``induction`` observation
(learning/observation.py) sees the same input, so it has to beat this rule (tuned) to be worth deploying.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from chute_mapper.mapping.policy import Policy
from sim_node.config import ConfigError, FloorConfig
from sim_node.fallback import take_top_units
from sim_node.floor import FloorObservation


@dataclass(frozen=True)
class InductionParams:
    scale: float = 1.0
    reserve: float = 0.0
    recirc_weight: float = 1.0

    def __post_init__(self):
        if not (self.scale > 0 and 0 <= self.reserve < 1 and self.recirc_weight >= 0):
            raise ConfigError(f"induction rule parameters out of range: {self} (need scale > 0, 0 <= reserve < 1, "
                              "recirc_weight >= 0)")

    def to_dict(self) -> dict:
        return asdict(self)


PLAIN_INDUCTION = InductionParams()


def induction_action(obs: FloorObservation, cfg: FloorConfig, params: InductionParams = PLAIN_INDUCTION) -> np.ndarray:
    """Joint action: the free chutes (less the reserve) to the largest unit gains, a destination's (k+1)-th new chute
    gaining the packages of the forecast load it would sort beyond the chutes it holds (at most a chute's capacity)."""
    if obs.arrived_last is None:
        raise ValueError(f"the induction rule needs the previous step's induction (arrived_last); the observation "
                         f"of step {obs.step} has none")
    k = cfg.chute_capacity
    units = np.arange(cfg.action_max)[None, :]  # chutes asked before this one
    load = params.scale * (obs.arrived_last + params.recirc_weight * obs.recirculated_last).astype(np.float64)
    held = obs.chutes_assigned.astype(np.float64) * k
    gain = np.clip(load[:, None] - held[:, None] - units * k, 0.0, float(k))
    budget = obs.budget - int(np.floor(params.reserve * obs.budget)) if params.reserve else obs.budget
    return take_top_units(gain, budget)


class InductionRulePolicy(Policy):
    """The induction rule; with tuned ``params`` it is ``induction (tuned)`` (mapping/tuning.py)."""

    needs_induction = True

    def __init__(self, cfg: FloorConfig, params: InductionParams = PLAIN_INDUCTION, name: str | None = None):
        self.cfg = cfg
        self.params = params
        self.name = name or ("induction" if params == PLAIN_INDUCTION else "induction (tuned)")

    def act(self, obs: FloorObservation) -> np.ndarray:
        return induction_action(obs, self.cfg, self.params)
