"""The controller: holds the shared Q' network and turns observations into feasible joint actions."""

from __future__ import annotations

import numpy as np

from chute_mapper.learning.qnet import SharedQNet, q_values
from chute_mapper.mapping.allocation import allocate
from chute_mapper.mapping.baselines import RandomPolicy
from sim_node.config import FloorConfig
from sim_node.floor import FloorObservation


class VDNController:
    def __init__(self, net: SharedQNet, cfg: FloorConfig, exploration: str = "uniform_joint", seed=0,
                 solver: str = "dp"):
        self.net = net
        self.cfg = cfg
        self.exploration = exploration
        self.solver = solver
        self.rng = np.random.default_rng(seed)
        self._uniform = RandomPolicy(cfg, seed=self.rng.integers(2**31))

    def q_values(self, features: np.ndarray) -> np.ndarray:
        """(N, F) or (B, N, F) features -> Q' values (N, A+1) or (B, N, A+1) as float64."""
        return q_values(self.net, features)

    def greedy(self, obs: FloorObservation) -> np.ndarray:
        return allocate(self.q_values(obs.features()), obs.budget, self.solver)

    def act(self, obs: FloorObservation, eps: float) -> np.ndarray:
        """Epsilon-greedy over feasible joint actions.

        ``uniform_joint`` (Algorithm 2, line 6): with probability eps, a joint action drawn uniformly from
        all feasible ones. ``per_agent``: each agent explores with probability eps, drawing its number of
        new chutes uniformly (in random order, within what is left of the budget), and the remaining budget
        goes to the others by the integer program: a random feasible joint action that stays close to the
        greedy one, which a floor with 120 agents needs (a uniform joint action spends the whole budget).
        ``q_noise``: Gaussian noise of eps times the Q' values' spread on every Q', then the integer program.
        """
        if eps <= 0:
            return self.greedy(obs)
        if self.exploration == "q_noise":
            # perturb every Q' by Gaussian noise of eps times their spread, then solve the integer program:
            # random joint actions near the greedy one, always feasible
            q = self.q_values(obs.features())
            noisy = q + eps * (q.std() + 1e-8) * self.rng.standard_normal(q.shape)
            return allocate(noisy, obs.budget, self.solver)
        if self.exploration == "uniform_joint":
            if self.rng.random() < eps:
                return self._uniform.act(obs)
            return self.greedy(obs)
        q = self.q_values(obs.features())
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
