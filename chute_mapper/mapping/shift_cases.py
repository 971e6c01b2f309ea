"""Days outside the ambiguity set, to test the shift monitor and the guarded mapper on (issue 11).

* the history's Year 5 (``SyntheticHistory.out_of_set_distributions``): a year further on, with new destination
  popularity and wave timing;
* three shifts of our own design, each made from one in-set mixture (a seeded Dirichlet(1) over the groups, so
  every shift starts from a day the model was trained for) and changed in one way:

  - ``surge``: the same mixture with 20 % more packages (a peak day, a big promotion);
  - ``grown``: the destination with the median share gets four times its packages (a new large customer);
  - ``early``: every destination's day comes one hour earlier (an earlier first wave; the first hour's packages
    are dropped and the day renormalised, so the volume is the same). Groups without a time profile (per-step
    volume with the same mix every step) do not change under it, and it is left out for them.
"""

from __future__ import annotations

import numpy as np

from chute_mapper.mapping.shift import ShiftGroups
from sim_node.induction import GroupSet, InductionDistribution
from sim_node.scenario import Scenario

SHIFT_SEED = 17  # the mixture every designed shift starts from
SURGE = 1.2
GROWTH = 4.0
EARLIER_HOURS = 1.0
DESCRIPTIONS = {
    "surge": f"volume surge: an in-set mixture with {100 * (SURGE - 1):.0f} % more packages",
    "grown": f"a mid-sized destination (median share) grows {GROWTH:g}-fold",
    "early": f"the day's waves come {EARLIER_HOURS:g} h earlier",
}


def base_mixture(groups: GroupSet | ShiftGroups, seed: int = SHIFT_SEED) -> InductionDistribution:
    sg = ShiftGroups.of(groups)
    weights = np.random.default_rng(seed).dirichlet(np.ones(sg.shape[0]))
    return sg.distribution(weights, "in-set mixture")


def _normalised(probs: np.ndarray, mode: str) -> np.ndarray:
    return probs / probs.sum(axis=1, keepdims=True) if mode == "per_step" else probs / probs.sum()


def designed_shifts(groups: GroupSet | ShiftGroups, steps_per_hour: float,
                    seed: int = SHIFT_SEED) -> list[InductionDistribution]:
    """The three designed shifts (module docstring) of ``groups``' mixture ``seed``; ``early`` only where the groups
    have a time profile."""
    base = base_mixture(groups, seed)
    p, mode = base.probs, base.mode
    out = [InductionDistribution("surge", p, int(round(SURGE * base.volume)), mode)]
    share = p.sum(axis=0)
    grown = p.copy()
    grown[:, int(np.argsort(share, kind="stable")[len(share) // 2])] *= GROWTH
    out.append(InductionDistribution("grown", _normalised(grown, mode), base.volume, mode))
    k = int(round(EARLIER_HOURS * steps_per_hour))
    if mode == "per_day" and 0 < k < len(p):
        early = np.zeros_like(p)
        early[: len(p) - k] = p[k:]
        out.append(InductionDistribution("early", _normalised(early, mode), base.volume, mode))
    return out


def out_of_set_cases(scenario: Scenario) -> list[InductionDistribution]:
    """Year 5 (a history scenario's) and the designed shifts of the scenario's groups."""
    hist = scenario.history
    year5 = hist.out_of_set_distributions() if hist is not None else []
    steps_per_hour = 60.0 / scenario.config.floor.step_minutes
    return year5 + designed_shifts(scenario.groups, steps_per_hour)
