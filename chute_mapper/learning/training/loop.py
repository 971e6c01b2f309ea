"""The training loop for the shared Q' network (CleanRL-style: one readable function).

Used by MARL, group-specific MARL and every DRMARL variant; they differ only in the GroupSelector that
decides which induction group each step runs under.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from tqdm import tqdm

from chute_mapper.learning.learned_policy import VDNPolicy
from chute_mapper.learning.observation import OBSERVATIONS, Observation, training_observation
from chute_mapper.learning.qnet import NetShape, SharedQNet
from chute_mapper.learning.training.config import TrainConfig
from chute_mapper.learning.training.controller import VDNController
from chute_mapper.learning.training.curves import CurveLog
from chute_mapper.learning.training.groups import GroupSelector
from chute_mapper.learning.training.learner import VDNLearner
from chute_mapper.learning.training.replay import Transition, transition_buffer
from chute_mapper.learning.training.resume import RunState, load_checkpoint, save_checkpoint
from chute_mapper.mapping.baselines import make_baseline
from chute_mapper.mapping.evaluation import evaluate, summarise
from sim_node.floor import DayMetrics, Floor
from sim_node.scenario import Scenario
from sim_node.seeds import VALIDATION_SEED

TRAIN_SEED_TAG = 104729  # training days are [seed, TAG, episode]: never the same as a test day [seed, day]
WARM_SEED_TAG = 224737  # the tuned reactive rule's warm-start days [seed, TAG, day]

CURVE_FIELDS = (
    "episode", "env_steps", "simulated_steps", "updates", "wall_s", "epsilon", "group", "train_return",
    "train_recirculation_rate", "train_throughput", "loss", "eval_mean_recirculation_rate",
    "eval_worst_recirculation_rate", "group_hit_rate",
)


def reward_scale(scenario: Scenario) -> float:
    """Rewards are divided by the packages of an average step, so a step's team reward is O(1)."""
    ind, floor = scenario.config.induction, scenario.config.floor
    per_step = ind.volume if ind.volume_mode == "per_step" else ind.volume / floor.n_steps
    return 1.0 / per_step


def linear_schedule(start: float, end: float, duration: float, t: float) -> float:
    """From ``start`` at t = 0 to ``end`` at t = ``duration``, then ``end`` (CleanRL's ``linear_schedule``).

    ``t`` and ``duration`` are in one unit: environment steps, or (duration 1) a share of the run.
    """
    return max(end, start - (start - end) * t / duration)


def net_shape(scenario: Scenario, cfg: TrainConfig, hidden: tuple[int, ...] | None = None) -> NetShape:
    """The floor fixes agents, features and actions; ``hidden`` defaults to the Q' network's layers."""
    f = scenario.config.floor
    layers = tuple(cfg.hidden if hidden is None else hidden)
    n_features = len(OBSERVATIONS[cfg.observation])
    return NetShape(f.n_destinations, n_features, f.action_max + 1, cfg.embed_dim, layers)


@dataclass
class TrainResult:
    net: SharedQNet
    shape: NetShape
    curves: list[dict] = field(default_factory=list)
    wall_s: float = 0.0
    env_steps: int = 0
    simulated_steps: int = 0
    updates: int = 0
    selected_episode: int | None = None
    warm_start_validation: dict | None = None  # the validation columns of the warm start's imitation (episode 0)


