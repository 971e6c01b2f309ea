"""Algorithm 1: train the contextual-bandit predictor Q_CB(s, a, g) of each group's value, and measure it.

Contexts (s, a) come from a trained MARL policy acting greedily; at each step a group g' is chosen
(uniformly with probability epsilon_CB, else argmin Q_CB) and the step is executed under it; only g''s
output is regressed on what was observed (bandit feedback, eq. (16)). The regression target is the
scaled team reward (``worst_case: reward``), or, for the large-scale approximation eq. (17), the reward
plus gamma times the MARL policy's value of the next state (``worst_case: return``).
"""

from __future__ import annotations

import csv
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from sim_node.floor import state_features
from sim_node.scenario import Scenario

from chute_mapper.mapping.allocation import best_values
from chute_mapper.learning.qnet import BanditNet, NetShape, SharedQNet
from chute_mapper.learning.training.config import TrainConfig
from chute_mapper.learning.training.controller import VDNController
from chute_mapper.learning.training.loop import net_shape, reward_scale

CB_SEED_TAG = 130363
EVAL_SEED_TAG = 7817
CB_CURVE_FIELDS = ("episode", "env_steps", "updates", "wall_s", "epsilon_cb", "loss", "abs_error_pct")


class MarlValue:
    """V(s') = max over feasible joint actions of the MARL policy's joint Q (the eq. (17) target's tail)."""

    def __init__(self, net: SharedQNet):
        self.net = net

    @torch.no_grad()
    def __call__(self, features: np.ndarray, budgets: np.ndarray) -> np.ndarray:
        q = self.net(torch.from_numpy(np.ascontiguousarray(features, dtype=np.float32))).numpy()
        return best_values(q, np.asarray(budgets), dtype=np.float32)


@dataclass
class CBResult:
    net: BanditNet
    shape: NetShape
    curves: list[dict] = field(default_factory=list)
    wall_s: float = 0.0
    env_steps: int = 0


def train_cb(
    scenario: Scenario,
    cfg: TrainConfig,
    marl_net: SharedQNet,
    seed: int,
    curves_csv: Path | None = None,
    progress: bool = True,
    label: str = "cb",
) -> CBResult:
    torch.manual_seed(seed)
    torch.set_num_threads(cfg.torch_threads)
    ccfg = cfg.cb
    rng = np.random.default_rng([seed, 11])
    floor = scenario.floor()
    fcfg = scenario.config.floor
    G = len(scenario.groups)
    shape = net_shape(scenario, cfg, tuple(cfg.cb.hidden))
    net = BanditNet(shape, G)
    opt = torch.optim.Adam(net.parameters(), lr=ccfg.lr)
    controller = VDNController(marl_net.eval(), fcfg, cfg.exploration, seed=[seed, 12])
    value = MarlValue(marl_net) if cfg.worst_case == "return" else None
    scale = reward_scale(scenario)
    cap = ccfg.buffer_size
    S = np.zeros((cap, shape.n_agents, shape.n_features), np.float32)
    Aa = np.zeros((cap, shape.n_agents), np.int64)
    Gg = np.zeros(cap, np.int64)
    Y = np.zeros(cap, np.float32)
    size = pos = 0
    total = ccfg.episodes * fcfg.n_steps
    result = CBResult(net, shape)
    fh = writer = None
    if curves_csv is not None:
        curves_csv.parent.mkdir(parents=True, exist_ok=True)
        fh = open(curves_csv, "w", newline="")
        writer = csv.DictWriter(fh, fieldnames=CB_CURVE_FIELDS)
        writer.writeheader()
    t0 = time.perf_counter()
    updates = 0
    try:
        for ep in tqdm(range(ccfg.episodes), desc=label, disable=not progress, leave=False, dynamic_ncols=True):
            obs = floor.reset([seed, CB_SEED_TAG, ep], int(rng.integers(G)))
            losses, errors = [], []
            while not floor.done:
                feats = obs.features()
                frac = min(1.0, result.env_steps / max(1, total))
                a_eps = ccfg.action_eps_start - (ccfg.action_eps_start - min(cfg.eps_end, ccfg.action_eps_start)) * frac
                a = controller.act(obs, a_eps) if a_eps > 0 else controller.greedy(obs)
                eps = ccfg.eps_start - (ccfg.eps_start - ccfg.eps_end) * frac
                with torch.no_grad():
                    pred = net(torch.from_numpy(feats)[None], torch.from_numpy(a)[None])[0].numpy()
                g = int(rng.integers(G)) if rng.random() < eps else int(np.argmin(pred))
                out = floor.step(a, group=g)
                y = float(out.rewards.sum()) * scale
                obs = floor.observe()
                if value is not None and not floor.done:
                    y += cfg.gamma * float(value(obs.features()[None], np.array([obs.budget]))[0])
                errors.append(abs(pred[g] - y))
                S[pos], Aa[pos], Gg[pos], Y[pos] = feats, a, g, y
                pos = (pos + 1) % cap
                size = min(size + 1, cap)
                result.env_steps += 1
                if size >= ccfg.batch_size and result.env_steps % ccfg.train_every == 0:
                    idx = rng.integers(0, size, ccfg.batch_size)
                    p = net(torch.from_numpy(S[idx]), torch.from_numpy(Aa[idx]))
                    p = p.gather(1, torch.from_numpy(Gg[idx])[:, None]).squeeze(1)
                    loss = nn.functional.mse_loss(p, torch.from_numpy(Y[idx]))
                    opt.zero_grad()
                    loss.backward()
                    nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
                    opt.step()
                    updates += 1
                    losses.append(float(loss.item()))
            row = {
                "episode": ep + 1,
                "env_steps": result.env_steps,
                "updates": updates,
                "wall_s": round(time.perf_counter() - t0, 3),
                "epsilon_cb": round(eps, 4),
                "loss": round(float(np.mean(losses)), 8) if losses else "",
                "abs_error_pct": round(100 * float(np.mean(errors)), 5),  # of an average step's packages
            }
            result.curves.append(row)
            if writer is not None:
                writer.writerow(row)
                fh.flush()
    finally:
        if fh is not None:
            fh.close()
    result.wall_s = time.perf_counter() - t0
    net.eval()
    return result


