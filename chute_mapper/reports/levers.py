"""Issue 10's levers on the large floor: what each did to DRMARL against the reactive rule and its tuned version.

Rebuild (trains what is not under --runs yet; about an hour on 2 cores with Ray):
    .venv/bin/python launch_scripts/private_netns.py -- .venv/bin/python -m chute_mapper.reports.levers \\
        --runs runs/levers --out docs

Every lever is trained with several seeds (DRMARL, exhaustive worst-group selection, all 21 groups); the checkpoint
of each run is chosen on validation days (sim_node.seeds.VALIDATION_SEED); the test days (``--test-seed``) are
used for nothing else. Differences to tuned reactive are paired: the same test days, seed by seed, then the mean
over seeds and its standard error. The numbers go to ``docs/learning_levers.json`` and a section of
``docs/learning_ablation.md`` (between the ``levers`` markers), which this command rewrites.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import sys
from pathlib import Path

import numpy as np

from chute_mapper.learning.learned_policy import load_policy
from chute_mapper.learning.model_io import load_model, read_manifest
from chute_mapper.learning.training.cb import evaluate_cb
from chute_mapper.learning.training.config import TrainConfig, default_train_config
from chute_mapper.mapping.baselines import ForecastStaticPolicy, ReactivePolicy, make_baseline
from chute_mapper.mapping.evaluation import evaluate
from chute_mapper.mapping.tuning import load_tuned
from chute_mapper.reports.claims import paired
from chute_mapper.reports.compute import group_rates
from chute_mapper.reports.runs import (
    SETTLED_TAIL,
    RunSet,
    good_checkpoints,
    judging_config,
    settled,
    validation_curve,
)
from chute_mapper.reports.sections import write_section
from chute_mapper.sweep.engine import SweepError, add_engine_arguments
from sim_node.scenario import Scenario
from sim_node.seeds import day_seed, policy_seed

COMMAND = (".venv/bin/python launch_scripts/private_netns.py -- .venv/bin/python -m chute_mapper.reports.levers "
           "--runs runs/levers --out docs")
START, END = "<!-- levers:start -->", "<!-- levers:end -->"
DP_COMPILED = "876b67e"  # the commit that compiled the batched DP (mapping/allocation.py)
LOCKSTEP = {"n_envs": 16, "train_every": 16, "batch_size": 256, "eval_days": 2, "eval_every": 25}
HINT = {"observation": "reactive_hint"}
WARM = {"warm_start_days": 42, "warm_start_updates": 1500, "imitation_margin": 0.005, "imitation_weight": 10.0,
        "eps_start": 0.3}
# the "+ induction rule" lever's settings, which the shipped large-floor model was trained with
RULE = {**LOCKSTEP, **WARM, "observation": "induction_hint", "demonstrator": "tuned_induction",
        "warm_start_updates": 3000, "lr": 0.001, "imitation_weight_rl": 10.0, "eps_start": 0.1, "eps_end": 0.02}
# (name, what it changes, settings over the large floor's defaults); each row adds to the one before
LEVERS: tuple[tuple[str, str, dict], ...] = (
    ("lockstep", "16 days in lockstep, one update of 256 per 16 steps, 2 validation days per group", LOCKSTEP),
    ("+ reactive_hint", "the tuned rule's proposal in the observation", {**LOCKSTEP, **HINT}),
    ("+ warm start", "imitate the tuned rule first (42 days, 1,500 updates), then explore less",
     {**LOCKSTEP, **HINT, **WARM}),
    ("+ DQfD during RL", "imitate longer (3,000 updates, lr 1e-3), keep the imitation loss on the rule's days at "
     "every update (weight 10), explore less still",
     {**LOCKSTEP, **HINT, **WARM, "warm_start_updates": 3000, "lr": 0.001, "imitation_weight_rl": 10.0,
      "eps_start": 0.1, "eps_end": 0.02}),
    ("+ induction", "the previous step's new packages per destination in the observation (floor/induction)",
     {**LOCKSTEP, **WARM, "observation": "induction", "warm_start_updates": 3000, "lr": 0.001,
      "imitation_weight_rl": 10.0, "eps_start": 0.1, "eps_end": 0.02}),
    ("+ induction rule", "imitate the tuned induction rule instead (mapping/induction_rule.py), its proposal in the "
     "observation in place of reactive's",
     RULE),
    ("+ lighter imitation", "the imitation loss during RL at weight 1 instead of 10, so RL can move further from "
     "the rule", {**RULE, "imitation_weight_rl": 1.0}),
    ("Q_CB online", "+ induction rule's settings, each step's group picked by Q_CB refitted online (Algorithm 1 "
     "first: MARL with the same settings, then Q_CB) instead of exhaustively",
     RULE),
    # the simplified floor's chute price (config.chute_price, 0.1 there) at the large floor's scale, where 120
    # destinations share 187 chutes and a destination's last chute is worth far less than on the simplified floor
    ("chute price 0.005", "+ induction rule's settings, each agent's TD reward less 0.005 per chute it takes",
     {**RULE, "chute_price": 0.005}),
    ("chute price 0.02", "+ induction rule's settings, each agent's TD reward less 0.02 per chute it takes",
     {**RULE, "chute_price": 0.02}),
    # "fewer but larger gradient updates" (issue 10): what the updates' share of training time buys; the target
    # network still follows every 200th update, so every 6,400 steps instead of 3,200
    ("fewer updates", "+ induction rule's settings, one update of 256 per 32 steps (8 sampled transitions per step "
     "instead of 16)", {**RULE, "train_every": 32}),
    ("larger batches", "+ induction rule's settings, one update of 512 per 32 steps (16 sampled transitions per "
     "step, in half as many updates)", {**RULE, "train_every": 32, "batch_size": 512}),
)
GROUP_SELECTION = {"Q_CB online": "cb_online"}  # every other lever picks the worst group exhaustively (eq. 17)


def lever_config(settings: dict, episodes: int) -> TrainConfig:
    return default_train_config("large_scale").with_overrides(episodes=episodes, **settings)


def lever_runs(runs: RunSet, episodes: int, seeds: list[int], only: list[str] | None = None
               ) -> dict[tuple[str, int], Path]:
    """The runs of every lever (or of the ``only`` ones: by name or directory), registered in ``runs``."""
    sc = Scenario.load("large_scale")
    out = {}
    for name, _, settings in LEVERS:
        slug = name.strip("+ ").replace(" ", "_")
        if only is not None and name not in only and slug not in only:
            continue
        for s in seeds:
            out[name, s] = runs("drmarl", sc, lever_config(settings, episodes), s, runs.root / slug / f"seed{s}",
                                group_selection=GROUP_SELECTION.get(name, "exhaustive"), command=f"(levers) {name}")
    return out


# (label, group selection, settings over the simplified defaults, run directory under qcb_simplified/seedK/)
JOINT_TD = {"td": "joint"}  # the simplified floor's default TD target before it became the per-agent one
QCB_METHODS: tuple[tuple[str, str, dict, str], ...] = (
    ("DRMARL (Q_CB, Algorithm 1 once), joint TD", "cb", JOINT_TD, "cb"),
    ("DRMARL (Q_CB refitted online), joint TD", "cb_online", JOINT_TD, "cb_online"),
    ("DRMARL (exhaustive), joint TD", "exhaustive", JOINT_TD, "exhaustive"),
    ("DRMARL (exhaustive), joint TD, induction observation", "exhaustive", {**JOINT_TD, "observation": "induction"},
     "exhaustive_induction"),
    ("DRMARL (Q_CB, Algorithm 1 once)", "cb", {}, "cb_per_agent"),
    ("DRMARL (Q_CB refitted online)", "cb_online", {}, "cb_online_per_agent"),
    ("DRMARL (exhaustive)", "exhaustive", {}, "exhaustive_per_agent"),
    ("DRMARL (Q_CB, Algorithm 1 once, full feedback)", "cb", {"cb": {"feedback": "full"}}, "cb_full_feedback"),
    ("DRMARL (Q_CB refitted online, full feedback)", "cb_online", {"cb": {"feedback": "full"}},
     "cb_online_full_feedback"),
    ("DRMARL (Q_CB refitted online, full feedback, probe every 2nd step)", "cb_online",
     {"cb": {"feedback": "full", "probe_every": 2}}, "cb_online_full_feedback_probe2"),
    ("DRMARL (Q_CB, Algorithm 1 once, full feedback, exploring MARL)", "cb",
     {"cb": {"feedback": "full", "action_eps_start": 1.0}}, "cb_full_feedback_explore"),
    ("DRMARL (Q_CB refitted online, full feedback, exploring MARL)", "cb_online",
     {"cb": {"feedback": "full", "action_eps_start": 1.0}}, "cb_online_full_feedback_explore"),
    # does training settle at the good policy? (the good-checkpoints column)
    ("DRMARL (exhaustive), lr 1e-4", "exhaustive", {"lr": 1e-4}, "exhaustive_lr1e-4"),
    ("DRMARL (exhaustive), target update every 1000 steps", "exhaustive", {"target_update": 1000},
     "exhaustive_target1000"),
    ("DRMARL (exhaustive), lr 3e-4, target update every 500 steps", "exhaustive",
     {"lr": 3e-4, "target_update": 500}, "exhaustive_lr3e-4_target500"),
    # the group picked for reward + gamma V(next state) (eq. 17, the large floor's worst case), not the reward alone
    ("DRMARL (exhaustive), worst case of reward + γV (eq. 17)", "exhaustive", {"worst_case": "return"},
     "exhaustive_return"),
    ("DRMARL (Q_CB, Algorithm 1 once), worst case of reward + γV (eq. 17)", "cb", {"worst_case": "return"},
     "cb_return"),
    ("DRMARL (Q_CB refitted online), worst case of reward + γV (eq. 17)", "cb_online", {"worst_case": "return"},
     "cb_online_return"),
    # group DRO over whole days instead of a per-step adversary (groups.GroupDROEpisodes)
    ("DRMARL (group DRO over days, eta 0.1)", "group_dro", {}, "group_dro"),
    ("DRMARL (group DRO over days, eta 0.01)", "group_dro", {"group_dro_eta": 0.01}, "group_dro_eta0.01"),
    # checkpoint selection among ten times the candidates: validation after every episode instead of every 10th
    ("DRMARL (exhaustive), validation every episode", "exhaustive", {"eval_every": 1}, "exhaustive_eval1"),
    ("DRMARL (Q_CB, Algorithm 1 once), validation every episode", "cb", {"eval_every": 1}, "cb_eval1"),
    ("DRMARL (Q_CB refitted online), validation every episode", "cb_online", {"eval_every": 1}, "cb_online_eval1"),
    # a constant price per chute taken in the learner's TD reward (config.chute_price): the opportunity cost of the
    # chute budget that per-agent credit gives no one; and the last checkpoint, to see whether training settles
    ("DRMARL (exhaustive), last checkpoint", "exhaustive", {"select": "final"}, "exhaustive_final"),
    ("DRMARL (exhaustive), chute price 0.03", "exhaustive", {"chute_price": 0.03}, "exhaustive_price0.03"),
    ("DRMARL (exhaustive), chute price 0.1", "exhaustive", {"chute_price": 0.1}, "exhaustive_price0.1"),
    ("DRMARL (exhaustive), chute price 0.3", "exhaustive", {"chute_price": 0.3}, "exhaustive_price0.3"),
    ("DRMARL (exhaustive), chute price 0.1, last checkpoint", "exhaustive", {"chute_price": 0.1, "select": "final"},
     "exhaustive_price0.1_final"),
    ("DRMARL (Q_CB, Algorithm 1 once), chute price 0.1", "cb", {"chute_price": 0.1}, "cb_price0.1"),
    ("DRMARL (Q_CB refitted online), chute price 0.1", "cb_online", {"chute_price": 0.1}, "cb_online_price0.1"),
    ("DRMARL (Q_CB, Algorithm 1 once, full feedback), chute price 0.1", "cb",
     {"chute_price": 0.1, "cb": {"feedback": "full"}}, "cb_full_feedback_price0.1"),
    ("DRMARL (Q_CB refitted online, full feedback), chute price 0.1", "cb_online",
     {"chute_price": 0.1, "cb": {"feedback": "full"}}, "cb_online_full_feedback_price0.1"),
    # the probes of the rows above fall on every 10th step, which on these 10-step days is each day's first step
    # only: the refit never saw the truth of a later step. Probed at random steps instead (cb.probes)
    ("DRMARL (Q_CB refitted online, full feedback, probes at random steps), chute price 0.1", "cb_online",
     {"chute_price": 0.1, "cb": {"feedback": "full", "probes": "random"}}, "cb_online_full_feedback_price0.1_random"),
    ("DRMARL (Q_CB refitted online, full feedback, probes at random steps, one in 2), chute price 0.1", "cb_online",
     {"chute_price": 0.1, "cb": {"feedback": "full", "probes": "random", "probe_every": 2}},
     "cb_online_full_feedback_price0.1_random2"),
    # the policy training ends with and the Q_CB that guided it then (the rows above keep an early checkpoint, with
    # the Q_CB of that moment)
    ("DRMARL (Q_CB refitted online, full feedback), chute price 0.1, last checkpoint", "cb_online",
     {"chute_price": 0.1, "select": "final", "cb": {"feedback": "full"}}, "cb_online_full_feedback_price0.1_final"),
    ("DRMARL (Q_CB refitted online, full feedback, probes at random steps, one in 2), chute price 0.1, "
     "last checkpoint", "cb_online",
     {"chute_price": 0.1, "select": "final", "cb": {"feedback": "full", "probes": "random", "probe_every": 2}},
     "cb_online_full_feedback_price0.1_random2_final"),
)


EXHAUSTIVE = "DRMARL (exhaustive)"
# the QCB_METHODS rows' settings over the simplified defaults (what the defaults were when the rows were measured)
QCB_BASE = {"eval_every": 10, "chute_price": 0.0, "break_ties": False}


def qcb_runs(runs: RunSet, seeds: list[int]) -> dict[tuple[str, int], Path]:
    """The simplified floor's DRMARL with Q_CB fitted once, refitted online, exhaustive, and exhaustive seeing the
    previous step's induction, per seed (defaults otherwise)."""
    # the rows compare settings where they were first measured: validation every 10th episode and no chute price
    # unless a row says otherwise (the simplified defaults took both from the rows that say so)
    sc = Scenario.load("simplified")
    base = default_train_config("simplified").with_overrides(**QCB_BASE)
    return {(slug, s): runs("drmarl", sc, _qcb_config(base, settings), s,
                            runs.root / "qcb_simplified" / f"seed{s}" / slug, group_selection=sel,
                            command=f"(levers) simplified drmarl {slug}")
            for _, sel, settings, slug in QCB_METHODS for s in seeds}