def train_vdn(
    scenario: Scenario,
    cfg: TrainConfig,
    selector: GroupSelector,
    seed: int,
    eval_groups: list[int] | None = None,
    curves_csv: Path | None = None,
    label: str = "train",
    progress: bool = True,
    seed_transitions: Sequence[Transition] | None = None,
    run_dir: Path | None = None,
) -> TrainResult:
    """Train the shared Q' under ``selector``'s groups.

    ``cfg.n_envs`` days run in lockstep (one forward for all their agents, one batched integer program); the
    updates still follow ``cfg.train_every`` environment steps, counted over all days. With a warm start, the
    tuned reactive rule's days fill the buffer first and Q' imitates them (TD + large-margin loss) before
    episode 1. Every ``cfg.eval_every`` episodes (and after the warm start) the greedy policy is run on
    ``cfg.eval_days`` validation days of each of ``eval_groups`` (days never used for training or testing);
    with ``cfg.select`` = ``mean`` or ``worst`` the returned network is the checkpoint with the best mean or
    worst-group recirculation rate there (MARL selects on the mean over its training groups, DRMARL on the
    worst group of the ambiguity set); ``final`` keeps the last one. With ``run_dir``, the whole training
    state is saved there every ``cfg.checkpoint_every`` episodes (at the end of a lockstep round), and a run
    that finds one continues from it (resume.py): the result is the same as if it had not stopped.
    """
    torch.manual_seed(seed)
    torch.set_num_threads(cfg.torch_threads)
    parts = _parts(scenario, cfg, selector, seed, eval_groups)
    learner, checkpoints = parts["learner"], parts["best"]
    identity = {"seed": seed, "config": cfg.to_dict(), "selector": selector.name, "label": label}
    state = load_checkpoint(run_dir, identity, parts) if run_dir is not None else None
    result = TrainResult(parts["net"], parts["shape"])
    if state is None:
        state = RunState(0, 0, 0, 0.0, [])
        for tr in seed_transitions or ():
            parts["buffer"].add(tr)  # recorded days (offline training from bags) fill the buffer before any episode
        state.wall_s = warm_start(parts, scenario, cfg, seed, eval_groups or list(range(len(scenario.groups))))
    result.env_steps, result.simulated_steps = state.env_steps, state.simulated_steps
    t0 = time.perf_counter() - state.wall_s
    bar = tqdm(total=cfg.episodes, desc=label, disable=not progress, leave=False, dynamic_ncols=True,
               initial=state.episode)
    with CurveLog(curves_csv, CURVE_FIELDS, state.rows) as log:
        ep = state.episode
        while ep < cfg.episodes:
            K = min(cfg.n_envs, cfg.episodes - ep)
            rows = _run_days(parts, scenario, cfg, seed, ep, K, result, t0)
            if any(checkpoints.due(e) for e in range(ep, ep + K)):
                t0 += checkpoints.evaluate(parts["net"], ep + K - 1, rows[-1])  # evaluation is not training time
                rows[-1]["wall_s"] = round(time.perf_counter() - t0, 3)
            for row in rows:
                log.write(row)
            ep += K
            every = cfg.checkpoint_every
            if run_dir is not None and every and ep // every > (ep - K) // every:
                state = RunState(ep, result.env_steps, result.simulated_steps, time.perf_counter() - t0, log.rows)
                save_checkpoint(run_dir, identity, state, parts)
            bar.update(K)
            bar.set_postfix(ret=f"{rows[-1]['train_return']:.2f}",
                            recirc=f"{100 * rows[-1]['train_recirculation_rate']:.1f}%")
    bar.close()
    result.curves = log.rows
    result.wall_s = time.perf_counter() - t0
    result.updates = learner.updates
    result.selected_episode = checkpoints.restore_best(parts["net"])
    result.warm_start_validation = dict(checkpoints.warm_row) or None
    parts["net"].eval()
    return result


def _run_days(parts: dict, scenario: Scenario, cfg: TrainConfig, seed: int, ep: int, K: int, result: TrainResult,
              t0: float) -> list[dict]:
    """Episodes ep .. ep+K-1 in lockstep; their curve rows. A batch of one is the plain episode loop."""
    floors, controller, selector, learner, buffer = (parts[k] for k in ("floors", "controller", "selector",
                                                                        "learner", "buffer"))
    obs_set, scale, fcfg = controller.observation, reward_scale(scenario), scenario.config.floor
    decay_steps = max(1, int(cfg.eps_fraction * (cfg.episodes * fcfg.n_steps)))
    groups = [selector.episode_group(parts["rng"], len(scenario.groups)) for _ in range(K)]
    obs = [floors[k].reset([seed, TRAIN_SEED_TAG, ep + k], groups[k]) for k in range(K)]
    feats = obs_set.batch(obs)
    returns, losses = np.zeros(K), []
    eps = cfg.eps_start
    while not floors[0].done:
        eps = linear_schedule(cfg.eps_start, cfg.eps_end, decay_steps, result.env_steps)
        actions = controller.act_batch(obs, feats, eps)
        for k in range(K):
            step = selector.step(floors[k], feats[k], actions[k])
            r = step.outcome.rewards * scale
            obs[k] = floors[k].observe()
            feats2 = obs_set.features(obs[k])
            kept = np.where(step.outcome.released, 0, actions[k])
            buffer.add(Transition(feats[k], actions[k], r, feats2, obs[k].budget, floors[k].done, step.group, kept))
            feats[k] = feats2
            returns[k] += float(r.sum())
            result.env_steps += 1
            result.simulated_steps += step.simulated_steps
            if result.env_steps > cfg.learning_starts and result.env_steps % cfg.train_every == 0:
                dqfd = cfg.imitation_weight_rl and len(parts["demos"])
                demos = parts["demos"].sample(cfg.batch_size) if dqfd else None
                losses.append(learner.update(buffer.sample(cfg.batch_size), demos=demos,
                                             demo_weight=cfg.imitation_weight_rl))
    wall = time.perf_counter() - t0
    days = [floors[k].metrics() for k in range(K)]
    rows = [curve_row(ep + k, result, learner.updates, wall, eps, groups[k], float(returns[k]), days[k], losses)
            for k in range(K)]
    for k in range(K):  # group DRO over days weighs the groups by how their days went
        selector.episode_done(groups[k], days[k].recirculation_rate)
    hit = selector.round_hit_rate()  # online Q_CB measures it (online_cb.py); the others give None
    if hit is not None:  # Q_CB's argmin against the truth on this round's probed steps
        for row in rows:
            row["group_hit_rate"] = round(hit, 4)
    return rows


