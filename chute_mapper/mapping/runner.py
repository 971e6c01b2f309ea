"""Runs policies on the floor for whole days (the in-process path that the ROS path must match)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chute_mapper.mapping.policy import Policy
from sim_node.floor import DayMetrics, Floor
from sim_node.seeds import day_seed, policy_seed


def run_day(floor: Floor, policy: Policy, group: int, seed: int, day: int = 0) -> DayMetrics:
    obs = floor.reset(day_seed(seed, day), group)
    policy.reset(policy_seed(seed, day), group=group)
    while not floor.done:
        step = floor.step_index
        outcome = floor.step(policy.act(obs))
        policy.observe_induction(step, outcome.arrivals)
        obs = floor.observe()
    return floor.metrics()


@dataclass(frozen=True)
class RunResult:
    policy: str
    group: int  # 1-based, as users see it
    seed: int
    days: list[DayMetrics]

    def mean(self) -> dict[str, float]:
        keys = self.days[0].to_dict().keys()
        return {k: float(np.mean([d.to_dict()[k] for d in self.days])) for k in keys}


def simulate(floor: Floor, policy: Policy, group: int, days: int, seed: int) -> RunResult:
    """``group`` is 0-based; the result reports it 1-based."""
    out = [run_day(floor, policy, group, seed, d) for d in range(days)]
    return RunResult(policy.name, group + 1, seed, out)