def _qcb_config(base: TrainConfig, settings: dict) -> TrainConfig:
    """``base`` with a QCB_METHODS row's settings (its ``cb`` entry replaces some of Algorithm 1's settings)."""
    rest = {k: v for k, v in settings.items() if k != "cb"}
    return base.with_overrides(**rest).with_cb(**settings.get("cb", {}))


def measure_qcb(paths: dict[tuple[str, int], Path], days: int, test_seed: int) -> dict:
    """Worst group and mean on test days per method and seed, and Q_CB's hit rate on the guided policy's states."""
    sc = Scenario.load("simplified")
    cfg = default_train_config("simplified")
    groups = list(range(len(sc.groups)))
    oracle = group_rates(evaluate(sc.floor(), ForecastStaticPolicy(sc.config.floor, sc.groups, sc.years(), "group"),
                                  groups, days, [test_seed], sc.groups.labels))
    out: dict = {"days_per_group": days, "test_seed": test_seed, "methods": {},
                 "static_own_group": {"mean": float(oracle.mean()), "worst": float(oracle.max())}}
    busiest = int(np.argmax(oracle))
    out["opening_group"] = sc.groups.labels[busiest]
    for label, sel, settings, slug in QCB_METHODS:
        rows = []
        for (s_slug, seed), p in sorted(paths.items()):
            if s_slug != slug:
                continue
            policy = load_policy(p, sc.config.floor)
            r = _rates(policy, sc, days, test_seed)
            # the chosen checkpoint's worst group on the validation days (DRMARL keeps the best one on them;
            # select: final, the last one)
            curve = validation_curve(p)[1]
            chosen = curve[-1] if settings.get("select") == "final" else min(curve)
            row = {"seed": seed, "mean": float(r.mean()), "worst": float(r.max()),
                   "validation_worst": chosen / 100, "validation_curve": [v / 100 for v in curve]}
            cb_dir = {"cb": p / "prereq_cb", "cb_online": p / "q_cb_online"}.get(sel)
            if cb_dir is not None:
                cb = load_model(cb_dir, sc.config.floor, kind="cb").net
                ev = evaluate_cb(sc, cfg, cb, policy.net, days=days, seed=test_seed)
                row["hit_rate"] = ev.argmin_hit_rate
            if settings.get("select") == "final":  # what the policy training ended with does on the hardest group
                row["opening"] = _opening(policy, sc, test_seed, busiest)
            rows.append(row)
        out["methods"][label] = {"selection": sel, "seeds": rows, "worst": _paired([r["worst"] for r in rows]),
                                 "mean": _paired([r["mean"] for r in rows]),
                                 "reference": qcb_reference(sel, settings)}
    out["eval_every"] = QCB_BASE["eval_every"]  # the rows' cadence unless they say otherwise (not the default's)
    count_good_checkpoints(out)
    for m in out["methods"].values():  # each against its reference (qcb_reference), seed by seed
        ex = {r["seed"]: r["worst"] for r in out["methods"][m["reference"]]["seeds"]}
        m["worst_minus_exhaustive"] = _paired([r["worst"] - ex[r["seed"]] for r in m["seeds"] if r["seed"] in ex])
    return out


