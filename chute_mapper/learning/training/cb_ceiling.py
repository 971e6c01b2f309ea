"""How often ANY predictor of the state could name a step's worst group: the ceiling on Q_CB's hit rate.

Q_CB's evaluation (``cb.evaluate_cb``) calls a step's worst group the argmin of the groups' targets on the day's
own noise: one draw of the step's packages, the same draw for every group. A predictor sees the state and the
action, not that draw, so the best it can do is to name the group whose target is worst in expectation. This
module estimates that expectation by stepping the same state under ``draws`` fresh draws of the day's noise
(Floor.snapshot / restore leave the day itself untouched) and counts how often the expected worst group is the
realised one. The best pick for the hit rate is the group most often worst over the draws (the mode); its hit rate
is the ceiling: no predictor of the state beats it, up to the estimate's own noise. It also counts how often Q_CB
names the expected worst group, the part of the hit rate a predictor can be blamed for.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from chute_mapper.learning.qnet import BanditNet, SharedQNet, bandit_values
from chute_mapper.learning.training.cb import judged_steps
from chute_mapper.learning.training.config import TrainConfig
from sim_node.floor import Floor
from sim_node.induction import DayNoise
from sim_node.scenario import Scenario

CEILING_SEED_TAG = 5501

NoiseSource = Callable[[Floor, int, int], DayNoise]  # (floor, step, draw) -> the noise that draw steps under


def fresh_noise(seed: int) -> NoiseSource:
    """Independent draws of a day's noise (the floor's mode and volume), reproducible from ``seed``."""
    rng = np.random.default_rng([seed, CEILING_SEED_TAG])

    def draw(floor: Floor, step: int, k: int) -> DayNoise:
        return DayNoise.draw(rng, floor.groups.mode, floor.groups.volume, floor.cfg.n_steps)

    return draw


@dataclass(frozen=True)
class HitCeiling:
    """Over the greedy days of one policy: how often the group most often worst over the draws is the realised
    worst group (the ceiling), how often the expected worst group is, how often Q_CB names the realised one (its
    hit rate) and the expected one, and a random pick's chance."""

    ceiling: float
    expected_hit_rate: float
    cb_hit_rate: float | None  # None: no Q_CB given
    cb_expected_hit_rate: float | None
    random_hit_rate: float
    steps: int
    draws: int

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@torch.no_grad()
def hit_ceiling(scenario: Scenario, cfg: TrainConfig, policy_net: SharedQNet, days: int, seed: int, draws: int,
                cb: BanditNet | None = None, value_net: SharedQNet | None = None,
                noise: NoiseSource | None = None) -> HitCeiling:
    """The ceiling on ``policy_net``'s greedy days (the same days and truth as ``evaluate_cb`` with this seed);
    ``noise`` replaces the fresh draws (a test hands back the day's own noise: the ceiling is then 1)."""
    if draws < 1:
        raise ValueError(f"draws must be at least 1, got {draws}")
    G, source = len(scenario.groups), noise or fresh_noise(seed)
    realised_worst, expected_worst, mode_worst, picks = [], [], [], []
    for st in judged_steps(scenario, cfg, policy_net, days, seed, value_net):  # evaluate_cb's days and truth
        floor = st.floor
        snap = floor.snapshot()
        expected, times_worst = np.zeros(G), np.zeros(G)
        for k in range(draws):
            floor.restore(dataclasses.replace(snap, noise=source(floor, st.obs.step, k)))
            t = st.score(floor.step_all_groups(st.actions))
            expected += t
            times_worst[np.argmin(t)] += 1
        floor.restore(snap)
        realised_worst.append(int(np.argmin(st.truth)))
        expected_worst.append(int(np.argmin(expected)))
        # the mode; among groups worst equally often, the one worst in expectation
        tied = np.flatnonzero(times_worst == times_worst.max())
        mode_worst.append(int(tied[np.argmin(expected[tied])]))
        if cb is not None:
            picks.append(int(np.argmin(bandit_values(cb, st.features, st.actions))))
    real, exp_ = np.array(realised_worst), np.array(expected_worst)
    pick = np.array(picks) if cb is not None else None
    return HitCeiling(
        ceiling=float((np.array(mode_worst) == real).mean()), expected_hit_rate=float((exp_ == real).mean()),
        cb_hit_rate=None if pick is None else float((pick == real).mean()),
        cb_expected_hit_rate=None if pick is None else float((pick == exp_).mean()),
        random_hit_rate=1.0 / G, steps=int(real.size), draws=draws)
