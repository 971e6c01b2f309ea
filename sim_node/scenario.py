"""A scenario: its config plus the induction groups built from it (analytic groups or a history's SAA)."""

from __future__ import annotations

from functools import cached_property
from pathlib import Path

import numpy as np

from sim_node.config import ConfigError, ScenarioConfig, load_scenario
from sim_node.floor import Floor, FloorDynamics
from sim_node.history import SyntheticHistory
from sim_node.induction import GroupSet, InductionDistribution, normal_destination_probabilities


class Scenario:
    def __init__(self, config: ScenarioConfig, groups: GroupSet | None = None):
        self.config = config
        if groups is not None:
            self.__dict__["groups"] = groups

    @staticmethod
    def load(name_or_path: str | Path) -> "Scenario":
        return Scenario(load_scenario(name_or_path))

    @property
    def name(self) -> str:
        return self.config.name

    @cached_property
    def history(self) -> SyntheticHistory | None:
        ind, floor = self.config.induction, self.config.floor
        if ind.kind != "history":
            return None
        last = FloorDynamics.build(floor).last_departure
        return SyntheticHistory(ind.history, floor.n_steps, floor.n_destinations, floor.step_minutes, ind.volume, last)

    @cached_property
    def groups(self) -> GroupSet:
        ind, floor = self.config.induction, self.config.floor
        if ind.kind == "normal_groups":
            dists = []
            for _, mu in enumerate(ind.normal_groups.means):
                p = normal_destination_probabilities(mu, ind.normal_groups.sigma, floor.n_destinations)
                probs = np.tile(p, (floor.n_steps, 1))
                dists.append(InductionDistribution(f"mu={mu:g}", probs, ind.volume, "per_step"))
            return GroupSet(dists)
        return self.history.group_set()

    def group_index(self, number: int) -> int:
        """User-facing groups are numbered from 1 as in the paper; inside they are 0-based. ConfigError (a
        ValueError) naming the group and the range when the scenario has no such group."""
        if not 1 <= number <= len(self.groups):
            raise ConfigError(
                f"group {number} does not exist in scenario '{self.name}' (groups are 1..{len(self.groups)})"
            )
        return number - 1

    def years(self) -> list[int]:
        """History year of each group (1-based), or all 1 for analytic groups."""
        hist = self.history
        if hist is None:
            return [1] * len(self.groups)
        out = []
        for y, n in enumerate(hist.cfg.groups_per_year, start=1):
            out.extend([y] * n)
        return out

    def floor(self) -> Floor:
        return Floor(self.config.floor, self.groups)