def qcb_reference(selection: str, settings: dict) -> str:
    """What a QCB_METHODS row is compared with, seed by seed: a Q_CB row with exhaustive selection under the same
    settings (Algorithm 1's own aside), an exhaustive row with the default exhaustive one."""
    if selection != "exhaustive":
        rest = {k: v for k, v in settings.items() if k != "cb"}
        for label, sel, other, _ in QCB_METHODS:
            if sel == "exhaustive" and other == rest:
                return label
    return EXHAUSTIVE


def count_good_checkpoints(q: dict) -> None:
    """How often training sits at a good policy: per run, its validation checkpoints whose worst group is at most
    1 point above the best validation worst group any run of ``q`` reaches (checkpoint selection keeps the best)."""
    runs = [r for m in q["methods"].values() for r in m["seeds"]]
    best, good = good_checkpoints([r["validation_curve"] for r in runs], 0.01)
    q["good_checkpoint_threshold"] = best + 0.01
    for r, n in zip(runs, good, strict=True):
        r["good_checkpoints"], r["checkpoints"] = n, len(r["validation_curve"])
        r["settled"] = settled(r["validation_curve"], q["good_checkpoint_threshold"])


def _opening(policy, sc: Scenario, seed: int, group: int, steps: int = 2) -> list[list[int]]:
    """The destinations (0-based) given a chute at each of a test day's first ``steps`` steps, in ``group``."""
    floor = sc.floor()
    obs = floor.reset(day_seed(seed, 0), group)
    policy.reset(policy_seed(seed, 0), group=group)
    out = []
    for step in range(steps):
        a = policy.act(obs)
        out.append([int(i) for i in np.repeat(np.arange(a.size), a)])
        policy.observe_induction(step, floor.step(a).arrivals)
        obs = floor.observe()
    return out


