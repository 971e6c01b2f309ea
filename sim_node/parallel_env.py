"""PettingZoo ParallelEnv over the floor: one agent per destination, one day per episode.

    from sim_node.parallel_env import parallel_env

    env = parallel_env(scenario="simplified")        # or env(...) for the AEC version
    obs, infos = env.reset(seed=0)
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)

A per-agent action mask cannot express the shared chute budget (it couples all agents), so the budget is
in every agent's info (``budget``) and in ``state()``; joint selection is the learner's job. A joint
action over the budget is handled as ``over_budget`` says:

* ``"project"`` (the default): it is projected onto the budget by ``project_onto_budget`` (the largest
  requests are trimmed first, so every request at or below a common level is granted in full) and every
  agent's info says what it asked for (``requested``), what it got (``granted``) and ``projected=True``;
* ``"raise"``: ``InfeasibleActionError`` (the floor's own check), the floor does not move;
* ``"fallback"``: the step runs with "no new chutes" and the infos say ``fallback=True``.
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from sim_node.floor import FEATURE_NAMES, Floor, InfeasibleActionError
from sim_node.scenario import Scenario

OVER_BUDGET = ("project", "raise", "fallback")


def project_onto_budget(requested, budget: int) -> np.ndarray:
    """The joint action granted for ``requested`` under ``budget`` new chutes: unchanged when it fits; otherwise
    every request is capped at the highest level ``c`` with sum(min(request, c)) <= budget, and the chutes
    that are left (fewer than the requests above ``c``) go one each to those requests, lowest destination
    first. Deterministic; never more than asked, never over the budget."""
    want = np.asarray(requested, dtype=np.int64)
    if int(want.sum()) <= budget:
        return want.copy()
    cap = 0
    while int(np.minimum(want, cap + 1).sum()) <= budget:
        cap += 1
    granted = np.minimum(want, cap)
    left = max(0, budget - int(granted.sum()))
    granted[np.flatnonzero(want > cap)[:left]] += 1
    return granted


class ChuteMappingParallelEnv(ParallelEnv):
    metadata = {"name": "chute_mapping_v0", "render_modes": []}

    def __init__(self, scenario: str | Scenario = "simplified", group: int | None = None,
                 over_budget: str = "project"):
        """``group``: 1-based induction group for every episode; None draws one per episode. ``over_budget``: one
        of OVER_BUDGET (see the module's doc)."""
        if over_budget not in OVER_BUDGET:
            raise ValueError(f"over_budget must be one of {', '.join(OVER_BUDGET)}; got {over_budget!r}")
        self.scenario = scenario if isinstance(scenario, Scenario) else Scenario.load(scenario)
        self.floor: Floor = self.scenario.floor()
        self.cfg = self.scenario.config.floor
        self.fixed_group = None if group is None else self.scenario.group_index(group)
        self.over_budget = over_budget
        self.possible_agents = [f"dest_{i}" for i in range(self.cfg.n_destinations)]
        self.agents: list[str] = []
        self.render_mode = None
        self._rng = np.random.default_rng()
        self.fallback_steps = 0
        self.projected_steps = 0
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
        self.projected_steps = 0
        return self._observations(), self._infos()

    def step(self, actions):
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"step {self.floor.step_index}: no action for {len(missing)} agent(s), e.g. {missing[:3]}")
        requested = np.array([int(actions[a]) for a in self.possible_agents], dtype=np.int64)
        granted = requested
        fallback = projected = False
        if self.over_budget == "project" and int(requested.sum()) > self.floor.budget():
            granted = project_onto_budget(requested, self.floor.budget())
            projected = True
            self.projected_steps += 1
        try:
            out = self.floor.step(granted)
        except InfeasibleActionError:
            if self.over_budget != "fallback":
                raise
            fallback = True
            self.fallback_steps += 1
            granted = np.zeros_like(requested)
            out = self.floor.step(granted)
        rewards = {a: float(out.rewards[i]) for i, a in enumerate(self.possible_agents)}
        done = self.floor.done
        obs = self._observations()
        infos = self._infos(fallback, projected, requested, granted)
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

    def _infos(self, fallback: bool = False, projected: bool = False, requested=None, granted=None):
        """Per agent: the budget of the coming step, its index, and how the last joint action was applied."""
        budget = self.floor.budget()
        step = self.floor.step_index
        infos = {}
        for i, a in enumerate(self.possible_agents):
            info = {"budget": budget, "step": step, "fallback": fallback, "projected": projected}
            if requested is not None:
                info.update(requested=int(requested[i]), granted=int(granted[i]))
            infos[a] = info
        return infos


def parallel_env(**kwargs) -> ChuteMappingParallelEnv:
    """The environment as PettingZoo's parallel API has it (``ChuteMappingParallelEnv``'s arguments)."""
    return ChuteMappingParallelEnv(**kwargs)


def env(**kwargs):
    """The same environment under PettingZoo's AEC API (agents act in turn; the floor steps after the last)."""
    return parallel_to_aec(parallel_env(**kwargs))
