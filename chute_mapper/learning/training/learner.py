"""The learner: VDN TD loss with a target network; the target's max is over FEASIBLE joint actions.

    a'* = argmax_{a' : sum a' <= budget(s')} sum_i Qbar'(i, o'_i, a'_i)      (Section 3.4, batched DP)

``td: joint`` regresses the joint Q on the team reward: (sum_i Q'_i - [r + gamma sum_i Qbar'_i(a'*_i)])^2.
``td: per_agent`` uses the paper's per-agent rewards r_i (Section 3.1): sum_i (Q'_i - [r_i + gamma
Qbar'_i(a'*_i)])^2. Both targets sum to the same joint target; the per-agent one gives each destination
its own recirculation as credit instead of the whole floor's, which is far less noisy with many agents.
In both, a'* is the budget-constrained joint argmax, not each agent's unconstrained max.
``chute_price`` > 0 replaces r_i by r_i - chute_price * a_i in every target: with per-agent credit the chute budget's
opportunity cost otherwise reaches no one (a chute given now to a destination that hardly needs it is the one a
busy destination lacks later), and on the simplified floor the greedy plan then rests on the sign of near-zero
Q' differences (docs/learning.md).
"""

from __future__ import annotations

import copy

import numpy as np
import torch
from torch import nn

from chute_mapper.learning.qnet import SharedQNet, joint_q, q_values
from chute_mapper.learning.training.config import TrainConfig
from chute_mapper.learning.training.replay import Batch
from chute_mapper.mapping.allocation import allocate_batch, best_values


def state_values(net: SharedQNet, features: np.ndarray, budgets: np.ndarray) -> np.ndarray:
    """V(s) = max over feasible joint actions of ``net``'s joint Q, for each state of a batch: (K,) float32."""
    return best_values(q_values(net, features, dtype=np.float32), np.asarray(budgets), dtype=np.float32)


def margin_loss(q: torch.Tensor, a: torch.Tensor, margin: float) -> torch.Tensor:
    """DQfD (Hester et al. 2018, eq. 2), per agent: max_b [Q'(b) + margin * (b != a)] - Q'(a), averaged.

    Zero once every agent's Q' ranks the demonstrated action first by ``margin``; then each agent's unconstrained
    best is the demonstration, and the integer program returns it whenever it fits the budget (the rule's
    actions always do)."""
    q_a = q.gather(-1, a.unsqueeze(-1)).squeeze(-1)
    penalty = torch.full_like(q, margin).scatter(-1, a.unsqueeze(-1), 0.0)
    return ((q + penalty).max(dim=-1).values - q_a).mean()


class VDNLearner:
    def __init__(self, net: SharedQNet, cfg: TrainConfig):
        self.net = net
        self.cfg = cfg
        self.target = copy.deepcopy(net)
        self.target.requires_grad_(False)
        self.opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
        self.updates = 0
        self.loss_fn = nn.MSELoss() if cfg.loss == "mse" else nn.SmoothL1Loss()

    def target_values(self, features: np.ndarray, budgets: np.ndarray) -> np.ndarray:
        """max over feasible joint actions of the target network's joint Q, for each state: (K,)."""
        return state_values(self.target, features, budgets)

    def update(self, batch: Batch, imitation: float = 0.0, demos: Batch | None = None,
               demo_weight: float = 0.0) -> float:
        """One gradient step on ``batch``; ``imitation`` > 0 adds that weight of DQfD's large-margin loss, which
        makes each agent's Q' prefer the action taken in ``batch`` (a demonstration) by ``cfg.imitation_margin``;
        ``demos`` adds ``demo_weight`` times that loss on a batch of demonstrations (DQfD during RL)."""
        s = torch.from_numpy(batch.s)
        a = torch.from_numpy(batch.a)
        r = torch.from_numpy(batch.r)  # (B, N)
        if self.cfg.chute_price:
            r = r - self.cfg.chute_price * a.to(r.dtype)  # the chute budget's constant price (config.py)
        done = torch.from_numpy(batch.done)
        if self.cfg.td == "joint":
            s2 = torch.from_numpy(batch.s2)
            if self.cfg.double_q:
                with torch.no_grad():
                    # double DQN: the online network picks the feasible joint action, the target scores it
                    best, _ = allocate_batch(self.net(s2).numpy(), batch.budget2, dtype=np.float32)
                    nxt = joint_q(self.target(s2), torch.from_numpy(best))
            else:
                nxt = torch.from_numpy(self.target_values(batch.s2, batch.budget2).astype(np.float32))
            y = r.sum(dim=1) + self.cfg.gamma * (1.0 - done) * nxt
            q_s = self.net(s)
            pred = joint_q(q_s, a)
        else:
            with torch.no_grad():
                qn = self.target(torch.from_numpy(batch.s2))
                best, _, price = allocate_batch(qn.numpy(), batch.budget2, want_actions=True, dtype=np.float32,
                                                marginal=True)
                nxt = qn.gather(-1, torch.from_numpy(best).unsqueeze(-1)).squeeze(-1)
            y = r + self.cfg.gamma * (1.0 - done)[:, None] * nxt
            if self.cfg.td == "priced":
                # a chute taken now and still held at s' is one chute fewer in s''s budget: charge its
                # shadow price there, V(s', M'+1) - V(s', M'), to the agent that took it
                charge = torch.from_numpy(price.astype(np.float32))[:, None] * torch.from_numpy(batch.kept).float()
                y = y - self.cfg.gamma * (1.0 - done)[:, None] * charge
            q_s = self.net(s)
            pred = q_s.gather(-1, a.unsqueeze(-1)).squeeze(-1)
        loss = self.loss_fn(pred, y)
        if imitation > 0:
            loss = loss + imitation * margin_loss(q_s, a, self.cfg.imitation_margin)
        if demos is not None and demo_weight > 0:
            q_d = self.net(torch.from_numpy(demos.s))
            loss = loss + demo_weight * margin_loss(q_d, torch.from_numpy(demos.a), self.cfg.imitation_margin)
        self.opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(self.net.parameters(), self.cfg.grad_clip)
        self.opt.step()
        self.updates += 1
        if self.updates % self.cfg.target_update == 0:
            self.target.load_state_dict(self.net.state_dict())
        return float(loss.item())