def qcb_markdown(q: dict) -> list[str]:
    oracle = q.get("static_own_group")
    L = ["", "### Q_CB on the states that matter (simplified floor)", "",
         "DRMARL with the simplified floor's default settings (the per-agent TD target), but no chute price, "
         "validation after every 10th episode and the first of equal checkpoints kept unless a row says otherwise, "
         "and, marked 'joint TD', with "
         f"the earlier default (the joint target, double DQN); {len(next(iter(q['methods'].values()))['seeds'])} "
         f"training seeds; tested on {q['days_per_group']} day(s) per group of seed {q['test_seed']}. The hit rate "
         "is the share of test-day steps on which argmin Q_CB is the true worst group, on the states of the policy "
         "Q_CB guided (for the online refit: the Q_CB of the selected checkpoint's moment, kept with it; with 'last "
         "checkpoint', the Q_CB and the policy training ended with). A Q_CB row is compared with exhaustive "
         "selection under the same settings, an exhaustive row with the default exhaustive one."
         + (f" The static plan made for the day's own group (an oracle: it knows the group) reaches a worst group of "
            f"{100 * oracle['worst']:.2f} % (mean {100 * oracle['mean']:.2f} %) on these days." if oracle else "")
         + (f" 'Good checkpoints' counts, per seed, the validation checkpoints (every {q['eval_every']} episodes) "
            "whose worst group is at most 1 point above the best any run here reaches (so at most "
            f"{100 * q['good_checkpoint_threshold']:.2f} %; rows that validate after every episode have ten times "
            "the checkpoints): how often training sits at a good policy. Checkpoint "
            "selection keeps the best checkpoint, so one good one is enough." if "good_checkpoint_threshold" in q
            else ""), "",
         "| method | validation: worst group min–max | good checkpoints per seed | mean | worst group | "
         "worst group min–max over seeds | worst − its exhaustive reference (paired) | "
         "Q_CB hit rate on its policy's states |",
         "|---|---|---|---|---|---|---|---|"]
    for label, m in q["methods"].items():
        w = [r["worst"] for r in m["seeds"]]
        v = [r["validation_worst"] for r in m["seeds"] if "validation_worst" in r]
        val = f"{100 * min(v):.2f}–{100 * max(v):.2f}" if v else ""
        hits = [r["hit_rate"] for r in m["seeds"] if "hit_rate" in r]
        hit = f"{100 * np.mean(hits):.0f} % ({', '.join(f'{100 * h:.0f}' for h in hits)})" if hits else ""
        good = ", ".join(f"{r['good_checkpoints']}/{r['checkpoints']}" for r in m["seeds"] if "checkpoints" in r)
        L.append(f"| {label} | {val} | {good} | {100 * m['mean']['mean']:.2f} | {100 * m['worst']['mean']:.2f} | "
                 f"{100 * min(w):.2f}–{100 * max(w):.2f} | {_pm(m['worst_minus_exhaustive'])} | {hit} |")
    return (L + ([""] + _qcb_goal(q) if oracle else []) + ([""] + _settling(q) if "good_checkpoint_threshold" in q
                                                          else []) + _openings(q))


