"""Algorithm 1: train the contextual-bandit predictor Q_CB(s, a, g) of each group's value, and measure it.

Contexts (s, a) come from a trained MARL policy acting greedily; at each step a group g' is chosen
(uniformly with probability epsilon_CB, else argmin Q_CB) and the step is executed under it; only g''s
output is regressed on what was observed (bandit feedback, eq. (16)). The regression target is the
scaled team reward (``worst_case: reward``), or, for the large-scale approximation eq. (17), the reward
plus gamma times the MARL policy's value of the next state (``worst_case: return``).

``cb.feedback: full`` departs from Algorithm 1: the step is advanced under every group at once (the batched
step exhaustive DRMARL uses) and every output is regressed on its own group's target; the day still goes on
under g'. It costs one batched step per context instead of one step, during Q_CB's training only; DRMARL's
training is then as cheap as with bandit feedback.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from chute_mapper.learning.observation import Observation, training_observation
from chute_mapper.learning.qnet import BanditNet, NetShape, SharedQNet, bandit_values
from chute_mapper.learning.training.config import TrainConfig
from chute_mapper.learning.training.controller import VDNController
from chute_mapper.learning.training.curves import CurveLog
from chute_mapper.learning.training.groups import group_targets
from chute_mapper.learning.training.learner import state_values
from chute_mapper.learning.training.loop import linear_schedule, net_shape, reward_scale
from chute_mapper.learning.training.replay import ReplayBuffer
from sim_node.floor import BatchedStep, Floor, FloorObservation, StepOutcome
from sim_node.scenario import Scenario

CB_SEED_TAG = 130363
EVAL_SEED_TAG = 7817
CB_CURVE_FIELDS = ("episode", "env_steps", "updates", "wall_s", "epsilon_cb", "loss", "abs_error_pct")


class Context(NamedTuple):
    """One bandit observation: context (s, a), the group g' it ran under, the observed target y."""

    s: np.ndarray  # (N, F) features, or (B, N, F) in a sample
    a: np.ndarray  # (N,) joint action
    g: int | np.ndarray  # group (0-based)
    y: float | np.ndarray  # scaled team reward (+ gamma V(s') for worst_case: return)


def context_buffer(capacity: int, shape: NetShape, rng: np.random.Generator,
                   n_groups: int | None = None) -> ReplayBuffer[Context]:
    """Q_CB's buffer; it samples with the trainer's own generator (the one that also draws the groups).
    ``n_groups``: each context holds every group's target (full feedback), not only g''s."""
    N, F = shape.n_agents, shape.n_features
    y_shape = () if n_groups is None else (n_groups,)
    fields = {"s": ((N, F), np.float32), "a": ((N,), np.int64), "g": ((), np.int64), "y": (y_shape, np.float32)}
    return ReplayBuffer(Context, capacity, fields, rng)


def marl_value(net: SharedQNet):
    """V(s') = max over feasible joint actions of the MARL policy's joint Q (the eq. (17) target's tail)."""
    return partial(state_values, net)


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
    G = len(scenario.groups)
    shape = net_shape(scenario, cfg, tuple(cfg.cb.hidden))
    net = BanditNet(shape, G)
    opt = torch.optim.Adam(net.parameters(), lr=ccfg.lr)
    observation = training_observation(cfg.observation, scenario.name)
    controller = VDNController(marl_net.eval(), scenario.config.floor, cfg.exploration, seed=[seed, 12],
                               observation=observation)
    value = marl_value(marl_net) if cfg.worst_case == "return" else None
    scale = reward_scale(scenario)
    full = ccfg.feedback == "full"
    buffer = context_buffer(ccfg.buffer_size, shape, rng, G if full else None)
    total = ccfg.episodes * scenario.config.floor.n_steps
    action_eps_end = min(cfg.eps_end, ccfg.action_eps_start)
    result = CBResult(net, shape)
    t0 = time.perf_counter()
    updates = 0
    with CurveLog(curves_csv, CB_CURVE_FIELDS) as log:
        for ep in tqdm(range(ccfg.episodes), desc=label, disable=not progress, leave=False, dynamic_ncols=True):
            obs = floor.reset([seed, CB_SEED_TAG, ep], int(rng.integers(G)))
            losses, errors = [], []
            while not floor.done:
                feats = controller.features(obs)
                frac = min(1.0, result.env_steps / max(1, total))  # both schedules run over the whole training
                a_eps = linear_schedule(ccfg.action_eps_start, action_eps_end, 1.0, frac)
                a = controller.act(obs, a_eps, feats) if a_eps > 0 else controller.greedy(obs, feats)
                eps = linear_schedule(ccfg.eps_start, ccfg.eps_end, 1.0, frac)
                pred = bandit_values(net, feats, a, dtype=np.float32)
                g = int(rng.integers(G)) if rng.random() < eps else int(np.argmin(pred))
                _, y = feedback_step(floor, a, g, full, scale, cfg.gamma, value, controller.observation)
                obs = floor.observe()
                errors.append(abs(pred[g] - (y[g] if full else y)))
                buffer.add(Context(feats, a, g, y))
                result.env_steps += 1
                if len(buffer) >= ccfg.batch_size and result.env_steps % ccfg.train_every == 0:
                    losses.append(fit_step(net, opt, buffer.sample(ccfg.batch_size), cfg.grad_clip))
                    updates += 1
            log.write({
                "episode": ep + 1,
                "env_steps": result.env_steps,
                "updates": updates,
                "wall_s": round(time.perf_counter() - t0, 3),
                "epsilon_cb": round(eps, 4),
                "loss": round(float(np.mean(losses)), 8) if losses else "",
                "abs_error_pct": round(100 * float(np.mean(errors)), 5),  # of an average step's packages
            })
    result.curves = log.rows
    result.wall_s = time.perf_counter() - t0
    net.eval()
    return result


