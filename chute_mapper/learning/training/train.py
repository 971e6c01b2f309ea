"""The four algorithms, each writing a model directory (weights + manifest + curves).

A ``TrainJob`` says what to train (algorithm, scenario, config, seed, output); ``TRAINERS`` maps each
algorithm's name to its trainer and ``run_job`` runs one (as pymarl's registries do).

* ``marl``: VDN DQN on one group, a set of groups, or a year (the paper's baseline: Year 4).
* ``group-marl``: one MARL policy per group, trained on that group alone (the lower bound).
* ``cb``: Algorithm 1, the bandit predictor, explored with a trained MARL policy.
* ``drmarl``: Algorithm 2 with the group of each step chosen by ``cb`` (argmin Q_CB), ``random`` or
  ``exhaustive`` (the true argmin via the batched step).

Prerequisites that are not given are trained first, into the output directory, and their time is
recorded: ``cb`` without ``marl_model`` trains the exploration MARL policy; ``drmarl --group-selection
cb`` without ``cb_model`` trains MARL then Q_CB.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from chute_mapper.learning.learned_policy import VDNPolicy
from chute_mapper.learning.manifest import Manifest
from chute_mapper.learning.model_io import (
    ModelError,
    code_version,
    floor_signature,
    load_model,
    read_manifest,
    save_manifest,
    save_model,
)
from chute_mapper.learning.observation import Observation, training_observation
from chute_mapper.learning.training.cb import evaluate_cb, train_cb
from chute_mapper.learning.training.config import SELECTIONS, TrainConfig
from chute_mapper.learning.training.groups import (
    BanditGroups,
    EpisodeGroups,
    ExhaustiveGroups,
    GroupDROEpisodes,
    GroupSelector,
    RandomGroups,
)
from chute_mapper.learning.training.loop import reward_scale, train_vdn
from chute_mapper.learning.training.online_cb import OnlineBanditGroups
from chute_mapper.learning.training.replay import Transition
from chute_mapper.learning.training.resume import remove_checkpoint
from chute_mapper.mapping.evaluation import evaluate, summarise
from sim_node.config import ConfigError
from sim_node.scenario import Scenario

TEST_SEED = 0  # evaluation summaries in manifests: test days [0, day]


def parse_groups(spec: str | None, scenario: Scenario) -> list[int]:
    """``all``, ``yearN``, or a comma list of 1-based group numbers -> 0-based indices."""
    n = len(scenario.groups)
    if spec is None or spec == "all":
        return list(range(n))
    if spec.startswith("year") and spec[4:].isdigit():
        y = int(spec[4:])
        out = [g for g, yy in enumerate(scenario.years()) if yy == y]
        if not out:
            raise ConfigError(f"--groups {spec}: no group of scenario '{scenario.name}' is in year {y}")
        return out
    try:
        nums = [int(x) for x in spec.split(",") if x.strip()]
    except ValueError:
        raise ConfigError(f"--groups '{spec}': use all, yearN or a comma list of group numbers") from None
    bad = [x for x in nums if not 1 <= x <= n]
    if bad or not nums:
        raise ConfigError(f"--groups '{spec}': groups are 1..{n}, got {bad or spec}")
    return [x - 1 for x in nums]


@dataclass(frozen=True)
class TrainJob:
    """One training request: what ``chute-mapper train`` and the report generators ask for."""

    algo: str  # one of ALGOS
    scenario: Scenario
    cfg: TrainConfig
    seed: int
    out: Path  # the model directory to write
    groups: Sequence[int] | None = None  # 0-based training groups (marl, group-marl); None: all
    group_selection: str | None = None  # drmarl: one of SELECTIONS
    marl_model: Path | None = None  # cb: the exploration policy (trained first when None)
    cb_model: Path | None = None  # drmarl with cb: Q_CB (trained first when None)
    command: str = ""  # recorded in the manifest
    summary_days: int = 2  # test days per group for the manifest's evaluation (0: none)
    progress: bool = True
    seed_transitions: Sequence[Transition] | None = None  # recorded days: fill the Q' trainers' buffer first
    extra_manifest: dict | None = None  # Q' trainers: merged into the manifest's "training" section
    resume: bool = True  # continue a stopped run in ``out`` (its checkpoint, its finished parts); False: start over

    @property
    def all_groups(self) -> list[int]:
        return list(range(len(self.scenario.groups)))

    @property
    def train_groups(self) -> list[int]:
        return list(self.groups) if self.groups is not None else self.all_groups

    def but(self, **changes) -> "TrainJob":
        """The same job with some fields replaced (a prerequisite or a group-specific member)."""
        return dataclasses.replace(self, **changes)


@dataclass
class TrainRun:
    path: Path
    manifest: Manifest


def _base_manifest(job: TrainJob, kind: str, name: str, cfg: TrainConfig | None = None) -> dict:
    scenario, cfg = job.scenario, job.cfg if cfg is None else cfg
    observation = training_observation(cfg.observation, scenario.name)
    return {
        "kind": kind,
        "name": name,
        "scenario": {"name": scenario.name, "digest": scenario.config.digest()},
        "floor": floor_signature(scenario.config.floor, observation),
        **observation.to_manifest(),
        "groups": scenario.groups.labels,
        "reward_scale": reward_scale(scenario),
        "gamma": cfg.gamma,
        "td": cfg.td,
        "training": {"command": job.command, "config": cfg.to_dict(), "seed": job.seed},
        "code_version": code_version(),
    }


def summary(scenario: Scenario, net, days: int, observation: Observation | None = None) -> dict:
    floor = scenario.floor()
    groups = list(range(len(scenario.groups)))
    policy = VDNPolicy(net, scenario.config.floor, observation=observation)
    res = evaluate(floor, policy, groups, days, [TEST_SEED], scenario.groups.labels)
    s = summarise(res)
    return {
        "days_per_group": days,
        "test_seed": TEST_SEED,
        "recirculation_rate": {str(r.group): round(r.mean("recirculation_rate"), 6) for r in res},
        "mean_recirculation_rate": round(s["mean"], 6),
        "std_recirculation_rate": round(s["std"], 6),
        "worst_recirculation_rate": round(s["worst"], 6),
        "worst_group": s["worst_group"],
    }


def _vdn_run(job: TrainJob, selector: GroupSelector, name: str, extra: dict | None = None) -> TrainRun:
    """Train the shared Q' for ``job`` under ``selector`` (validated on the job's training groups) and save it."""
    out, cfg = Path(job.out), _selected(job).cfg
    out.mkdir(parents=True, exist_ok=True)
    if not job.resume:
        remove_checkpoint(out)
    groups = job.train_groups
    res = train_vdn(job.scenario, cfg, selector, job.seed, eval_groups=groups, curves_csv=out / "curves.csv",
                    label=name, progress=job.progress, seed_transitions=job.seed_transitions, run_dir=out)
    manifest = _base_manifest(job, "vdn", name, cfg)
    manifest["algo"] = job.algo
    manifest["group_selection"] = job.group_selection
    manifest["net"] = res.shape.to_dict()
    manifest["training_groups"] = [g + 1 for g in groups]
    manifest["training"].update({
        "episodes": cfg.episodes,
        "wall_s": round(res.wall_s, 3),
        "env_steps": res.env_steps,
        "simulated_steps": res.simulated_steps,
        "updates": res.updates,
        "selected_episode": res.selected_episode,
        **({"warm_start_validation": res.warm_start_validation} if res.warm_start_validation else {}),
        **(extra or {}),
    })
    if job.summary_days:
        observation = training_observation(cfg.observation, job.scenario.name)
        manifest["evaluation"] = summary(job.scenario, res.net, job.summary_days, observation)
    save_model(out, res.net, manifest)
    remove_checkpoint(out)  # the model is complete: nothing to resume
    return TrainRun(out, read_manifest(out))


def train_marl(job: TrainJob) -> TrainRun:
    """VDN DQN on the job's groups, each episode's group drawn from them."""
    return _vdn_run(job.but(group_selection=None), EpisodeGroups(job.train_groups), "marl", job.extra_manifest)


def _finished(job: TrainJob) -> TrainRun | None:
    """The part of a resumed run that already finished (same seed and settings), so it is not trained again."""
    if not job.resume:
        return None
    try:
        m = read_manifest(job.out)
    except ModelError:
        return None
    same = m.training.seed == job.seed and m.training.config == json.loads(json.dumps(_selected(job).cfg.to_dict()))
    return TrainRun(Path(job.out), m) if same else None


def _selected(job: TrainJob) -> TrainJob:
    """The job with its checkpoint rule resolved (what a Q' run's manifest records): each method keeps the
    checkpoint that is best on its own objective, MARL the mean, DRMARL the worst group."""
    if job.cfg.select == "auto" and job.algo in ("marl", "drmarl"):
        return job.but(cfg=job.cfg.with_overrides(select="worst" if job.algo == "drmarl" else "mean"))
    return job


def train_group_marl(job: TrainJob) -> TrainRun:
    """One MARL policy per group, each trained on its group alone (and on its own recorded days)."""
    out = Path(job.out)
    members = {}
    total = 0.0
    for g in job.train_groups:
        sub = f"group_{g + 1:02d}"
        own = [tr for tr in job.seed_transitions if tr.group == g] if job.seed_transitions else None
        member = job.but(algo="marl", out=out / sub, groups=[g], group_selection=None, summary_days=0,
                         seed_transitions=own)
        run = _finished(member) or _vdn_run(member, EpisodeGroups([g]), f"marl-group-{g + 1}", job.extra_manifest)
        members[str(g)] = sub
        total += run.manifest.training.wall_s
    manifest = _base_manifest(job, "group-specific", "group-specific")
    manifest["members"] = members
    manifest["training"].update({"episodes_per_group": job.cfg.episodes, "wall_s": round(total, 3)})
    save_manifest(out, manifest)
    return TrainRun(out, read_manifest(out))


def train_cb_job(job: TrainJob) -> TrainRun:
    """Algorithm 1: Q_CB explored with ``job.marl_model`` (a MARL policy on all groups is trained first if none)."""
    scenario, cfg, out = job.scenario, job.cfg, Path(job.out)
    prereq = {}
    marl_model = job.marl_model
    if marl_model is None:
        marl_cfg = cfg.with_overrides(episodes=cfg.cb.marl_episodes or cfg.episodes)
        marl_job = job.but(algo="marl", cfg=marl_cfg, out=out / "marl", groups=None, group_selection=None,
                           summary_days=0, seed_transitions=None, extra_manifest=None)
        run = _finished(marl_job) or _vdn_run(marl_job, EpisodeGroups(job.all_groups), "marl")
        marl_model = run.path
        prereq["marl_wall_s"] = run.manifest.training.wall_s
    marl = load_model(marl_model, scenario.config.floor, kind="vdn")
    res = train_cb(scenario, cfg, marl.net, job.seed, curves_csv=out / "cb_curves.csv", progress=job.progress)
    ev = evaluate_cb(scenario, cfg, res.net, marl.net, days=max(1, job.summary_days), seed=TEST_SEED)
    manifest = _base_manifest(job, "cb", "cb")
    manifest["net"] = res.shape.to_dict()
    manifest["n_groups"] = len(scenario.groups)
    manifest["worst_case"] = cfg.worst_case
    manifest["exploration_policy"] = str(Path(marl_model))
    manifest["training"].update({"episodes": cfg.cb.episodes, "wall_s": round(res.wall_s, 3),
                                 "env_steps": res.env_steps, **prereq})
    manifest["evaluation"] = ev.to_dict()
    save_model(out, res.net, manifest)
    return TrainRun(out, read_manifest(out))


def train_drmarl(job: TrainJob) -> TrainRun:
    """Algorithm 2 on all groups, the group of each step chosen by ``job.group_selection``."""
    scenario, cfg, selection = job.scenario, job.cfg, job.group_selection
    if selection not in SELECTIONS:
        raise ConfigError(f"drmarl needs --group-selection, one of {', '.join(SELECTIONS)}; got {selection!r}")
    G = len(scenario.groups)
    extra = {}
    selector: GroupSelector
    if selection in ("cb", "cb_online"):
        cb_model = job.cb_model
        if cb_model is None:
            cb_job = TrainJob("cb", scenario, cfg, job.seed, Path(job.out) / "prereq_cb", groups=job.all_groups,
                              command=job.command, summary_days=job.summary_days, progress=job.progress)
            cb_run = _finished(cb_job) or run_job(cb_job)
            cb_model = cb_run.path
            t = cb_run.manifest.training
            extra["prerequisite_wall_s"] = round(t.wall_s + t.extra.get("marl_wall_s", 0.0), 3)
        cb = load_model(cb_model, scenario.config.floor, kind="cb")
        if cb.manifest.n_groups != G:
            raise ModelError(f"{cb_model} predicts {cb.manifest.n_groups} groups, "
                             f"scenario '{scenario.name}' has {G}")
        extra["cb_model"] = str(Path(cb_model))
        if selection == "cb":
            selector = BanditGroups(cb.net)
        else:
            selector = OnlineBanditGroups(cb.net, cfg, reward_scale(scenario), seed=[job.seed, 6])
    elif selection == "random":
        selector = RandomGroups(G, seed=[job.seed, 5])
    elif selection == "group_dro":
        selector = GroupDROEpisodes(G, cfg.group_dro_eta)
    else:
        selector = ExhaustiveGroups(cfg.worst_case, cfg.gamma, reward_scale(scenario), None)
    run = _vdn_run(job.but(groups=None), selector, f"drmarl-{selection}", {**extra, **(job.extra_manifest or {})})
    if isinstance(selector, OnlineBanditGroups):
        _save_refit_cb(job, selector, run)
    return run


def _save_refit_cb(job: TrainJob, selector: OnlineBanditGroups, run: TrainRun) -> None:
    """The refitted Q_CB as it was at the selected checkpoint (checkpoint selection keeps it with the policy), as a
    cb model next to the policy (``q_cb_online/``), judged on test days on the states of the policy it guided then
    (its hit rate there is the lever's point). The step, probe and hit counts are the whole training's."""
    scenario, cfg = job.scenario, job.cfg
    policy = load_model(run.path, scenario.config.floor, kind="vdn")
    ev = evaluate_cb(scenario, cfg, selector.cb.eval(), policy.net, days=max(1, job.summary_days), seed=TEST_SEED)
    manifest = _base_manifest(job, "cb", "cb-online")
    manifest.update({"net": selector.cb.shape.to_dict(), "n_groups": len(scenario.groups),
                     "worst_case": cfg.worst_case, "exploration_policy": str(run.path), "evaluation": ev.to_dict()})
    manifest["training"].update({"selected_episode": run.manifest.training.extra.get("selected_episode"),
                                 "steps": selector.steps, "probes": selector.probes,
                                 "probe_hit_rate": selector.hits / max(1, selector.probes)})
    save_model(Path(run.path) / "q_cb_online", selector.cb, manifest)


TRAINERS: dict[str, Callable[[TrainJob], TrainRun]] = {
    "marl": train_marl,
    "group-marl": train_group_marl,
    "cb": train_cb_job,
    "drmarl": train_drmarl,
}
ALGOS = tuple(TRAINERS)


def run_job(job: TrainJob) -> TrainRun:
    """Train ``job.algo`` as ``job`` says; ``job.seed_transitions`` fill the replay buffer of the Q' trainers
    first."""
    trainer = TRAINERS.get(job.algo)
    if trainer is None:
        raise ConfigError(f"unknown algorithm '{job.algo}' (choose from {', '.join(ALGOS)})")
    return trainer(job)