def _openings(q: dict) -> list[str]:
    """The last-checkpoint rows' opening chutes per seed: what the poor and the good plan differ in."""
    rows = [(label, r) for label, m in q["methods"].items() for r in m["seeds"] if "opening" in r]
    if not rows:
        return []

    def dests(d: list[int]) -> str:
        return ", ".join(str(i + 1) for i in d) or "none"

    L = ["", f"Where the plans part: the chutes the last checkpoint gives on test day 0 of group {q['opening_group']} "
         "(where the oracle's recirculation is highest), by destination (1-based; a destination listed twice gets two "
         "chutes).", "", "| method | seed | step 0 | step 1 | worst group (test) |", "|---|---|---|---|---|"]
    for label, r in rows:
        L.append(f"| {label} | {r['seed']} | {dests(r['opening'][0])} | {dests(r['opening'][1])} | "
                 f"{100 * r['worst']:.2f} |")
    return L


def _settling(q: dict) -> list[str]:
    """Whether any method makes training settle at a good policy, from the good-checkpoint counts."""
    runs = [r for m in q["methods"].values() for r in m["seeds"]]
    good, total = sum(r["good_checkpoints"] for r in runs), sum(r["checkpoints"] for r in runs)
    most = max(runs, key=lambda r: r["good_checkpoints"] / r["checkpoints"])
    some = sum(r["good_checkpoints"] > 0 for r in runs)
    near = 100 * q["static_own_group"]["worst"] + 1.0
    agree = sum((r["good_checkpoints"] > 0) == (100 * r["worst"] <= near) for r in runs)
    settled = {label: sum(r["settled"] for r in m["seeds"]) for label, m in q["methods"].items()}
    where = "; ".join(f"{label}: {n} of {len(q['methods'][label]['seeds'])}" for label, n in settled.items() if n)
    return [f"How often training sits at a good policy: {good} of {total} validation checkpoints "
            f"({100 * good / total:.0f} %) over all {len(runs)} runs, at most {most['good_checkpoints']} of "
            f"{most['checkpoints']} in one run; {some} runs have at least one. In {agree} of the {len(runs)} runs the "
            f"test days' worst group is within 1 point of the oracle's ({near:.2f} % or less) exactly when the run has "
            f"a good checkpoint. Runs that settle (their last {SETTLED_TAIL} validation checkpoints all good), by "
            f"method: {where or 'none'}; every other method meets the goal above only where checkpoint selection "
            "found a good checkpoint on every seed."]


