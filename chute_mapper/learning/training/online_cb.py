"""DRMARL with Q_CB refitted on the states of the policy it guides (issue 10, "Q_CB on the states that matter").

Algorithm 1 fits Q_CB once, on contexts of a MARL policy; DRMARL then visits other states, where Q_CB named the
worst group at 39 % (simplified) and 7 % (large) of steps. Here Q_CB starts from Algorithm 1's fit and keeps
learning during Algorithm 2 from the same bandit feedback (eq. 16): each step runs under the group it picks
(argmin, or a uniformly random group with probability ``cb.eps_end``), and the observed target of that group
(the scaled team reward, plus gamma times the target network's value of the next state for ``worst_case:
return``) is regressed, one gradient step per environment step. Every ``probe_every``-th step the step is run
under every group at once (the batched step) to measure whether argmin Q_CB was the true worst group: the hit
rate on the policy's own states, logged per round in curves.csv (``cb.probes: random``: each step with chance
1 / ``probe_every`` instead, so that no step of the day is left out). Those probes cost 1 + G single-group steps.
With ``cb.feedback: full`` each probe's targets for every group are also kept (a second buffer) and regressed on
all outputs, one more gradient step per environment step once that buffer holds a batch: the probes then teach
Q_CB the policy's own states as well as measure it, at no extra simulation.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from chute_mapper.learning.qnet import BanditNet
from chute_mapper.learning.training.cb import Context, context_buffer, feedback_step, fit_step
from chute_mapper.learning.training.config import TrainConfig
from chute_mapper.learning.training.groups import BanditGroups, StepResult
from chute_mapper.learning.training.resume import (
    buffer_tensors,
    load_buffer,
    load_optimizer,
    optimizer_tensors,
    prefixed,
)


class OnlineBanditGroups(BanditGroups):
    name = "cb_online"

    def __init__(self, cb: BanditNet, cfg: TrainConfig, reward_scale: float, seed):
        super().__init__(cb)
        self.cfg = cfg
        self.reward_scale = reward_scale
        self.rng = np.random.default_rng(seed)
        self.opt = torch.optim.Adam(cb.parameters(), lr=cfg.cb.lr)
        self.buffer = context_buffer(cfg.cb.buffer_size, cb.shape, self.rng)
        self.full_buffer = (context_buffer(cfg.cb.buffer_size, cb.shape, self.rng, cb.n_groups)
                            if cfg.cb.feedback == "full" else None)
        self.value_fn: Callable | None = None  # the trainer binds its target network's V(s') (worst_case: return)
        self.observation = None  # the trainer sets the network's observation set
        self.steps = self.hits = self.probes = 0
        self.round_hits = self.round_probes = 0

    def step(self, floor, features, actions):
        pred = self.predict(features, actions)
        G = pred.shape[0]
        g = int(self.rng.integers(G)) if self.rng.random() < self.cfg.cb.eps_end else int(np.argmin(pred))
        value = self.value_fn if self.cfg.worst_case == "return" else None
        every = self.cfg.cb.probe_every
        probe = bool(self.rng.random() < 1.0 / every) if self.cfg.cb.probes == "random" else self.steps % every == 0
        out, y = feedback_step(floor, actions, g, probe, self.reward_scale, self.cfg.gamma, value, self.observation)
        simulated = 1
        if probe:  # every group's target of this (state, action): the truth
            truth, y, simulated = y, float(y[g]), G
            hit = int(np.argmin(pred) == np.argmin(truth))
            self.hits, self.probes = self.hits + hit, self.probes + 1
            self.round_hits, self.round_probes = self.round_hits + hit, self.round_probes + 1
            if self.full_buffer is not None:
                self.full_buffer.add(Context(features, actions, g, truth))
        self.steps += 1
        self.buffer.add(Context(features, actions, g, y))
        B = self.cfg.cb.batch_size
        if len(self.buffer) >= B:
            fit_step(self.cb, self.opt, self.buffer.sample(B), self.cfg.grad_clip)
        if self.full_buffer is not None and len(self.full_buffer) >= B:
            fit_step(self.cb, self.opt, self.full_buffer.sample(B), self.cfg.grad_clip)
        return StepResult(out, g, simulated)

    def bind(self, observation, value_fn):
        self.observation = observation
        if self.value_fn is None and self.cfg.worst_case == "return":
            self.value_fn = value_fn

    def companion(self):
        return self.cb

    def round_hit_rate(self) -> float | None:
        """The hit rate of the probes since the last call (a lockstep round), or None if there were none."""
        rate = self.round_hits / self.round_probes if self.round_probes else None
        self.round_hits = self.round_probes = 0
        return rate

    # ------------------------------------------------------------------ what a training checkpoint keeps
    def state_tensors(self) -> dict[str, torch.Tensor]:
        t = {f"cb.{k}": v for k, v in self.cb.state_dict().items()}
        t.update({f"opt.{k}": v for k, v in optimizer_tensors(self.opt).items()})
        t.update({f"buffer.{k}": v for k, v in buffer_tensors(self.buffer).items()})
        if self.full_buffer is not None:
            t.update({f"full_buffer.{k}": v for k, v in buffer_tensors(self.full_buffer).items()})
        return t

    def state_meta(self) -> dict:
        meta = {"steps": self.steps, "hits": self.hits, "probes": self.probes, "size": self.buffer.size,
                "pos": self.buffer.pos, "optimizer_groups": self.opt.state_dict()["param_groups"]}
        if self.full_buffer is not None:
            meta.update(full_size=self.full_buffer.size, full_pos=self.full_buffer.pos)
        return meta

    def load_state(self, t: dict[str, torch.Tensor], meta: dict | None) -> None:
        self.cb.load_state_dict(prefixed(t, "cb."))
        load_optimizer(self.opt, prefixed(t, "opt."), meta["optimizer_groups"])
        load_buffer(self.buffer, prefixed(t, "buffer."), int(meta["size"]), int(meta["pos"]))
        if self.full_buffer is not None:
            load_buffer(self.full_buffer, prefixed(t, "full_buffer."), int(meta["full_size"]), int(meta["full_pos"]))
        self.steps, self.hits, self.probes = int(meta["steps"]), int(meta["hits"]), int(meta["probes"])
