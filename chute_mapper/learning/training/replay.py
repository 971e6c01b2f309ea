"""Replay buffer of floor transitions (numpy ring buffer)."""

from __future__ import annotations

import numpy as np


class ReplayBuffer:
    def __init__(self, capacity: int, n_agents: int, n_features: int, seed=0):
        self.capacity = capacity
        self.s = np.zeros((capacity, n_agents, n_features), dtype=np.float32)
        self.a = np.zeros((capacity, n_agents), dtype=np.int64)
        self.r = np.zeros((capacity, n_agents), dtype=np.float32)  # per-agent rewards r_i (Section 3.1)
        self.s2 = np.zeros((capacity, n_agents, n_features), dtype=np.float32)
        self.budget2 = np.zeros(capacity, dtype=np.int64)
        self.kept = np.zeros((capacity, n_agents), dtype=np.int64)  # new chutes still held at s' (not released)
        self.done = np.zeros(capacity, dtype=np.float32)
        self.group = np.zeros(capacity, dtype=np.int64)
        self.size = 0
        self.pos = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def add(self, s, a, r, s2, budget2, done, group, kept=None) -> None:
        """``r``: the agents' rewards (N,), already scaled; ``kept``: a_i if i's chutes were not released."""
        i = self.pos
        self.s[i], self.a[i], self.r[i], self.s2[i] = s, a, r, s2
        self.kept[i] = a if kept is None else kept
        self.budget2[i], self.done[i], self.group[i] = budget2, float(done), group
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch: int) -> dict[str, np.ndarray]:
        idx = self.rng.integers(0, self.size, batch)
        return {
            "s": self.s[idx], "a": self.a[idx], "r": self.r[idx], "s2": self.s2[idx],
            "budget2": self.budget2[idx], "done": self.done[idx], "group": self.group[idx], "kept": self.kept[idx],
        }