def _qcb_goal(q: dict) -> list[str]:
    """Issue 10's simplified-floor goal per method: worst group within 1 point of the oracle's, spread under 2."""
    best = 100 * q["static_own_group"]["worst"]
    met, missed = [], []
    for label, m in q["methods"].items():
        w = [100 * r["worst"] for r in m["seeds"]]
        ok = np.mean(w) - best <= 1.0 and max(w) - min(w) < 2.0
        (met if ok else missed).append(f"{label} ({np.mean(w):.2f} %, spread {max(w) - min(w):.2f})")
    return [f"Issue 10's goal here (worst group within 1 point of the oracle's {best:.2f} %, seed-to-seed spread "
            "under 2 points) is met by: " + ("; ".join(met) if met else "none") + ". Not met by: "
            + ("; ".join(missed) if missed else "none") + "."]


def _hit_rate(run: Path, policy, sc: Scenario, days: int, seed: int) -> float | None:
    """For a run whose Q_CB was refitted online: the share of test-day steps on which argmin Q_CB is the true worst
    group, on the states of the policy it guided (None for other runs)."""
    if not (run / "q_cb_online" / "manifest.json").is_file():
        return None
    cb = load_model(run / "q_cb_online", sc.config.floor, kind="cb").net
    cfg = judging_config(sc.name, run, policy.observation.name)
    return evaluate_cb(sc, cfg, cb, policy.net, days=days, seed=seed).argmin_hit_rate


def _rates(policy, sc: Scenario, days: int, seed: int) -> np.ndarray:
    """(groups,) mean recirculation rate per group on the test days."""
    return group_rates(evaluate(sc.floor(), policy, list(range(len(sc.groups))), days, [seed], sc.groups.labels))


def _paired(x: list[float]) -> dict:
    """Seed-by-seed differences (already paired): their mean and standard error (claims.paired), and the values."""
    a = np.asarray(x, dtype=float)
    mean, se = paired(a, np.zeros_like(a))
    return {"mean": mean, "se": se, "values": [float(v) for v in a]}


