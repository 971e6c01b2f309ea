"""The networks: the shared per-destination Q' (Section 3.3, VDN) and the bandit predictor Q_CB (Section 4.1).

Both take a batch of floor observations as (batch, agents, features) and are plain ``nn.Module``s whose
weights are a state_dict of tensors (saved as safetensors, which cannot execute code when loaded).
``q_values`` and ``bandit_values`` are the one way numpy code asks them: numpy in, numpy out, no gradient.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn


@dataclass(frozen=True)
class NetShape:
    """What a network is built for; a model directory records it and loading checks it against the floor."""

    n_agents: int
    n_features: int
    n_actions: int  # a_max + 1 ("0..a_max new chutes")
    embed_dim: int
    hidden: tuple[int, ...]

    def to_dict(self) -> dict:
        return {
            "n_agents": self.n_agents,
            "n_features": self.n_features,
            "n_actions": self.n_actions,
            "embed_dim": self.embed_dim,
            "hidden": list(self.hidden),
        }

    @staticmethod
    def from_dict(d: dict) -> "NetShape":
        return NetShape(int(d["n_agents"]), int(d["n_features"]), int(d["n_actions"]), int(d["embed_dim"]),
                        tuple(int(h) for h in d["hidden"]))


def _mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class SharedQNet(nn.Module):
    """Q'(i, o_i, .): one network for every destination, told which one it is by a learned embedding.

    The joint Q of a joint action is the sum of the agents' chosen entries (VDN, eq. (9)).
    """

    def __init__(self, shape: NetShape):
        super().__init__()
        self.shape = shape
        self.embed = nn.Embedding(shape.n_agents, shape.embed_dim)
        self.body = _mlp([shape.embed_dim + shape.n_features, *shape.hidden, shape.n_actions])
        self.register_buffer("agent_ids", torch.arange(shape.n_agents), persistent=False)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """(B, N, F) -> (B, N, A+1)."""
        B = features.shape[0]
        ids = self.embed(self.agent_ids).unsqueeze(0).expand(B, -1, -1)
        return self.body(torch.cat([ids, features], dim=-1))


def joint_q(q: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """VDN: sum_i Q'(i, o_i, a_i). q (B, N, A+1), actions (B, N) long -> (B,)."""
    return q.gather(-1, actions.unsqueeze(-1)).squeeze(-1).sum(dim=-1)


class BanditNet(nn.Module):
    """Q_CB(s, a, g): for a context (state, joint action), one predicted team value per induction group.

    The team reward is a sum over destinations and each destination's recirculation depends mainly on its
    own observation and action, so the context is encoded the same way: a shared per-destination encoder
    of (identity, o_i, a_i) whose outputs are summed, then one output per group.
    """

    def __init__(self, shape: NetShape, n_groups: int):
        super().__init__()
        self.shape = shape
        self.n_groups = n_groups
        self.embed = nn.Embedding(shape.n_agents, shape.embed_dim)
        self.body = _mlp([shape.embed_dim + shape.n_features + shape.n_actions, *shape.hidden, n_groups])
        self.register_buffer("agent_ids", torch.arange(shape.n_agents), persistent=False)

    def forward(self, features: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """features (B, N, F), actions (B, N) long -> (B, G)."""
        B = features.shape[0]
        ids = self.embed(self.agent_ids).unsqueeze(0).expand(B, -1, -1)
        onehot = nn.functional.one_hot(actions, self.shape.n_actions).to(features.dtype)
        return self.body(torch.cat([ids, features, onehot], dim=-1)).sum(dim=1)


@torch.no_grad()
def q_values(net: SharedQNet, features: np.ndarray, dtype=np.float64) -> np.ndarray:
    """Q' for numpy features: (N, F) -> (N, A+1), or a batch (B, N, F) -> (B, N, A+1).

    The network runs in float32; the values come back as ``dtype`` (float64 for the integer program,
    float32 where a TD target is computed in the network's own precision).
    """
    x = torch.from_numpy(np.ascontiguousarray(features, dtype=np.float32))
    single = x.ndim == 2
    q = net(x[None] if single else x).numpy()
    return np.asarray(q[0] if single else q, dtype=dtype)


@torch.no_grad()
def bandit_values(net: BanditNet, features: np.ndarray, actions: np.ndarray, dtype=np.float64) -> np.ndarray:
    """Q_CB for numpy contexts: features (N, F) and joint action (N,) -> one value per group (G,);
    or a batch (B, N, F), (B, N) -> (B, G)."""
    x = torch.from_numpy(np.ascontiguousarray(features, dtype=np.float32))
    a = torch.from_numpy(np.asarray(actions, dtype=np.int64))
    single = x.ndim == 2
    p = net(x[None], a[None]) if single else net(x, a)
    p = p.numpy()
    return np.asarray(p[0] if single else p, dtype=dtype)