def feedback_step(floor: Floor, a: np.ndarray, g: int, full: bool, scale: float, gamma: float,
                  value: Callable | None, observation: Observation) -> tuple[StepOutcome, float | np.ndarray]:
    """Run one step under group ``g``; return its outcome and what Q_CB observes: the scaled team reward (plus
    gamma V(s') for worst_case 'return'), for ``g`` only (bandit) or for every group (full, the truth
    ``judged_steps`` gives). Either way the day goes on as ``floor.step(a, group=g)``."""
    if full:
        batched = floor.step_all_groups(a)
        y = group_targets(floor, batched, scale, gamma, value, observation)
        return floor.commit(batched, g), y
    out = floor.step(a, group=g)
    y = float(out.rewards.sum()) * scale
    if value is not None and not floor.done:
        nxt = floor.observe()
        y += gamma * float(value(observation.features(nxt)[None], np.array([nxt.budget]))[0])
    return out, y


def fit_step(net: BanditNet, opt: torch.optim.Optimizer, batch: Context, grad_clip: float) -> float:
    """One regression step of eq. (16): only the output of the group each context ran under is fitted; with full
    feedback (a target per group) every output."""
    p = net(torch.from_numpy(batch.s), torch.from_numpy(batch.a))
    if batch.y.ndim == 1:
        p = p.gather(1, torch.from_numpy(batch.g)[:, None]).squeeze(1)
    loss = nn.functional.mse_loss(p, torch.from_numpy(batch.y))
    opt.zero_grad()
    loss.backward()
    nn.utils.clip_grad_norm_(net.parameters(), grad_clip)
    opt.step()
    return float(loss.item())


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


@dataclass(frozen=True)
class JudgedStep:
    """One step of the greedy days Q_CB is judged on: the state, the action, that (state, action) advanced under
    every group, their targets (the truth whose argmin is the worst group) and the scoring of any batched step."""

    floor: Floor
    obs: FloorObservation
    features: np.ndarray
    actions: np.ndarray
    batched: BatchedStep
    truth: np.ndarray  # (G,)
    score: Callable[[BatchedStep], np.ndarray]


@torch.no_grad()
def judged_steps(scenario: Scenario, cfg: TrainConfig, policy_net: SharedQNet, days: int, seed: int,
                 value_net: SharedQNet | None = None) -> Iterator[JudgedStep]:
    """``policy_net``'s greedy days from ``seed``, step by step; after the caller is done with a step the day goes
    on under its own group. With worst_case 'return' the truth's bootstrap is ``value_net`` (default
    ``policy_net``)."""
    floor = scenario.floor()
    G = len(scenario.groups)
    controller = VDNController(policy_net.eval(), scenario.config.floor,
                               observation=training_observation(cfg.observation, scenario.name))
    value = marl_value(policy_net if value_net is None else value_net) if cfg.worst_case == "return" else None
    scale = reward_scale(scenario)

    def score(batched: BatchedStep) -> np.ndarray:
        return group_targets(floor, batched, scale, cfg.gamma, value, controller.observation)

    rng = np.random.default_rng([seed, EVAL_SEED_TAG])
    for d in range(days):
        obs = floor.reset([seed, EVAL_SEED_TAG, d], int(rng.integers(G)))
        while not floor.done:
            feats = controller.features(obs)
            a = controller.greedy(obs, feats)
            batched = floor.step_all_groups(a)
            yield JudgedStep(floor, obs, feats, a, batched, score(batched), score)
            floor.commit(batched, floor.group)  # the day goes on under its own group (copy g is group g)
            obs = floor.observe()


@torch.no_grad()
def evaluate_cb(scenario: Scenario, cfg: TrainConfig, cb: BanditNet, policy_net: SharedQNet, days: int, seed: int,
                value_net: SharedQNet | None = None) -> CBEvaluation:
    """Q_CB on the greedy trajectories of ``policy_net``; with worst_case 'return' the truth's bootstrap is
    ``value_net`` (default ``policy_net``): pass the MARL policy Q_CB was trained with to judge it on another
    policy's states against the same target."""
    step_minutes = scenario.config.floor.step_minutes
    rows = []
    for st in judged_steps(scenario, cfg, policy_net, days, seed, value_net):
        pred = bandit_values(cb, st.features, st.actions)
        hour = int(st.obs.step * step_minutes // 60)
        rows.append((hour, np.abs(pred - st.truth), st.truth, int(np.argmin(pred)), int(np.argmin(st.truth))))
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