def measure(paths: dict[tuple[str, int], Path], days: int, test_seed: int, before: Path | None = None) -> dict:
    """Test every run and both rules on the same days; per lever the seeds' figures and the paired differences.
    ``before``: a model trained the sequential way (the report's DRMARL), tested on the same days for reference."""
    sc = Scenario.load("large_scale")
    fcfg = sc.config.floor
    plain = _rates(ReactivePolicy(fcfg), sc, days, test_seed)
    tuned = _rates(ReactivePolicy(fcfg, load_tuned(sc.name), name="reactive (tuned)"), sc, days, test_seed)
    induction = _rates(make_baseline("tuned_induction", fcfg, scenario=sc.name), sc, days, test_seed)
    out = {"days_per_group": days, "test_seed": test_seed, "groups": sc.groups.labels,
           "reactive": {"mean": float(plain.mean()), "worst": float(plain.max()), "by_group": plain.tolist()},
           "tuned_reactive": {"mean": float(tuned.mean()), "worst": float(tuned.max()), "by_group": tuned.tolist()},
           "tuned_induction": {"mean": float(induction.mean()), "worst": float(induction.max()),
                               "by_group": induction.tolist()},
           "levers": {}}
    if before is not None and (before / "manifest.json").is_file():
        b = _rates(load_policy(before, fcfg), sc, days, test_seed)
        out["before"] = {"path": str(before), "mean": float(b.mean()), "worst": float(b.max()),
                         "no_worse_than_tuned": int((b <= tuned + 1e-12).sum()),
                         "wall_s": read_manifest(before).training.wall_s}
    for name, what, settings in LEVERS:
        per_seed = []
        for (lever, seed), p in sorted(paths.items()):
            if lever != name:
                continue
            policy = load_policy(p, fcfg)
            r = _rates(policy, sc, days, test_seed)
            m = read_manifest(p)
            hit = _hit_rate(p, policy, sc, days, test_seed)
            per_seed.append({"seed": seed, "mean": float(r.mean()), "worst": float(r.max()),
                             **({"hit_rate": hit} if hit is not None else {}),
                             "worst_group": int(r.argmax()) + 1, "by_group": r.tolist(),
                             "no_worse_than_tuned": int((r <= tuned + 1e-12).sum()),
                             "no_worse_than_tuned_induction": int((r <= induction + 1e-12).sum()),
                             "selected_episode": m.training.extra.get("selected_episode"),
                             "warm_start_validation": m.training.extra.get("warm_start_validation"),
                             "wall_s": m.training.wall_s, "git_commit": _commit(m)})
        out["levers"][name] = {
            "what": what, "settings": settings, "seeds": per_seed,
            "mean": _paired([s["mean"] for s in per_seed]), "worst": _paired([s["worst"] for s in per_seed]),
            "mean_minus_tuned": _paired([s["mean"] - out["tuned_reactive"]["mean"] for s in per_seed]),
            "worst_minus_tuned": _paired([s["worst"] - out["tuned_reactive"]["worst"] for s in per_seed]),
            "mean_minus_tuned_induction": _paired([s["mean"] - out["tuned_induction"]["mean"] for s in per_seed]),
            "worst_minus_tuned_induction": _paired([s["worst"] - out["tuned_induction"]["worst"] for s in per_seed]),
        }
    return out


def _commit(manifest) -> str | None:
    return (manifest.extra.get("code_version") or {}).get("git_commit")


def _pm(d: dict, scale: float = 100.0) -> str:
    return f"{scale * d['mean']:+.2f} ± {scale * d['se']:.2f}" if np.isfinite(d["se"]) else f"{scale * d['mean']:+.2f}"


