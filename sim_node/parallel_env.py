"""PettingZoo ParallelEnv over the floor: one agent per destination, one day per episode.

A per-agent action mask cannot express the shared chute budget (it couples all agents), so the budget is
in every agent's info (``budget``) and in ``state()``; joint selection is the learner's job. A joint
action over the budget either raises (``on_infeasible="raise"``, the default) or is replaced by the
fallback "no new chutes" and reported in the infos (``on_infeasible="fallback"``); it is never clipped.
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from sim_node.floor import FEATURE_NAMES, Floor, InfeasibleActionError
from sim_node.scenario import Scenario


class ChuteMappingParallelEnv(ParallelEnv):
    metadata = {"name": "chute_mapping_v0", "render_modes": []}

    def __init__(self, scenario: str | Scenario = "simplified", group: int | None = None, on_infeasible: str = "raise"):
        """``group``: 1-based induction group for every episode; None draws one per episode."""
        if on_infeasible not in ("raise", "fallback"):
            raise ValueError(f"on_infeasible must be 'raise' or 'fallback', got {on_infeasible!r}")
        self.scenario = scenario if isinstance(scenario, Scenario) else Scenario.load(scenario)
        self.floor: Floor = self.scenario.floor()
        self.cfg = self.scenario.config.floor
        self.fixed_group = None if group is None else self.scenario.group_index(group)
        self.on_infeasible = on_infeasible
        self.possible_agents = [f"dest_{i}" for i in range(self.cfg.n_destinations)]
        self.agents: list[str] = []
        self.render_mode = None
        self._rng = np.random.default_rng()
        self.fallback_steps = 0
        n_feat = len(FEATURE_NAMES)
        self._obs_space = spaces.Box(low=0.0, high=np.inf, shape=(n_feat,), dtype=np.float32)
        self._act_space = spaces.Discrete(self.cfg.action_max + 1)
        self.state_space = spaces.Box(low=0.0, high=np.inf, shape=(self.cfg.n_destinations * n_feat,), dtype=np.float32)

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._obs_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._act_space

    def reset(self, seed=None, options=None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        options = options or {}
        if "group" in options:
            group = self.scenario.group_index(int(options["group"]))
        elif self.fixed_group is not None:
            group = self.fixed_group
        else:
            group = int(self._rng.integers(len(self.floor.groups)))
        day_seed = int(self._rng.integers(2**63 - 1))
        self.floor.reset(day_seed, group)
        self.agents = list(self.possible_agents)
        self.fallback_steps = 0
        return self._observations(), self._infos(fallback=False)

    def step(self, actions):
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"step {self.floor.step_index}: no action for {len(missing)} agent(s), e.g. {missing[:3]}")
        joint = np.array([int(actions[a]) for a in self.possible_agents], dtype=np.int64)
        fallback = False
        try:
            out = self.floor.step(joint)
        except InfeasibleActionError:
            if self.on_infeasible == "raise":
                raise
            fallback = True
            self.fallback_steps += 1
            out = self.floor.step(np.zeros_like(joint))
        rewards = {a: float(out.rewards[i]) for i, a in enumerate(self.possible_agents)}
        done = self.floor.done
        obs = self._observations()
        infos = self._infos(fallback=fallback)
        terminations = {a: done for a in self.agents}
        truncations = {a: False for a in self.agents}
        if done:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        return self.floor.observe().features().ravel()

    def metrics(self):
        return self.floor.metrics(self.fallback_steps)

    def _observations(self):
        f = self.floor.observe().features()
        return {a: f[i] for i, a in enumerate(self.possible_agents)}

    def _infos(self, fallback: bool):
        budget = self.floor.budget()
        step = self.floor.step_index
        return {a: {"budget": budget, "step": step, "fallback": fallback} for a in self.possible_agents}
