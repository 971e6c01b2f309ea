"""The four algorithms, each writing a model directory (weights + manifest + curves).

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

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from sim_node.config import ConfigError
from sim_node.scenario import Scenario

from chute_mapper.mapping.evaluation import evaluate, summarise
from chute_mapper.learning.learned_policy import VDNPolicy
from chute_mapper.learning.model_io import ModelError, code_version, floor_signature, load_model, save_model
from chute_mapper.learning.training.cb import evaluate_cb, train_cb
from chute_mapper.learning.training.config import TrainConfig
from chute_mapper.learning.training.groups import BanditGroups, EpisodeGroups, ExhaustiveGroups, RandomGroups
from chute_mapper.learning.training.loop import reward_scale, train_vdn

ALGOS = ("marl", "group-marl", "cb", "drmarl")
SELECTIONS = ("cb", "random", "exhaustive")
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


@dataclass
class TrainRun:
    path: Path
    manifest: dict


def _base_manifest(scenario: Scenario, cfg: TrainConfig, seed: int, command: str, kind: str, name: str) -> dict:
    return {
        "kind": kind,
        "name": name,
        "scenario": {"name": scenario.name, "digest": scenario.config.digest()},
        "floor": floor_signature(scenario.config.floor),
        "groups": scenario.groups.labels,
        "reward_scale": reward_scale(scenario),
        "gamma": cfg.gamma,
        "td": cfg.td,
        "training": {"command": command, "config": cfg.to_dict(), "seed": seed},
        "code_version": code_version(),
    }


def summary(scenario: Scenario, net, days: int) -> dict:
    floor = scenario.floor()
    res = evaluate(floor, VDNPolicy(net, scenario.config.floor), list(range(len(scenario.groups))), days, [TEST_SEED], scenario.groups.labels)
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


def _vdn_run(scenario, cfg, selector, seed, out: Path, command, name, algo, selection, train_groups, eval_groups, summary_days, progress, extra=None, seed_transitions=None) -> TrainRun:
    out.mkdir(parents=True, exist_ok=True)
    if cfg.select == "auto":  # each method keeps the checkpoint that is best on its own objective
        cfg = cfg.with_overrides(select="worst" if algo == "drmarl" else "mean")
    res = train_vdn(scenario, cfg, selector, seed, eval_groups=eval_groups, curves_csv=out / "curves.csv", label=name, progress=progress, seed_transitions=seed_transitions)
    manifest = _base_manifest(scenario, cfg, seed, command, "vdn", name)
    manifest["algo"] = algo
    manifest["group_selection"] = selection
    manifest["net"] = res.shape.to_dict()
    manifest["training_groups"] = [g + 1 for g in train_groups]
    manifest["training"].update({
        "episodes": cfg.episodes,
        "wall_s": round(res.wall_s, 3),
        "env_steps": res.env_steps,
        "simulated_steps": res.simulated_steps,
        "updates": res.updates,
        "selected_episode": res.selected_episode,
        **(extra or {}),
    })
    if summary_days:
        manifest["evaluation"] = summary(scenario, res.net, summary_days)
    save_model(out, res.net, manifest)
    return TrainRun(out, manifest)


def train(
    algo: str,
    scenario: Scenario,
    cfg: TrainConfig,
    seed: int,
    out: Path,
    groups: Sequence[int] | None = None,
    group_selection: str | None = None,
    marl_model: Path | None = None,
    cb_model: Path | None = None,
    command: str = "",
    summary_days: int = 2,
    progress: bool = True,
    seed_transitions: list[tuple] | None = None,
    extra_manifest: dict | None = None,
) -> TrainRun:
    """Train ``algo``; ``seed_transitions`` (recorded days) fill the replay buffer of the VDN trainers first."""
    out = Path(out)
    st = seed_transitions
    G = len(scenario.groups)
    all_groups = list(range(G))
    groups = list(groups) if groups is not None else all_groups
    if algo == "marl":
        return _vdn_run(scenario, cfg, EpisodeGroups(groups), seed, out, command, "marl", "marl", None, groups, groups, summary_days, progress, extra_manifest, st)

    if algo == "group-marl":
        members = {}
        total = 0.0
        for g in groups:
            sub = f"group_{g + 1:02d}"
            own = [tr for tr in st if tr[6] == g] if st else None
            run = _vdn_run(scenario, cfg, EpisodeGroups([g]), seed, out / sub, command, f"marl-group-{g + 1}", "marl", None, [g], [g], 0, progress, extra_manifest, own)
            members[str(g)] = sub
            total += run.manifest["training"]["wall_s"]
        manifest = _base_manifest(scenario, cfg, seed, command, "group-specific", "group-specific")
        manifest["members"] = members
        manifest["training"].update({"episodes_per_group": cfg.episodes, "wall_s": round(total, 3)})
        out.mkdir(parents=True, exist_ok=True)
        (out / "manifest.json").write_text(json.dumps({"format": "chute_mapper.model/1", **manifest}, indent=2) + "\n")
        return TrainRun(out, manifest)

    if algo == "cb":
        prereq = {}
        if marl_model is None:
            marl_cfg = cfg.with_overrides(episodes=cfg.cb.marl_episodes or cfg.episodes)
            run = _vdn_run(scenario, marl_cfg, EpisodeGroups(all_groups), seed, out / "marl", command, "marl", "marl", None, all_groups, all_groups, 0, progress)
            marl_model = run.path
            prereq["marl_wall_s"] = run.manifest["training"]["wall_s"]
        marl = load_model(marl_model, scenario.config.floor)
        if marl.manifest["kind"] != "vdn":
            raise ModelError(f"{marl_model} is a '{marl.manifest['kind']}' model; Algorithm 1 explores with a MARL (vdn) policy")
        res = train_cb(scenario, cfg, marl.net, seed, curves_csv=out / "cb_curves.csv", progress=progress)
        ev = evaluate_cb(scenario, cfg, res.net, marl.net, days=max(1, summary_days), seed=TEST_SEED)
        manifest = _base_manifest(scenario, cfg, seed, command, "cb", "cb")
        manifest["net"] = res.shape.to_dict()
        manifest["n_groups"] = G
        manifest["worst_case"] = cfg.worst_case
        manifest["exploration_policy"] = str(Path(marl_model))
        manifest["training"].update({"episodes": cfg.cb.episodes, "wall_s": round(res.wall_s, 3), "env_steps": res.env_steps, **prereq})
        manifest["evaluation"] = ev.to_dict()
        save_model(out, res.net, manifest)
        return TrainRun(out, manifest)

    if algo == "drmarl":
        if group_selection not in SELECTIONS:
            raise ConfigError(f"drmarl needs --group-selection, one of {', '.join(SELECTIONS)}; got {group_selection!r}")
        extra = {}
        if group_selection == "cb":
            if cb_model is None:
                cb_run = train("cb", scenario, cfg, seed, out / "prereq_cb", groups=all_groups, command=command, summary_days=summary_days, progress=progress)
                cb_model = cb_run.path
                extra["prerequisite_wall_s"] = round(cb_run.manifest["training"]["wall_s"] + cb_run.manifest["training"].get("marl_wall_s", 0.0), 3)
            cb = load_model(cb_model, scenario.config.floor)
            if cb.manifest["kind"] != "cb":
                raise ModelError(f"{cb_model} is a '{cb.manifest['kind']}' model, not a Q_CB predictor (train one with --algo cb)")
            if cb.manifest.get("n_groups") != G:
                raise ModelError(f"{cb_model} predicts {cb.manifest.get('n_groups')} groups, scenario '{scenario.name}' has {G}")
            extra["cb_model"] = str(Path(cb_model))
            selector = BanditGroups(cb.net)
        elif group_selection == "random":
            selector = RandomGroups(G, seed=[seed, 5])
        else:
            selector = ExhaustiveGroups(cfg.worst_case, cfg.gamma, reward_scale(scenario), None)
        return _vdn_run(scenario, cfg, selector, seed, out, command, f"drmarl-{group_selection}", "drmarl", group_selection, all_groups, all_groups, summary_days, progress, {**extra, **(extra_manifest or {})}, st)

    raise ConfigError(f"unknown algorithm '{algo}' (choose from {', '.join(ALGOS)})")

