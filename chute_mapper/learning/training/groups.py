"""Which induction group each training step runs under.

* ``EpisodeGroups`` (MARL, group-specific MARL): the day's group is drawn from a set at the start of the
  episode and kept all day.
* ``RandomGroups`` (DRMARL random): a uniformly random group every step (Section 5.1's ablation).
* ``BanditGroups`` (DRMARL with Q_CB, Algorithm 2 line 7): g' = argmin_g Q_CB(s_t, a_t, g).
* ``ExhaustiveGroups`` (DRMARL exhaustive): the true argmin, by advancing copies of (s, a) one step under
  every group at once (the floor's batched step). ``worst_case="reward"`` minimises the reward (eq. 13);
  ``"return"`` minimises reward + gamma max_a' Qbar(s'_g, a') (eq. 17: reward and next state together).

Each selector executes the step on the floor and reports the group it used and how many single-group
simulator steps it cost (exhaustive costs one per group).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import torch

from chute_mapper.learning.observation import Observation
from chute_mapper.learning.qnet import BanditNet, bandit_values
from sim_node.floor import BatchedStep, Floor, StepOutcome


def group_targets(floor: Floor, batched: BatchedStep, reward_scale: float, gamma: float,
                  value_fn: Callable | None = None, observation: Observation | None = None) -> np.ndarray:
    """The worst-case objective of each group for one batched step: its scaled team reward (eq. 13), plus,
    with ``value_fn(features, budgets)`` and while the day goes on, gamma times the value of the group's
    next state (eq. 17). (G,): exhaustive DRMARL takes its argmin, Q_CB's evaluation compares it."""
    score = batched.outcome.rewards.sum(axis=1) * reward_scale
    if value_fn is not None and batched.state.step < floor.cfg.n_steps:
        feats = (observation or Observation()).state_features(floor.dyn, batched.state)
        budgets = floor.cfg.n_chutes - batched.state.chutes.sum(axis=1)
        score = score + gamma * value_fn(feats, budgets)
    return score


@dataclass(frozen=True)
class StepResult:
    outcome: StepOutcome
    group: int
    simulated_steps: int


class GroupSelector(abc.ABC):
    name = "groups"

    def episode_group(self, rng: np.random.Generator, n_groups: int) -> int:
        return int(rng.integers(n_groups))

    def bind(self, observation: Observation, value_fn: Callable | None) -> None:
        """The trainer tells a selector that scores next states their features and its target's V(s')."""

    def round_hit_rate(self) -> float | None:
        """How often the selector named the true worst group since the last call (None: it does not measure it)."""
        return None

    def episode_done(self, group: int, recirculation_rate: float) -> None:
        """The trainer tells the selector how a training day (drawn by ``episode_group``) went, in draw order."""

    def companion(self) -> torch.nn.Module | None:
        """A network the selector trains alongside the policy (online Q_CB): checkpoint selection keeps its state
        with each kept policy, so the selected policy comes with the predictor that guided it then."""
        return None

    # what a training checkpoint keeps of a selector that learns (online Q_CB); the others keep nothing
    def state_tensors(self) -> dict:
        return {}

    def state_meta(self) -> dict | None:
        return None

    def load_state(self, tensors: dict, meta: dict | None) -> None:
        pass

    @abc.abstractmethod
    def step(self, floor: Floor, features: np.ndarray, actions: np.ndarray) -> StepResult: ...


class EpisodeGroups(GroupSelector):
    name = "episode"

    def __init__(self, groups: Sequence[int]):
        if len(groups) == 0:
            raise ValueError("training needs at least one group")
        self.groups = np.asarray(groups, dtype=np.int64)

    def episode_group(self, rng, n_groups):
        return int(rng.choice(self.groups))

    def step(self, floor, features, actions):
        return StepResult(floor.step(actions), floor.group, 1)


class GroupDROEpisodes(GroupSelector):
    """Group DRO over whole days: each training day runs under one group drawn from weights q, and after the day
    the drawn group's log-weight grows by eta times its recirculation rate over the probability it was drawn with
    (the exponentiated-gradient update of online group DRO, Sagawa et al. 2020, importance-weighted as in EXP3 since
    only the drawn group is seen). Not the paper's per-step adversary (eq. 13/17): a day keeps its group, as a real
    day does, so the policy learns the whole day of the groups it does worst on."""

    name = "group_dro"

    def __init__(self, n_groups: int, eta: float):
        self.eta = eta
        self.log_w = np.zeros(n_groups)
        self.drawn: list[float] = []  # the probabilities of the days drawn and not yet done, in draw order

    def probabilities(self) -> np.ndarray:
        w = np.exp(self.log_w - self.log_w.max())
        return w / w.sum()

    def episode_group(self, rng, n_groups):
        p = self.probabilities()
        g = int(rng.choice(n_groups, p=p))
        self.drawn.append(float(p[g]))
        return g

    def episode_done(self, group, recirculation_rate):
        self.log_w[group] += self.eta * recirculation_rate / self.drawn.pop(0)

    def step(self, floor, features, actions):
        return StepResult(floor.step(actions), floor.group, 1)

    def state_tensors(self) -> dict:
        return {"log_w": torch.from_numpy(self.log_w.copy())}

    def load_state(self, tensors: dict, meta: dict | None) -> None:
        self.log_w = tensors["log_w"].numpy().astype(np.float64).copy()


class RandomGroups(GroupSelector):
    name = "random"

    def __init__(self, n_groups: int, seed=0):
        self.n_groups = n_groups
        self.rng = np.random.default_rng(seed)

    def step(self, floor, features, actions):
        g = int(self.rng.integers(self.n_groups))
        return StepResult(floor.step(actions, group=g), g, 1)


class BanditGroups(GroupSelector):
    name = "cb"

    def __init__(self, cb: BanditNet):
        self.cb = cb

    def predict(self, features: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return bandit_values(self.cb, features, actions)

    def step(self, floor, features, actions):
        g = int(np.argmin(self.predict(features, actions)))
        return StepResult(floor.step(actions, group=g), g, 1)


class ExhaustiveGroups(GroupSelector):
    name = "exhaustive"

    def __init__(self, worst_case: str, gamma: float, reward_scale: float, value_fn: Callable | None):
        """``value_fn(features, budgets)``: max feasible joint Q of next states; the trainer binds its target
        net."""
        self.worst_case = worst_case
        self.gamma = gamma
        self.reward_scale = reward_scale
        self.value_fn = value_fn
        self.observation = Observation()  # the trainer sets the network's observation set (bind)

    def bind(self, observation, value_fn):
        self.observation = observation
        if self.value_fn is None and self.worst_case == "return":
            self.value_fn = value_fn

    def scores(self, floor: Floor, actions: np.ndarray):
        if self.worst_case == "return" and self.value_fn is None:
            raise RuntimeError("exhaustive selection of the worst return needs a value function")
        batched = floor.step_all_groups(actions)
        value_fn = self.value_fn if self.worst_case == "return" else None
        return batched, group_targets(floor, batched, self.reward_scale, self.gamma, value_fn, self.observation)

    def step(self, floor, features, actions):
        batched, score = self.scores(floor, actions)
        g = int(np.argmin(score))
        return StepResult(floor.commit(batched, g), g, len(batched.groups))
