"""The controller: holds the shared Q' network and turns observations into feasible joint actions."""

from __future__ import annotations

import numpy as np

from chute_mapper.learning.observation import Observation
from chute_mapper.learning.qnet import SharedQNet, q_values
from chute_mapper.mapping.allocation import allocate, allocate_batch
from chute_mapper.mapping.baselines import RandomPolicy
from sim_node.config import FloorConfig
from sim_node.floor import FloorObservation


class VDNController:
    def __init__(self, net: SharedQNet, cfg: FloorConfig, exploration: str = "uniform_joint", seed=0,
                 solver: str = "dp", observation: Observation | None = None):
        self.net = net
        self.cfg = cfg
        self.observation = observation or Observation()
        self.exploration = exploration
        self.solver = solver
        self.rng = np.random.default_rng(seed)
        self._uniform = RandomPolicy(cfg, seed=self.rng.integers(2**31))

    def q_values(self, features: np.ndarray) -> np.ndarray:
        """(N, F) or (B, N, F) features -> Q' values (N, A+1) or (B, N, A+1) as float64."""
        return q_values(self.net, features)

    def features(self, obs: FloorObservation) -> np.ndarray:
        """(N, F) features of ``obs`` in the network's observation set."""
        return self.observation.features(obs)

    def greedy(self, obs: FloorObservation, feats: np.ndarray | None = None) -> np.ndarray:
        feats = self.features(obs) if feats is None else feats
        return allocate(self.q_values(feats), obs.budget, self.solver)

    def act_batch(self, observations: list[FloorObservation], feats: np.ndarray, eps: float) -> np.ndarray:
        """Epsilon-greedy joint actions for the days of a vectorised rollout: (K, N) from (K, N, F) features.

        One network forward for all agents of all days and one batched integer program for the greedy ones;
        the exploration draws are those ``act`` makes, day after day in order, so a batch of one is ``act``.
        """
        K = len(observations)
        if K == 1:
            return self.act(observations[0], eps, feats[0])[None]
        q = self.q_values(feats)
        budgets = np.array([o.budget for o in observations])
        out = np.zeros((K, self.cfg.n_destinations), dtype=np.int64)
        solve = np.ones(K, dtype=bool)
        for k, obs in enumerate(observations):
            if eps <= 0:
                continue
            if self.exploration == "q_noise":
                q[k] = q[k] + eps * (q[k].std() + 1e-8) * self.rng.standard_normal(q[k].shape)
            elif self.exploration == "uniform_joint":
                if self.rng.random() < eps:
                    out[k], solve[k] = self._uniform.act(obs), False
            else:
                out[k], solve[k] = self._per_agent(obs, q[k], eps), False
        if solve.any():
            out[solve] = allocate_batch(q[solve], budgets[solve])[0]
        return out

    def act(self, obs: FloorObservation, eps: float, feats: np.ndarray | None = None) -> np.ndarray:
        """Epsilon-greedy over feasible joint actions.

        ``uniform_joint`` (Algorithm 2, line 6): with probability eps, a joint action drawn uniformly from
        all feasible ones. ``per_agent``: each agent explores with probability eps, drawing its number of
        new chutes uniformly (in random order, within what is left of the budget), and the remaining budget
        goes to the others by the integer program: a random feasible joint action that stays close to the
        greedy one, which a floor with 120 agents needs (a uniform joint action spends the whole budget).
        ``q_noise``: Gaussian noise of eps times the Q' values' spread on every Q', then the integer program.
        """
        feats = self.features(obs) if feats is None else feats
        if eps <= 0:
            return self.greedy(obs, feats)
        if self.exploration == "q_noise":
            # perturb every Q' by Gaussian noise of eps times their spread, then solve the integer program:
            # random joint actions near the greedy one, always feasible
            q = self.q_values(feats)
            noisy = q + eps * (q.std() + 1e-8) * self.rng.standard_normal(q.shape)
            return allocate(noisy, obs.budget, self.solver)
        if self.exploration == "uniform_joint":
            if self.rng.random() < eps:
                return self._uniform.act(obs)
            return self.greedy(obs, feats)
        return self._per_agent(obs, self.q_values(feats), eps)

    def _per_agent(self, obs: FloorObservation, q: np.ndarray, eps: float) -> np.ndarray:
        explore = self.rng.random(self.cfg.n_destinations) < eps
        out = np.zeros(self.cfg.n_destinations, dtype=np.int64)
        left = obs.budget
        for i in self.rng.permutation(np.flatnonzero(explore)):
            a = min(int(self.rng.integers(0, self.cfg.action_max + 1)), left)
            out[i] = a
            left -= a
        rest = np.flatnonzero(~explore)
        if rest.size:
            out[rest] = allocate(q[rest], left, self.solver)
        return out