@dataclass
class CBEvaluation:
    """Q_CB against the truth, on test days: every step, every group (via the batched step)."""

    abs_error_pct: float  # mean |predicted - true| over steps and groups, in % of an average step's packages
    max_abs_error_pct: float  # mean over steps of the worst group's error
    argmin_hit_rate: float  # share of steps where argmin Q_CB is the true worst group
    regret_pct: float  # mean (true value of predicted worst - true worst value), in % of a step's packages
    random_regret_pct: float  # the same for a uniformly random group (what DRMARL random picks)
    by_hour: list[dict]  # the same per hour of the day (Fig. 9: accuracy over the day)
    steps: int

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@torch.no_grad()
def evaluate_cb(scenario: Scenario, cfg: TrainConfig, cb: BanditNet, policy_net: SharedQNet, days: int, seed: int,
                value_net: SharedQNet | None = None) -> CBEvaluation:
    """Q_CB on the greedy trajectories of ``policy_net``; with worst_case 'return' the truth's bootstrap is
    ``value_net`` (default ``policy_net``): pass the MARL policy Q_CB was trained with to judge it on another
    policy's states against the same target."""
    floor = scenario.floor()
    fcfg = scenario.config.floor
    G = len(scenario.groups)
    controller = VDNController(policy_net.eval(), fcfg)
    value = MarlValue(policy_net if value_net is None else value_net) if cfg.worst_case == "return" else None
    scale = reward_scale(scenario)
    rng = np.random.default_rng([seed, EVAL_SEED_TAG])
    rows = []
    for d in range(days):
        obs = floor.reset([seed, EVAL_SEED_TAG, d], int(rng.integers(G)))
        while not floor.done:
            feats = obs.features()
            a = controller.greedy(obs)
            pred = cb(torch.from_numpy(feats)[None], torch.from_numpy(a)[None])[0].double().numpy()
            batched = floor.step_all_groups(a)
            true = batched.outcome.rewards.sum(axis=1) * scale
            if value is not None and batched.state.step < fcfg.n_steps:
                feats2 = state_features(floor.dyn, batched.state)
                true = true + cfg.gamma * value(feats2, fcfg.n_chutes - batched.state.chutes.sum(axis=1))
            hour = int(obs.step * fcfg.step_minutes // 60)
            rows.append((hour, np.abs(pred - true), true, int(np.argmin(pred)), int(np.argmin(true))))
            floor.step(a)
            obs = floor.observe()
    err = np.stack([r[1] for r in rows])
    true = np.stack([r[2] for r in rows])
    pick = np.array([r[3] for r in rows])
    worst = np.array([r[4] for r in rows])
    idx = np.arange(len(rows))
    regret = true[idx, pick] - true[idx, worst]
    random_regret = true.mean(axis=1) - true[idx, worst]
    hours = np.array([r[0] for r in rows])
    by_hour = []
    for h in sorted(set(hours.tolist())):
        m = hours == h
        by_hour.append({
            "hour": h,
            "abs_error_pct": 100 * float(err[m].mean()),
            "max_abs_error_pct": 100 * float(err[m].max(axis=1).mean()),
            "argmin_hit_rate": float((pick[m] == worst[m]).mean()),
        })
    return CBEvaluation(
        abs_error_pct=100 * float(err.mean()),
        max_abs_error_pct=100 * float(err.max(axis=1).mean()),
        argmin_hit_rate=float((pick == worst).mean()),
        regret_pct=100 * float(regret.mean()),
        random_regret_pct=100 * float(random_regret.mean()),
        by_hour=by_hour,
        steps=len(rows),
    )