def warm_start(parts: dict, scenario: Scenario, cfg: TrainConfig, seed: int, groups: list[int]) -> float:
    """Issue 10's "start from the heuristic": ``cfg.warm_start_days`` days of ``cfg.demonstrator`` (training
    seeds of their own, cycling through ``groups``) go into the buffer, then ``cfg.warm_start_updates`` gradient
    steps on them with the imitation loss; the checkpoint after it is a candidate for selection. Seconds taken."""
    if not cfg.warm_start_days:
        return 0.0
    t0 = time.perf_counter()
    for tr in demonstrations(scenario, cfg, seed, groups, parts["controller"].observation, parts["floors"][0]):
        parts["buffer"].add(tr)
        parts["demos"].add(tr)
    for _ in range(cfg.warm_start_updates):
        parts["learner"].update(parts["buffer"].sample(cfg.batch_size), imitation=cfg.imitation_weight)
    eval_s = parts["best"].evaluate(parts["net"], -1, parts["best"].warm_row) if parts["best"].eval_groups else 0.0
    return time.perf_counter() - t0 - eval_s


def demonstrations(scenario: Scenario, cfg: TrainConfig, seed: int, groups: list[int], obs_set: Observation,
                   floor: Floor | None = None):
    """The warm start's transitions: ``cfg.warm_start_days`` days of ``cfg.demonstrator`` (seeds
    ``[seed, WARM_SEED_TAG, d]``, groups in turn), in the network's features, rewards scaled as in training."""
    fcfg, scale = scenario.config.floor, reward_scale(scenario)
    rule = make_baseline(cfg.demonstrator, fcfg, scenario=scenario.name)
    floor = floor or scenario.floor()
    for d in range(cfg.warm_start_days):
        obs = floor.reset([seed, WARM_SEED_TAG, d], groups[d % len(groups)])
        feats = obs_set.features(obs)
        while not floor.done:
            a = rule.act(obs)
            out = floor.step(a)
            obs = floor.observe()
            feats2 = obs_set.features(obs)
            kept = np.where(out.released, 0, a)
            yield Transition(feats, a, out.rewards * scale, feats2, obs.budget, floor.done, floor.group, kept)
            feats = feats2


def _parts(scenario: Scenario, cfg: TrainConfig, selector: GroupSelector, seed: int,
           eval_groups: list[int] | None) -> dict:
    """The moving parts of a training run, each with its own seeded generator (what a checkpoint saves)."""
    floors = [scenario.floor() for _ in range(cfg.n_envs)]
    shape = net_shape(scenario, cfg)
    net = SharedQNet(shape)
    learner = VDNLearner(net, cfg)
    observation = training_observation(cfg.observation, scenario.name)
    selector.bind(observation, learner.target_values)
    controller = VDNController(net, scenario.config.floor, cfg.exploration, seed=[seed, 2], observation=observation)
    return {
        "floors": floors, "shape": shape, "net": net, "learner": learner, "selector": selector,
        "rng": np.random.default_rng([seed, 1]),
        "controller": controller,
        "buffer": transition_buffer(cfg.buffer_size, shape.n_agents, shape.n_features, seed=[seed, 3]),
        "demos": transition_buffer(max(1, cfg.warm_start_days * scenario.config.floor.n_steps), shape.n_agents,
                                   shape.n_features, seed=[seed, 4]),
        "best": Checkpoints(scenario, cfg, floors[0], eval_groups, observation, selector.companion()),
    }


