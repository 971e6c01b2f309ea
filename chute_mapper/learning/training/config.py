"""Training hyper-parameters, typed and loaded from YAML (defaults per scenario in ``defaults/``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from sim_node.config import ConfigError, from_mapping, load_yaml

CB_FEEDBACK = ("bandit", "full")
CB_PROBES = ("every", "random")
# drmarl --group-selection: how each step's (or, for group_dro, each day's) group is chosen
SELECTIONS = ("cb", "cb_online", "random", "exhaustive", "group_dro")


@dataclass(frozen=True)
class CBConfig:
    """Algorithm 1: the contextual-bandit predictor of the worst-case group."""

    episodes: int = 40
    lr: float = 1e-3
    batch_size: int = 64
    buffer_size: int = 20000
    eps_start: float = 1.0  # epsilon_CB: chance of a uniformly random group instead of argmin Q_CB
    eps_end: float = 0.1
    hidden: tuple[int, ...] = (64, 64)
    train_every: int = 1
    marl_episodes: int = 0  # episodes of the exploration MARL policy, when none is given (0: same as train)
    # the MARL policy explores actions epsilon-greedily, epsilon decaying from action_eps_start to the
    # trainer's eps_end, so Q_CB also sees the contexts DRMARL's own exploration will produce (0: greedy)
    action_eps_start: float = 0.0
    # bandit: only the group a step ran under is observed and fitted (Algorithm 1, eq. 16); full: every group's
    # target on that (state, action) is observed (the simulator's batched step, as exhaustive DRMARL sees them) and
    # every output fitted, during Q_CB's own training only (docs/learning_ablation.md)
    feedback: str = "bandit"
    # cb_online: one step in probe_every of Algorithm 2 is advanced under every group to measure the hit rate on
    # the policy's own states; with feedback: full those probes are also regressed on every group's target
    probe_every: int = 10
    # which steps: "every" probe_every-th step (the first schedule; where a day's length is a multiple of
    # probe_every it probes the same steps of every day: on the simplified floor's 10-step days only the first);
    # "random": each step with chance 1 / probe_every, so every step of the day is probed alike
    probes: str = "every"

    def __post_init__(self) -> None:
        if self.feedback not in CB_FEEDBACK:
            raise ConfigError(f"cb: feedback must be one of {', '.join(CB_FEEDBACK)}, got {self.feedback!r}")
        if self.probes not in CB_PROBES:
            raise ConfigError(f"cb: probes must be one of {', '.join(CB_PROBES)}, got {self.probes!r}")
        if self.probe_every < 1:
            raise ConfigError(f"cb: probe_every must be >= 1, got {self.probe_every}")
        if self.episodes < 1 or self.batch_size < 1 or self.buffer_size < self.batch_size:
            raise ConfigError("cb: episodes and batch_size must be >= 1 and buffer_size >= batch_size")
        if not (0 <= self.eps_end <= self.eps_start <= 1):
            raise ConfigError(f"cb: need 0 <= eps_end <= eps_start <= 1, got {self.eps_start}, {self.eps_end}")


@dataclass(frozen=True)
class TrainConfig:
    episodes: int = 300
    gamma: float = 0.95
    lr: float = 5e-4
    batch_size: int = 64
    buffer_size: int = 50000
    learning_starts: int = 200  # environment steps before the first update
    train_every: int = 1  # environment steps per gradient step
    target_update: int = 200  # gradient steps between target-network copies
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_fraction: float = 0.5  # share of the training steps over which epsilon decays linearly
    exploration: Literal["uniform_joint", "per_agent", "q_noise"] = "uniform_joint"
    embed_dim: int = 16
    hidden: tuple[int, ...] = (64, 64)
    loss: Literal["mse", "huber"] = "mse"
    td: Literal["joint", "per_agent", "priced"] = "joint"  # see learner.py
    double_q: bool = False
    grad_clip: float = 10.0
    # learner-side price of a chute, in scaled reward units (a step's packages): each agent's TD reward is
    # r_i - chute_price * a_i, a constant Lagrange multiplier of the chute budget. Under per-agent credit a chute
    # costs its taker nothing (the floor's chute_cost is 0), so a chute given to a destination that hardly needs
    # it and one kept for a later step look alike to Q' (learner.py). The floor's metrics are not changed.
    chute_price: float = 0.0
    worst_case: Literal["reward", "return"] = "reward"  # what DRMARL minimises over groups (eq. 13 / eq. 17)
    torch_threads: int = 1
    # learning/observation.py: paper (Section 3.1(c)), reactive_hint (plus the tuned reactive rule's proposal),
    # induction (plus the previous step's new packages, from floor/induction) or induction_hint (paper, the previous
    # step's new packages and the tuned induction rule's proposal)
    observation: Literal["paper", "reactive_hint", "induction", "induction_hint"] = "paper"
    n_envs: int = 1  # days simulated in lockstep: one network forward and one batched integer program per step
    # warm start (issue 10, "start from the heuristic"): days of the tuned reactive rule put into the buffer
    # before the first episode, and gradient steps on them (TD loss plus DQfD's large-margin imitation loss)
    warm_start_days: int = 0
    warm_start_updates: int = 0
    demonstrator: Literal["tuned_reactive", "tuned_induction"] = "tuned_reactive"  # the rule those days run
    imitation_margin: float = 0.1  # in scaled reward units: how far the rule's action must lead every other
    imitation_weight: float = 1.0
    # DQfD keeps the large-margin loss on during RL: each update adds this weight of it on a batch of the warm
    # start's demonstrations (0: the warm start alone)
    imitation_weight_rl: float = 0.0
    eval_every: int = 0  # episodes between validation runs (0: never)
    eval_days: int = 1  # validation days per group at each of those runs
    checkpoint_every: int = 25  # episodes between saved training states a stopped run resumes from (0: never)
    # the checkpoint to return; auto: mean (MARL), worst (DRMARL)
    select: Literal["auto", "final", "mean", "worst"] = "auto"
    # among checkpoints equal on that score (the same greedy plan on the same validation days gives the same figures),
    # keep the one better on the other (mean for worst, worst for mean) instead of the first
    break_ties: bool = False
    cb: CBConfig = field(default_factory=CBConfig)
    # --group-selection group_dro: step size of the days' group weights (groups.GroupDROEpisodes)
    group_dro_eta: float = 0.1

    def __post_init__(self) -> None:
        if not self.chute_price >= 0:
            raise ConfigError(f"chute_price must be >= 0, got {self.chute_price}")
        if self.group_dro_eta <= 0:
            raise ConfigError(f"group_dro_eta must be > 0, got {self.group_dro_eta}")
        if self.episodes < 1:
            raise ConfigError(f"episodes must be >= 1, got {self.episodes}")
        if not 0 < self.gamma <= 1:
            raise ConfigError(f"gamma must be in (0, 1], got {self.gamma}")
        if self.lr <= 0:
            raise ConfigError(f"lr must be > 0, got {self.lr}")
        if self.batch_size < 1 or self.buffer_size < self.batch_size:
            raise ConfigError("batch_size must be >= 1 and buffer_size >= batch_size")
        if not (0 <= self.eps_end <= self.eps_start <= 1) or not 0 < self.eps_fraction <= 1:
            raise ConfigError("need 0 <= eps_end <= eps_start <= 1 and 0 < eps_fraction <= 1")
        if self.checkpoint_every < 0:
            raise ConfigError(f"checkpoint_every must be >= 0 (0: never), got {self.checkpoint_every}")
        if self.train_every < 1 or self.target_update < 1:
            raise ConfigError("train_every and target_update must be >= 1")
        if self.n_envs < 1 or self.eval_days < 1:
            raise ConfigError(f"n_envs and eval_days must be >= 1, got {self.n_envs} and {self.eval_days}")
        if self.warm_start_days < 0 or self.warm_start_updates < 0 or self.imitation_margin < 0:
            raise ConfigError("warm_start_days, warm_start_updates and imitation_margin must be >= 0")
        if self.warm_start_updates and not self.warm_start_days:
            raise ConfigError("warm_start_updates needs warm_start_days > 0 (the days it learns from)")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def with_overrides(self, **kw) -> "TrainConfig":
        return dataclasses.replace(self, **kw)

    def with_cb(self, **kw) -> "TrainConfig":
        """The same settings with some of Algorithm 1's (the ``cb`` section) replaced."""
        return dataclasses.replace(self, cb=dataclasses.replace(self.cb, **kw))


def default_train_config(scenario_name: str) -> TrainConfig:
    ref = resources.files("chute_mapper.learning.training") / "defaults" / f"{scenario_name}.yaml"
    if not ref.is_file():
        return TrainConfig()
    with resources.as_file(ref) as path:
        return load_train_config(path)


def load_train_config(path: str | Path, base: TrainConfig | None = None) -> TrainConfig:
    """Load a YAML file of training settings; keys it does not give keep ``base``'s values."""
    data = load_yaml(path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of training settings")
    merged = (base or TrainConfig()).to_dict()
    for k, v in data.items():
        if k == "cb" and isinstance(v, dict):
            merged["cb"] = {**merged["cb"], **v}
        else:
            merged[k] = v
    return from_mapping(TrainConfig, merged, str(path))
