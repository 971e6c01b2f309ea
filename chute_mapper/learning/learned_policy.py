"""The learned policy: the shared Q' network plus the integer program, behind the common Policy interface."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from chute_mapper.learning.manifest import Manifest
from chute_mapper.learning.model_io import LoadedModel, load_group_specific, load_model, read_manifest
from chute_mapper.learning.observation import Observation
from chute_mapper.learning.qnet import SharedQNet, q_values
from chute_mapper.mapping.allocation import allocate
from chute_mapper.mapping.policy import Policy
from sim_node.config import FloorConfig
from sim_node.floor import FloorObservation


@dataclass(frozen=True)
class Decision:
    """One decision and where its time went (the mapper publishes both)."""

    action: np.ndarray
    qnet_ms: float
    solve_ms: float


class VDNPolicy(Policy):
    def __init__(self, net: SharedQNet, cfg: FloorConfig, solver: str = "dp", name: str = "vdn",
                 observation: Observation | None = None):
        self.net = net.eval()
        self.cfg = cfg
        self.observation = observation or Observation()
        self.solver = solver
        self.name = name
        self.manifest: Manifest | None = None  # set when loaded from a model directory

    @staticmethod
    def load(path: str | Path, cfg: FloorConfig, solver: str = "dp") -> "VDNPolicy":
        m: LoadedModel = load_model(path, cfg, kind="vdn")
        policy = VDNPolicy(m.net, cfg, solver, name=m.manifest.name, observation=m.observation)
        policy.manifest = m.manifest
        return policy

    @property
    def needs_induction(self) -> bool:
        return self.observation.needs_induction

    def q_values(self, features: np.ndarray) -> np.ndarray:
        return q_values(self.net, features)

    def decide(self, obs: FloorObservation) -> Decision:
        t0 = time.perf_counter()
        q = self.q_values(self.observation.features(obs))
        t1 = time.perf_counter()
        action = allocate(q, obs.budget, self.solver)
        return Decision(action, 1e3 * (t1 - t0), 1e3 * (time.perf_counter() - t1))

    def act(self, obs: FloorObservation) -> np.ndarray:
        return self.decide(obs).action


class GroupSpecificPolicy(Policy):
    """The lower bound of the paper's tables: each group's own MARL policy, told the group (an oracle)."""

    def __init__(self, members: dict[int, VDNPolicy], name: str = "group-specific"):
        self.members = members
        self.name = name
        self.current: VDNPolicy | None = None

    @staticmethod
    def load(path: str | Path, cfg: FloorConfig, solver: str = "dp") -> "GroupSpecificPolicy":
        manifest, loaded = load_group_specific(path, cfg)
        members = {g: VDNPolicy(m.net, cfg, solver, name=f"group {g + 1}", observation=m.observation)
                   for g, m in loaded.items()}
        return GroupSpecificPolicy(members, name=manifest.name)

    def reset(self, seed, group=None) -> None:
        if group is None or group not in self.members:
            have = sorted(g + 1 for g in self.members)
            raise ValueError(f"the group-specific policy needs the day's group and has models for {have}; "
                             f"got {None if group is None else group + 1}")
        self.current = self.members[group]

    def act(self, obs: FloorObservation) -> np.ndarray:
        if self.current is None:
            raise RuntimeError("reset(seed, group) the group-specific policy before acting")
        return self.current.act(obs)


def load_policy(path: str | Path, cfg: FloorConfig, solver: str = "dp") -> Policy:
    """A VDN model directory or a directory of group-specific models."""
    kind = read_manifest(path).kind
    if kind == "group-specific":
        return GroupSpecificPolicy.load(path, cfg, solver)
    return VDNPolicy.load(path, cfg, solver)


def set_torch_threads(n: int) -> None:
    """Threads for the Q' forward pass (the mapper node's ``torch_threads``); keeps torch inside learning/."""
    torch.set_num_threads(int(n))