def curve_row(ep: int, result: TrainResult, updates: int, wall_s: float, eps: float, group: int, ep_return: float,
              m: DayMetrics, losses: list[float]) -> dict:
    """One episode's row of ``curves.csv`` (the validation columns are filled at checkpoints)."""
    return {
        "episode": ep + 1,
        "env_steps": result.env_steps,
        "simulated_steps": result.simulated_steps,
        "updates": updates,
        "wall_s": round(wall_s, 3),
        "epsilon": round(eps, 4),
        "group": group + 1,
        "train_return": round(ep_return, 5),
        "train_recirculation_rate": round(m.recirculation_rate, 6),
        "train_throughput": m.throughput,
        "loss": round(float(np.mean(losses)), 6) if losses else "",
        "eval_mean_recirculation_rate": "",
        "eval_worst_recirculation_rate": "",
        "group_hit_rate": "",
    }


def selection_score(summary: dict, select: str, break_ties: bool) -> tuple[float, float]:
    """What checkpoint selection minimises (the first checkpoint wins among equals): the validation worst group
    (select: worst) or mean, then, with ``break_ties``, the other of the two."""
    first, other = (summary["worst"], summary["mean"]) if select == "worst" else (summary["mean"], summary["worst"])
    return first, other if break_ties else 0.0


class Checkpoints:
    """Checkpoint selection on validation days: runs the greedy policy every ``cfg.eval_every`` episodes (and
    after the last) and keeps the state with the best score under ``cfg.select``, and with it the state of the
    selector's ``companion`` network at that moment (online Q_CB: the predictor that guided that policy)."""

    def __init__(self, scenario: Scenario, cfg: TrainConfig, floor: Floor, eval_groups: list[int] | None,
                 observation: Observation, companion: torch.nn.Module | None = None):
        self.scenario = scenario
        self.companion = companion
        self.companion_state: dict | None = None
        self.observation = observation
        self.cfg = cfg
        self.floor = floor
        self.eval_groups = eval_groups
        self.every = cfg.eval_every if eval_groups else 0
        self.best_score, self.best_state, self.best_episode = (np.inf, np.inf), None, None
        self.warm_row: dict = {}  # the validation of the warm start's imitation (episode 0), when there is one

    def due(self, ep: int) -> bool:
        return bool(self.eval_groups and self.every and ((ep + 1) % self.every == 0 or ep + 1 == self.cfg.episodes))

    def evaluate(self, net: SharedQNet, ep: int, row: dict) -> float:
        """Fill ``row``'s validation columns, keep ``net``'s state if it is the best so far; the seconds taken."""
        eval_t = time.perf_counter()
        sc = self.scenario
        policy = VDNPolicy(net, sc.config.floor, observation=self.observation)
        res = evaluate(self.floor, policy, self.eval_groups, self.cfg.eval_days, [VALIDATION_SEED], sc.groups.labels)
        s = summarise(res)
        row["eval_mean_recirculation_rate"] = round(s["mean"], 6)
        row["eval_worst_recirculation_rate"] = round(s["worst"], 6)
        score = selection_score(s, self.cfg.select, self.cfg.break_ties)
        if self.cfg.select in ("mean", "worst") and score < self.best_score:
            self.best_score, self.best_state, self.best_episode = score, copy.deepcopy(net.state_dict()), ep + 1
            if self.companion is not None:
                self.companion_state = copy.deepcopy(self.companion.state_dict())
        net.train()
        return time.perf_counter() - eval_t

    def restore_best(self, net: SharedQNet) -> int:
        """Load the best checkpoint into ``net`` (if one was kept), and its companion's state into the companion;
        the episode of the state ``net`` now has."""
        if self.best_state is None:
            return self.cfg.episodes
        net.load_state_dict(self.best_state)
        if self.companion is not None and self.companion_state is not None:
            self.companion.load_state_dict(self.companion_state)
        return self.best_episode