def markdown(m: dict, episodes: int, q: dict | None = None) -> list[str]:
    tr, rr, bf, ti = m["tuned_reactive"], m["reactive"], m.get("before"), m.get("tuned_induction")
    L = [START, "## Issue 10's levers on the large floor", "",
         f"Generated by `{COMMAND}` ({dt.date.today().isoformat()}); numbers in `docs/learning_levers.json`. "
         f"DRMARL (exhaustive worst-group selection, eq. 17) on all 21 groups, {episodes} episodes per run, "
         f"checkpoint chosen on validation days; tested on {m['days_per_group']} day(s) per group of test seed "
         f"{m['test_seed']} (never used in training or selection). Recirculation rate %; ± is the standard error "
         "over training seeds of the paired difference (same test days).", "",
         f"Reactive: mean {100 * rr['mean']:.2f}, worst group {100 * rr['worst']:.2f}. "
         f"Tuned reactive: mean {100 * tr['mean']:.2f}, worst group {100 * tr['worst']:.2f}."
         + (f" Tuned induction rule (mapping/induction_rule.py: chutes from the previous step's new packages, the "
            f"input the induction observations add): mean {100 * ti['mean']:.2f}, worst group "
            f"{100 * ti['worst']:.2f}." if ti else "")
         + (f" Before these levers, `{bf['path']}` (the report's DRMARL with Q_CB: one seed, sequential days, "
            f"the paper's observation, {bf['wall_s']:.0f} s of training): mean {100 * bf['mean']:.2f}, "
            f"worst group {100 * bf['worst']:.2f}, no worse than tuned on {bf['no_worse_than_tuned']} of 21 groups."
            if bf else ""), "",
         "| lever (cumulative) | what | seeds | mean | worst group | mean − tuned | worst − tuned | "
         "groups no worse than tuned (of 21) | mean − tuned induction | worst − tuned induction | "
         "groups no worse than tuned induction | training s | trained at |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, lv in m["levers"].items():
        seeds = lv["seeds"]
        if not seeds:
            continue
        nw = "/".join(str(s["no_worse_than_tuned"]) for s in seeds)
        nwi = "/".join(str(s.get("no_worse_than_tuned_induction", "–")) for s in seeds)
        wall = np.mean([s["wall_s"] for s in seeds])
        mi, wi = lv.get("mean_minus_tuned_induction"), lv.get("worst_minus_tuned_induction")
        hits = [s["hit_rate"] for s in seeds if "hit_rate" in s]
        commits = "/".join(sorted({(s.get("git_commit") or "?")[:7] for s in seeds}))
        what = lv["what"] + (f" (Q_CB names the worst group at {100 * np.mean(hits):.0f} % of test-day steps: "
                             f"{', '.join(f'{100 * h:.0f}' for h in hits)})" if hits else "")
        L.append(f"| {name} | {what} | {len(seeds)} | {100 * lv['mean']['mean']:.2f} | "
                 f"{100 * lv['worst']['mean']:.2f} | {_pm(lv['mean_minus_tuned'])} | {_pm(lv['worst_minus_tuned'])} | "
                 f"{nw} | {_pm(mi) if mi else '–'} | {_pm(wi) if wi else '–'} | {nwi} | {wall:.0f} | {commits} |")
    L += ["", "Training s: each run's wall time, two runs at a time on the 2 cores. *Trained at*: the commit of each "
          f"lever's runs. The TD target's DP was compiled at {DP_COMPILED} (an update of 256 about half as long, "
          "docs/learning.md), so training times compare only between rows trained on the same side of it; the DP's "
          "results are the same on both sides.", "", _verdict(m)]
    if q:
        L += qcb_markdown(q)
    L += ["", END]
    return L


def _verdict(m: dict) -> str:
    """Which wins, in one sentence per lever, from the paired differences (2 standard errors)."""
    out = []
    for name, lv in m["levers"].items():
        if not lv["seeds"]:
            continue
        parts = []
        for key, label, rule in (("mean_minus_tuned", "mean", "tuned reactive"),
                                 ("worst_minus_tuned", "worst group", "tuned reactive"),
                                 ("mean_minus_tuned_induction", "mean", "the tuned induction rule"),
                                 ("worst_minus_tuned_induction", "worst group", "the tuned induction rule")):
            d = lv.get(key)
            if d is None:
                continue
            sure = np.isfinite(d["se"]) and abs(d["mean"]) > 2 * d["se"]
            word = ("beats" if d["mean"] < 0 else "loses to") if sure else "is not distinguishable from"
            parts.append(f"on the {label} it {word} {rule}")
        out.append(f"**{name}**: " + "; ".join(parts) + ".")
    return " ".join(out)


def write(m: dict, episodes: int, out: Path, q: dict | None = None) -> None:
    (out / "learning_levers.json").write_text(json.dumps({"episodes": episodes, **m, "qcb": q}, indent=1) + "\n")
    write_section(out / "learning_ablation.md", START, END, "\n".join(markdown(m, episodes, q)),
                  "# Learner settings: the measurements behind them")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", default="runs/levers")
    p.add_argument("--out", default="docs")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seeds", default="0,1,2", help="training seeds, comma-separated (default 0,1,2)")
    p.add_argument("--days", type=int, default=2, help="test days per group (default 2)")
    p.add_argument("--test-seed", type=int, default=901)
    p.add_argument("--before", default="runs/report/large_scale/seed_0/drmarl_cb",
                   help="a model trained the sequential way, tested on the same days for reference (skipped if absent)")
    p.add_argument("--qcb-seeds", default="0,1,2,3,4", help="simplified-floor seeds of the Q_CB comparison ('' : none)")
    p.add_argument("--train-only", metavar="LEVER", action="append",
                   help="train this lever's runs (its name or directory, e.g. induction_rule; repeatable) and stop: "
                        "no measurement, nothing written to --out")
    add_engine_arguments(p)
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    runs = RunSet(Path(args.runs))
    known = [n for n, _, _ in LEVERS] + [n.strip("+ ").replace(" ", "_") for n, _, _ in LEVERS]
    unknown = sorted(set(args.train_only or []) - set(known))
    if unknown:
        print(f"levers: error: --train-only {unknown[0]!r} is no lever (the levers: "
              f"{', '.join(known[len(LEVERS):])})", file=sys.stderr)
        return 2
    paths = lever_runs(runs, args.episodes, seeds, args.train_only)
    qcb_seeds = [int(s) for s in args.qcb_seeds.split(",") if s]
    qpaths = qcb_runs(runs, qcb_seeds) if qcb_seeds and not args.train_only else {}
    try:
        runs.sweep("serial" if args.serial else "ray", args.ray_address, retrain=False, num_cpus=args.ray_cpus)
    except SweepError as exc:
        print(f"levers: error: {exc}", file=sys.stderr)
        return 1
    if args.train_only:
        print(f"trained {len(paths)} run(s) of {', '.join(args.train_only)} under {runs.root}")
        return 0
    m = measure(paths, args.days, args.test_seed, Path(args.before) if args.before else None)
    q = measure_qcb(qpaths, args.days, args.test_seed) if qpaths else None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write(m, args.episodes, out, q)
    print(f"wrote {out / 'learning_ablation.md'} and {out / 'learning_levers.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
