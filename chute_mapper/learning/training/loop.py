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
from chute_mapper.learning.qnet import NetShape, SharedQNet
from chute_mapper.learning.training.config import TrainConfig
from chute_mapper.learning.training.controller import VDNController
from chute_mapper.learning.training.curves import CurveLog
from chute_mapper.learning.training.groups import ExhaustiveGroups, GroupSelector
from chute_mapper.learning.training.learner import VDNLearner
from chute_mapper.learning.training.replay import Transition, transition_buffer
from chute_mapper.learning.training.resume import RunState, load_checkpoint, save_checkpoint
from chute_mapper.mapping.evaluation import evaluate, summarise
from sim_node.floor import FEATURE_NAMES, DayMetrics, Floor
from sim_node.scenario import Scenario
from sim_node.seeds import VALIDATION_SEED

TRAIN_SEED_TAG = 104729  # training days are [seed, TAG, episode]: never the same as a test day [seed, day]

CURVE_FIELDS = (
    "episode", "env_steps", "simulated_steps", "updates", "wall_s", "epsilon", "group", "train_return",
    "train_recirculation_rate", "train_throughput", "loss", "eval_mean_recirculation_rate",
    "eval_worst_recirculation_rate",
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
    return NetShape(f.n_destinations, len(FEATURE_NAMES), f.action_max + 1, cfg.embed_dim, layers)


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

    Every ``cfg.eval_every`` episodes the greedy policy is run on one validation day of each of
    ``eval_groups`` (days never used for training or testing); with ``cfg.select`` = ``mean`` or ``worst``
    the returned network is the checkpoint with the best mean or worst-group recirculation rate there
    (each method selects on its own objective: MARL on the mean over its training groups, DRMARL on the
    worst group of the ambiguity set); ``final`` keeps the last one. With ``run_dir``, the whole training
    state is saved there every ``cfg.checkpoint_every`` episodes, and a run that finds one continues from it
    (resume.py): the result is the same as if it had not stopped.
    """
    torch.manual_seed(seed)
    torch.set_num_threads(cfg.torch_threads)
    parts = _parts(scenario, cfg, selector, seed, eval_groups)
    net, learner, buffer, controller, rng = (parts[k] for k in ("net", "learner", "buffer", "controller", "rng"))
    floor, fcfg, checkpoints = parts["floor"], scenario.config.floor, parts["best"]
    identity = {"seed": seed, "config": cfg.to_dict(), "selector": selector.name, "label": label}
    state = load_checkpoint(run_dir, identity, parts) if run_dir is not None else None
    if state is None:
        state = RunState(0, 0, 0, 0.0, [])
        for tr in seed_transitions or ():
            buffer.add(tr)  # recorded days (offline training from bags) fill the buffer before any episode
    scale = reward_scale(scenario)
    decay_steps = max(1, int(cfg.eps_fraction * (cfg.episodes * fcfg.n_steps)))
    result = TrainResult(net, parts["shape"], env_steps=state.env_steps, simulated_steps=state.simulated_steps)
    t0 = time.perf_counter() - state.wall_s
    bar = tqdm(range(state.episode, cfg.episodes), desc=label, disable=not progress, leave=False,
               dynamic_ncols=True, initial=state.episode, total=cfg.episodes)
    with CurveLog(curves_csv, CURVE_FIELDS, state.rows) as log:
        for ep in bar:
            group = selector.episode_group(rng, len(scenario.groups))
            obs = floor.reset([seed, TRAIN_SEED_TAG, ep], group)
            feats = obs.features()
            ep_return, losses = 0.0, []
            while not floor.done:
                eps = linear_schedule(cfg.eps_start, cfg.eps_end, decay_steps, result.env_steps)
                a = controller.act(obs, eps)
                step = selector.step(floor, feats, a)
                r = step.outcome.rewards * scale
                obs2 = floor.observe()
                feats2 = obs2.features()
                kept = np.where(step.outcome.released, 0, a)
                buffer.add(Transition(feats, a, r, feats2, obs2.budget, floor.done, step.group, kept))
                ep_return += float(r.sum())
                result.env_steps += 1
                result.simulated_steps += step.simulated_steps
                if result.env_steps > cfg.learning_starts and result.env_steps % cfg.train_every == 0:
                    losses.append(learner.update(buffer.sample(cfg.batch_size)))
                obs, feats = obs2, feats2
            m = floor.metrics()
            row = curve_row(ep, result, learner.updates, time.perf_counter() - t0, eps, group, ep_return, m, losses)
            if checkpoints.due(ep):
                t0 += checkpoints.evaluate(net, ep, row)  # evaluation is not training time
                row["wall_s"] = round(time.perf_counter() - t0, 3)
            log.write(row)
            if run_dir is not None and cfg.checkpoint_every and (ep + 1) % cfg.checkpoint_every == 0:
                state = RunState(ep + 1, result.env_steps, result.simulated_steps, time.perf_counter() - t0, log.rows)
                save_checkpoint(run_dir, identity, state, parts)
            bar.set_postfix(ret=f"{ep_return:.2f}", recirc=f"{100 * m.recirculation_rate:.1f}%")
    result.curves = log.rows
    result.wall_s = time.perf_counter() - t0
    result.updates = learner.updates
    result.selected_episode = checkpoints.restore_best(net)
    net.eval()
    return result


def _parts(scenario: Scenario, cfg: TrainConfig, selector: GroupSelector, seed: int,
           eval_groups: list[int] | None) -> dict:
    """The moving parts of a training run, each with its own seeded generator (what a checkpoint saves)."""
    floor = scenario.floor()
    shape = net_shape(scenario, cfg)
    net = SharedQNet(shape)
    learner = VDNLearner(net, cfg)
    if isinstance(selector, ExhaustiveGroups) and selector.value_fn is None and selector.worst_case == "return":
        selector.value_fn = learner.target_values
    return {
        "floor": floor, "shape": shape, "net": net, "learner": learner, "selector": selector,
        "rng": np.random.default_rng([seed, 1]),
        "controller": VDNController(net, scenario.config.floor, cfg.exploration, seed=[seed, 2]),
        "buffer": transition_buffer(cfg.buffer_size, shape.n_agents, shape.n_features, seed=[seed, 3]),
        "best": Checkpoints(scenario, cfg, floor, eval_groups),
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
    }


class Checkpoints:
    """Checkpoint selection on validation days: runs the greedy policy every ``cfg.eval_every`` episodes (and
    after the last) and keeps the state with the best score under ``cfg.select``."""

    def __init__(self, scenario: Scenario, cfg: TrainConfig, floor: Floor, eval_groups: list[int] | None):
        self.scenario = scenario
        self.cfg = cfg
        self.floor = floor
        self.eval_groups = eval_groups
        self.every = cfg.eval_every if eval_groups else 0
        self.best_score, self.best_state, self.best_episode = np.inf, None, None

    def due(self, ep: int) -> bool:
        return bool(self.eval_groups and self.every and ((ep + 1) % self.every == 0 or ep + 1 == self.cfg.episodes))

    def evaluate(self, net: SharedQNet, ep: int, row: dict) -> float:
        """Fill ``row``'s validation columns, keep ``net``'s state if it is the best so far; the seconds taken."""
        eval_t = time.perf_counter()
        sc = self.scenario
        res = evaluate(self.floor, VDNPolicy(net, sc.config.floor), self.eval_groups, 1, [VALIDATION_SEED],
                       sc.groups.labels)
        s = summarise(res)
        row["eval_mean_recirculation_rate"] = round(s["mean"], 6)
        row["eval_worst_recirculation_rate"] = round(s["worst"], 6)
        score = s["worst"] if self.cfg.select == "worst" else s["mean"]
        if self.cfg.select in ("mean", "worst") and score < self.best_score:
            self.best_score, self.best_state, self.best_episode = score, copy.deepcopy(net.state_dict()), ep + 1
        net.train()
        return time.perf_counter() - eval_t

    def restore_best(self, net: SharedQNet) -> int:
        """Load the best checkpoint into ``net`` (if one was kept); the episode of the state ``net`` now has."""
        if self.best_state is None:
            return self.cfg.episodes
        net.load_state_dict(self.best_state)
        return self.best_episode
