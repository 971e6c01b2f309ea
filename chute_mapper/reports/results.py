"""docs/results.md: the paper's tables and figures reproduced on our simulator, side by side with the paper's.

Rebuild everything (trains every method; hours on a 2-core machine):
    .venv/bin/python -m chute_mapper.reports.results --runs runs/report --out docs
Training runs are kept under --runs and reused when their model directory is complete, so an interrupted
build continues where it stopped (--retrain forces new ones). --plan quick is a small end-to-end run.
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim_node.induction import GroupSet
from sim_node.scenario import Scenario

from chute_mapper.mapping.baselines import ForecastStaticPolicy, ReactivePolicy
from chute_mapper.mapping.evaluation import GroupResult, evaluate, summarise
from chute_mapper.learning.learned_policy import GroupSpecificPolicy, VDNPolicy, load_policy
from chute_mapper.learning.model_io import load_model, read_manifest
from chute_mapper.reports.plots import bars_by_group, lines
from chute_mapper.learning.training.cb import evaluate_cb
from chute_mapper.learning.training.config import default_train_config
from chute_mapper.learning.training.train import train

COMMAND = ".venv/bin/python -m chute_mapper.reports.results --runs runs/report --out docs"


@dataclass(frozen=True)
class Plan:
    """How much to train and test: the full plan is the paper's episode counts."""

    name: str
    simplified_episodes: int
    simplified_cb_episodes: int
    simplified_seeds: tuple[int, ...]
    large_episodes: int
    large_cb_episodes: int
    large_group_specific_groups: tuple[int, ...]  # 1-based: one per year and group 20 (the paper's Fig. 10)
    large_seeds: tuple[int, ...]
    test_days_simplified: int
    test_days_large: int
    cb_eval_days: int


PLANS = {
    "full": Plan("full", 300, 300, (0, 1, 2, 3, 4), 200, 40, (1, 7, 13, 20), (0,), 5, 2, 3),
    "quick": Plan("quick", 20, 10, (0,), 3, 2, (1, 20), (0,), 1, 1, 1),
}

# The paper's numbers, typed from the paper (Tables 1-3); everything else in the document is measured.
PAPER_TABLE1 = {
    "MARL": ("2.16% ± 2.35%", "11740.98", "259.02"),
    "DRMARL (random)": ("1.56% ± 1.45%", "11812.77", "187.23"),
    "DRMARL (with Q_CB)": ("0.56% ± 0.18%", "11932.21", "67.79"),
    "DRMARL (exhaustive)": ("0.55% ± 0.13%", "11933.68", "66.32"),
    "MARL (group-specific)": ("0.53% ± 0.14%", "11936.60", "63.40"),
}
PAPER_TABLE2 = {"DRMARL": (79.97, 5.62, 33.64), "MARL (group-specific)": (85.42, 9.80, 40.50)}
PAPER_TABLE3 = [
    (94.75, 31.66, 94.21), (93.19, 23.47, 92.55), (94.62, 35.69, 94.26), (93.85, 25.94, 93.85), (95.90, 19.50, 95.67),
    (90.47, 5.79, 90.44), (91.27, 5.24, 91.11), (77.22, 4.13, 77.22), (83.34, 2.49, 83.34), (85.12, 5.07, 85.12),
    (92.85, 6.97, 92.82), (84.22, 4.54, 84.59), (83.14, 15.89, 81.57), (85.53, 4.17, 86.04), (83.63, 5.51, 83.58),
    (84.24, 5.52, 84.19), (34.18, -0.99, 36.71), (57.04, -5.85, 62.34), (75.78, 4.47, 75.73), (66.59, 9.85, 64.18),
    (75.07, 5.64, 75.83),
]


def _done(path: Path) -> bool:
    try:
        read_manifest(path)
        return True
    except Exception:  # noqa: BLE001 - anything unreadable is simply trained again
        return False


class BuildLog:
    """Progress lines to stdout and <runs>/report.log, and the training time behind every run the build used."""

    def __init__(self, path: Path):
        self.path = path
        self.training_s: list[float] = []
        self.reused = 0

    def __call__(self, msg: str) -> None:
        line = f"{dt.datetime.now().isoformat(timespec='seconds')} {msg}"
        print(line, flush=True)
        with open(self.path, "a") as fh:
            fh.write(line + "\n")


def _train(algo, scenario, cfg, seed, out: Path, retrain: bool, log: BuildLog, **kw) -> Path:
    out = _train_or_reuse(algo, scenario, cfg, seed, out, retrain, log, **kw)
    log.training_s.append(_wall(out))
    return out


def _train_or_reuse(algo, scenario, cfg, seed, out: Path, retrain: bool, log: BuildLog, **kw) -> Path:
    if _done(out) and not retrain:
        log(f"reuse {out}")
        log.reused += 1
        return out
    t0 = time.time()
    flags = {"group_selection": kw.get("group_selection"), "marl_model": kw.get("marl_model"), "cb_model": kw.get("cb_model")}
    if "groups" in kw:
        flags["groups"] = ",".join(str(g + 1) for g in kw["groups"])
    cmd = f"chute-mapper train --algo {algo} --scenario {scenario.name} --seed {seed} --episodes {cfg.episodes} --out {out} " + " ".join(
        f"--{k.replace('_', '-')} {v}" for k, v in flags.items() if v
    )
    train(algo, scenario, cfg, seed, out, command=cmd.strip(), progress=False, summary_days=0 if algo != "cb" else 1, **kw)
    log(f"trained {out} in {time.time() - t0:.0f} s")
    return out


def _wall(path: Path) -> float:
    m = read_manifest(path)["training"]
    return float(m.get("wall_s", 0.0)) + float(m.get("prerequisite_wall_s", 0.0))


def _curve(path: Path) -> tuple[list[float], list[float]]:
    xs, ys = [], []
    with open(path / "curves.csv") as fh:
        for row in csv.DictReader(fh):
            if row["eval_worst_recirculation_rate"]:
                xs.append(float(row["wall_s"]))
                ys.append(100 * float(row["eval_worst_recirculation_rate"]))
    return xs, ys


def _rates(results: list[GroupResult]) -> np.ndarray:
    return np.array([r.mean("recirculation_rate") for r in results])


# ---------------------------------------------------------------------------------------------- simplified
def simplified_section(plan: Plan, runs: Path, out: Path, retrain: bool, log) -> list[str]:
    sc = Scenario.load("simplified")
    base = default_train_config("simplified").with_overrides(episodes=plan.simplified_episodes).with_cb(episodes=plan.simplified_cb_episodes)
    G = len(sc.groups)
    floor = sc.floor()
    methods = ("MARL", "DRMARL (random)", "DRMARL (with Q_CB)", "DRMARL (exhaustive)", "MARL (group-specific)")
    per_seed: dict[str, list[np.ndarray]] = {m: [] for m in methods}
    metrics: dict[str, list[dict]] = {m: [] for m in methods}
    walls: dict[str, list[float]] = {m: [] for m in methods}
    sim_steps: dict[str, list[int]] = {m: [] for m in methods}
    cb_evals, cb_evals_own = [], []  # Q_CB on the MARL policy's trajectories, and on DRMARL's own
    root = runs / "simplified"
    for seed in plan.simplified_seeds:
        d = root / f"seed_{seed}"
        # DRMARL with Q_CB trains its own prerequisites (MARL on all groups, then Q_CB), exactly as
        # `chute-mapper train --algo drmarl --group-selection cb` does; that MARL policy is the MARL row
        drcb = _train("drmarl", sc, base, seed, d / "drmarl_cb", retrain, log, group_selection="cb")
        cbm = drcb / "prereq_cb"
        marl = cbm / "marl"
        paths = {
            "MARL": marl,
            "DRMARL (random)": _train("drmarl", sc, base, seed, d / "drmarl_random", retrain, log, group_selection="random"),
            "DRMARL (with Q_CB)": drcb,
            "DRMARL (exhaustive)": _train("drmarl", sc, base, seed, d / "drmarl_exhaustive", retrain, log, group_selection="exhaustive"),
            "MARL (group-specific)": _train("group-marl", sc, base, seed, d / "group_specific", retrain, log),
        }
        for m, p in paths.items():
            pol = load_policy(p, sc.config.floor)
            res = evaluate(floor, pol, list(range(G)), plan.test_days_simplified, [0], sc.groups.labels)
            per_seed[m].append(_rates(res))
            metrics[m].append({k: np.mean([r.mean(k) for r in res]) for k in ("throughput", "recirculation_amount")})
            walls[m].append(_wall(p))  # DRMARL with Q_CB: includes its MARL exploration policy and Q_CB
            if m != "MARL (group-specific)":
                sim_steps[m].append(int(read_manifest(p)["training"]["simulated_steps"]))
        cb_net, marl_net = load_model(cbm, sc.config.floor).net, load_model(marl, sc.config.floor).net
        cb_evals.append(evaluate_cb(sc, base, cb_net, marl_net, plan.cb_eval_days, seed=0))
        cb_evals_own.append(evaluate_cb(sc, base, cb_net, load_model(drcb, sc.config.floor).net, plan.cb_eval_days, seed=0, value_net=marl_net))
    baselines = {
        "static (own group's forecast)": ForecastStaticPolicy(sc.config.floor, sc.groups, sc.years(), "group"),
        "static (mixture forecast)": ForecastStaticPolicy(sc.config.floor, sc.groups, sc.years(), "mixture"),
        "reactive": ReactivePolicy(sc.config.floor),
    }
    base_res = {n: evaluate(floor, p, list(range(G)), plan.test_days_simplified, [0], sc.groups.labels) for n, p in baselines.items()}

    seeds = list(plan.simplified_seeds)
    L = [
        "## Simplified floor (Section 5.1, Table 1)",
        "",
        f"{len(seeds)} training seed(s) ({', '.join(map(str, seeds))}), {plan.simplified_episodes} episodes each (Q_CB: "
        f"{plan.simplified_cb_episodes} episodes); each policy tested on {plan.test_days_simplified} day(s) per group "
        "(test seed 0, days never used in training). Rates are in %; 'mean ± std' is over the 9 groups of the "
        "seed-averaged per-group rates; 'worst' is the worst group, averaged over seeds (± std over seeds).",
        "",
        "| policy | recirculation rate | throughput | recirculation amount | worst group | paper: rate | paper: throughput | paper: amount |",
        "|---|---|---|---|---|---|---|---|",
    ]
    summary = {}
    for m in methods:
        rates = np.mean(per_seed[m], axis=0)
        worst_by_seed = [100 * r.max() for r in per_seed[m]]
        thr = np.mean([x["throughput"] for x in metrics[m]])
        amt = np.mean([x["recirculation_amount"] for x in metrics[m]])
        summary[m] = {"mean": 100 * rates.mean(), "worst": float(np.mean(worst_by_seed)), "worst_std": float(np.std(worst_by_seed)), "per_group": 100 * rates}
        pr = PAPER_TABLE1[m]
        L.append(
            f"| {m} | {100 * rates.mean():.2f}% ± {100 * rates.std():.2f}% | {thr:.1f} | {amt:.1f} | "
            f"{np.mean(worst_by_seed):.2f}% ± {np.std(worst_by_seed):.2f}% | {pr[0]} | {pr[1]} | {pr[2]} |"
        )
    for n, res in base_res.items():
        r = _rates(res)
        thr = np.mean([x.mean("throughput") for x in res])
        amt = np.mean([x.mean("recirculation_amount") for x in res])
        summary[n] = {"mean": 100 * r.mean(), "worst": 100 * r.max(), "per_group": 100 * r}
        L.append(f"| {n} | {100 * r.mean():.2f}% ± {100 * r.std():.2f}% | {thr:.1f} | {amt:.1f} | {100 * r.max():.2f}% | | | |")
    L += ["", "Per group (recirculation rate %, seed-averaged):", ""]
    names = list(summary)
    L.append("| group | " + " | ".join(names) + " |")
    L.append("|---|" + "---|" * len(names))
    for g in range(G):
        L.append(f"| {g + 1} ({sc.groups.labels[g]}) | " + " | ".join(f"{summary[n]['per_group'][g]:.2f}" for n in names) + " |")
    bars_by_group({n: list(summary[n]["per_group"]) for n in names}, list(range(1, G + 1)), "recirculation rate (%)", "simplified floor: recirculation rate by group", out / "results_simplified_groups.png")
    L += ["", "![simplified: recirculation by group](results_simplified_groups.png)", ""]
    # training time and convergence (Fig. 5)
    L += [
        "### Training time and convergence (Fig. 5 analog)",
        "",
        "Wall time on this machine (mean over seeds; DRMARL with Q_CB includes training its MARL exploration "
        "policy and Q_CB). 'Simulated steps' counts single-group floor steps: exhaustive search simulates every "
        "group at every step, which is what makes it expensive when the simulator is (the paper's is); ours "
        "advances all groups in one batched numpy step, so its wall time grows far less than its simulated steps.",
        "",
        "| method | wall time (s) | simulated steps | paper |",
        "|---|---|---|---|",
    ]
    paper_t = {"DRMARL (with Q_CB)": "< 300 s", "DRMARL (exhaustive)": ">= 2,900 s"}
    for m in methods:
        ss = f"{np.mean(sim_steps[m]):.0f}" if sim_steps[m] else "9 x (one MARL run)"
        L.append(f"| {m} | {np.mean(walls[m]):.1f} ± {np.std(walls[m]):.1f} | {ss} | {paper_t.get(m, '')} |")
    first = root / f"seed_{seeds[0]}"
    curves = {m: _curve(p) for m, p in (("MARL", first / "drmarl_cb" / "prereq_cb" / "marl"), ("DRMARL (random)", first / "drmarl_random"), ("DRMARL (with Q_CB)", first / "drmarl_cb"), ("DRMARL (exhaustive)", first / "drmarl_exhaustive"))}
    lines(curves, "training wall time (s)", "worst-group recirculation (%)", f"simplified: validation worst group during training (seed {seeds[0]})", out / "results_simplified_convergence.png")
    L += ["", "![simplified: convergence](results_simplified_convergence.png)", ""]
    # Q_CB (Fig. 7 / 9 analog)
    ev = cb_evals
    L += [
        "### Q_CB prediction (Fig. 7 analog)",
        "",
        f"Q_CB against the truth on {plan.cb_eval_days} test day(s) per seed, every step and every group (the truth "
        "from the batched step), errors in % of a step's packages:",
        "",
        "| seed | mean abs error | worst-group abs error | worst group found | regret of its pick | regret of a random pick |",
        "|---|---|---|---|---|---|",
    ]
    for s, e in zip(seeds, ev):
        L.append(f"| {s} | {e.abs_error_pct:.2f} | {e.max_abs_error_pct:.2f} | {100 * e.argmin_hit_rate:.0f}% | {e.regret_pct:.2f} | {e.random_regret_pct:.2f} |")
    cbc = {}
    with open(root / f"seed_{seeds[0]}" / "drmarl_cb" / "prereq_cb" / "cb_curves.csv") as fh:
        rows = list(csv.DictReader(fh))
    cbc["abs error of the chosen group"] = ([int(r["episode"]) for r in rows], [float(r["abs_error_pct"]) for r in rows])
    lines(cbc, "Q_CB training episode", "abs error (% of a step's packages)", "simplified: Q_CB training error", out / "results_simplified_cb.png")
    L += ["", "![simplified: Q_CB training](results_simplified_cb.png)", ""]
    L += _claims_simplified(summary, walls)
    split = [(float(read_manifest(root / f"seed_{s}" / "drmarl_cb")["training"]["wall_s"]),
              float(read_manifest(root / f"seed_{s}" / "drmarl_cb")["training"].get("prerequisite_wall_s", 0.0))) for s in seeds]
    L += _analysis_simplified(per_seed, walls, split, cb_evals, cb_evals_own, seeds, summary["static (own group's forecast)"]["worst"])
    return L


def _paired(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Mean of a - b over seeds and its standard error (nan with one seed)."""
    d = np.asarray(a, float) - np.asarray(b, float)
    return float(d.mean()), float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else float("nan")


def _resolved(mean: float, se: float) -> str:
    if not np.isfinite(se):
        return "one seed: not tested"
    return "resolved (beyond 2 standard errors)" if abs(mean) > 2 * se else "not resolved (within 2 standard errors: seed noise)"


def _analysis_simplified(per_seed: dict, walls: dict, split: list[tuple[float, float]], cb_evals: list, cb_evals_own: list,
                         seeds: list[int], optimum: float) -> list[str]:
    """Why the claims that fail here fail: measured per seed, with the spread that decides them."""
    learners = ("MARL", "DRMARL (random)", "DRMARL (with Q_CB)", "DRMARL (exhaustive)")
    W = {m: np.array([100 * r.max() for r in per_seed[m]]) for m in learners}
    arg = {m: [int(np.argmax(r)) + 1 for r in per_seed[m]] for m in learners}
    L = ["### Analysis", "",
         "Worst-group recirculation rate (%) of each training seed, the worst group in parentheses, and how often that "
         "seed's Q_CB names the true worst group on the MARL policy's trajectories (the contexts it was trained on) and "
         "on the trained DRMARL (with Q_CB) policy's own, with the regret of its pick against a random pick's in "
         "parentheses (% of a step's packages; near-ties make a miss cheap, so the regret is the fairer measure):", "",
         "| seed | " + " | ".join(learners) + " | Q_CB finds the worst group: MARL's states | DRMARL's states |",
         "|---|" + "---|" * (len(learners) + 2)]
    for k, sd in enumerate(seeds):
        L.append(f"| {sd} | " + " | ".join(f"{W[m][k]:.2f} ({arg[m][k]})" for m in learners)
                 + "".join(f" | {100 * e.argmin_hit_rate:.0f}% ({e.regret_pct:.2f} vs {e.random_regret_pct:.2f})" for e in (cb_evals[k], cb_evals_own[k])) + " |")
    at_opt = {m: int(np.sum(W[m] <= optimum + 0.05)) for m in learners}
    spread = {m: (W[m].min(), W[m].max()) for m in learners}
    widest = max(hi - lo for lo, hi in spread.values())
    means = [W[m].mean() for m in learners]
    gap = max(means) - min(means)
    L += ["",
          f"- Every learner's worst group swings with the training seed: " + "; ".join(
              f"{m} from {lo:.2f}% to {hi:.2f}%" for m, (lo, hi) in spread.items()) +
          f". The floor's best worst group is {optimum:.2f}% (the static plan tuned on each group); seeds that reach it: " +
          ", ".join(f"{m} {at_opt[m]} of {len(seeds)}" for m in learners) + ". "
          + (f"The widest seed-to-seed spread ({widest:.2f} points) is larger than the largest gap between two methods' "
             f"seed means ({gap:.2f} points), so with {len(seeds)} seeds the claims table ranks training luck as much as methods."
             if widest > gap else
             f"The largest gap between two methods' seed means ({gap:.2f} points) exceeds the widest seed-to-seed spread "
             f"({widest:.2f} points)."),
          "", "| comparison (worst group, paired by seed) | mean difference | standard error | verdict |", "|---|---|---|---|"]
    for a, b in (("DRMARL (with Q_CB)", "MARL"), ("DRMARL (with Q_CB)", "DRMARL (exhaustive)"), ("DRMARL (random)", "DRMARL (with Q_CB)"), ("DRMARL (exhaustive)", "MARL")):
        mu, se = _paired(W[a], W[b])
        L.append(f"| {a} minus {b} | {mu:+.2f} points | {f'{se:.2f}' if np.isfinite(se) else '-'} | {_resolved(mu, se)} |")
    own, pre = np.mean([x[0] for x in split]), np.mean([x[1] for x in split])
    hit = np.mean([e.argmin_hit_rate for e in cb_evals])
    hit_own = np.mean([e.argmin_hit_rate for e in cb_evals_own])
    mu, se = _paired(W["DRMARL (with Q_CB)"], W["DRMARL (exhaustive)"])
    L += ["",
          f"- Q_CB names the true worst group at {100 * hit:.0f}% of steps on the MARL policy's trajectories and at "
          f"{100 * hit_own:.0f}% on the DRMARL policy's own (a random pick: {100 / per_seed['MARL'][0].size:.0f}%). "
          + ("It is trained only on the first kind, and the policy it guides leads the floor to states where it is "
             "less reliable; " if hit_own < hit - 0.05 else "")
          + (f"the {mu:+.2f}-point gap to exhaustive DRMARL (the same update with the true worst group) is {_resolved(mu, se).split(' (')[0]}"
             + (", so with a predictor this accurate the gap comes from the steps it misses and from training noise."
                if min(hit, hit_own) >= 0.75 else ", and the steps where Q_CB misses are a likely part of it.")),
          f"- Training time: DRMARL with Q_CB costs {own:.1f} s for its own DRMARL phase plus {pre:.1f} s for its "
          f"prerequisites (the MARL exploration policy and Q_CB); exhaustive DRMARL costs {np.mean(walls['DRMARL (exhaustive)']):.1f} s. "
          "The paper's saving comes from not simulating every group at every step; our simulator advances all groups in "
          "one batched step (the 'simulated steps' column), so the exhaustive search it avoids is nearly free here and "
          "the prerequisites make Q_CB the slower method.",
          ""]
    return L


def _claims_simplified(s: dict, walls: dict) -> list[str]:
    def w(m):
        return s[m]["worst"]

    L = ["### What the paper claims, measured here", ""]
    checks = [
        ("DRMARL with Q_CB has a lower worst-group recirculation rate than MARL", w("DRMARL (with Q_CB)") < w("MARL"),
         f"{w('DRMARL (with Q_CB)'):.2f}% vs {w('MARL'):.2f}%"),
        ("DRMARL with Q_CB is close to exhaustive DRMARL on the worst group (within 1 point)", abs(w("DRMARL (with Q_CB)") - w("DRMARL (exhaustive)")) < 1.0,
         f"{w('DRMARL (with Q_CB)'):.2f}% vs {w('DRMARL (exhaustive)'):.2f}%"),
        ("... at a fraction of exhaustive DRMARL's training time", np.mean(walls["DRMARL (with Q_CB)"]) < np.mean(walls["DRMARL (exhaustive)"]),
         f"{np.mean(walls['DRMARL (with Q_CB)']):.1f} s vs {np.mean(walls['DRMARL (exhaustive)']):.1f} s"),
        ("random group selection is worse on the worst group than Q_CB", w("DRMARL (random)") > w("DRMARL (with Q_CB)"),
         f"{w('DRMARL (random)'):.2f}% vs {w('DRMARL (with Q_CB)'):.2f}%"),
        ("group-specific MARL is the lower bound (mean rate below every other learner)", all(s["MARL (group-specific)"]["mean"] <= s[m]["mean"] for m in ("MARL", "DRMARL (random)", "DRMARL (with Q_CB)", "DRMARL (exhaustive)")),
         ", ".join(f"{m}: {s[m]['mean']:.2f}%" for m in ("MARL (group-specific)", "MARL", "DRMARL (with Q_CB)"))),
        ("DRMARL with Q_CB beats the reactive baseline (mean)", s["DRMARL (with Q_CB)"]["mean"] < s["reactive"]["mean"],
         f"{s['DRMARL (with Q_CB)']['mean']:.2f}% vs {s['reactive']['mean']:.2f}%"),
        ("DRMARL with Q_CB beats the static plan made without knowing the group (worst group)", w("DRMARL (with Q_CB)") < s["static (mixture forecast)"]["worst"],
         f"{w('DRMARL (with Q_CB)'):.2f}% vs {s['static (mixture forecast)']['worst']:.2f}%"),
    ]
    L += ["| claim | holds here | numbers |", "|---|---|---|"]
    for text, ok, nums in checks:
        L.append(f"| {text} | {'yes' if ok else '**no**'} | {nums} |")
    L.append("")
    return L


# ---------------------------------------------------------------------------------------------- large scale
def _rel(base: GroupResult, new: GroupResult) -> tuple[float, float, float]:
    """Relative improvement of ``new`` over ``base`` in % (rate reduction, throughput increase, amount reduction)."""
    br, nr = base.mean("recirculation_rate"), new.mean("recirculation_rate")
    bt, nt = base.mean("throughput"), new.mean("throughput")
    ba, na = base.mean("recirculation_amount"), new.mean("recirculation_amount")
    return (100 * (br - nr) / br if br else 0.0, 100 * (nt - bt) / bt if bt else 0.0, 100 * (ba - na) / ba if ba else 0.0)


def large_section(plan: Plan, runs: Path, out: Path, retrain: bool, log) -> list[str]:
    sc = Scenario.load("large_scale")
    cfg = default_train_config("large_scale").with_overrides(episodes=plan.large_episodes).with_cb(episodes=plan.large_cb_episodes)
    G = len(sc.groups)
    years = sc.years()
    seed = plan.large_seeds[0]
    d = runs / "large_scale" / f"seed_{seed}"
    y4 = [g for g in range(G) if years[g] == 4]
    paths = {"MARL (Year 4)": _train("marl", sc, cfg, seed, d / "marl_year4", retrain, log, groups=y4)}
    paths["DRMARL (with Q_CB)"] = _train("drmarl", sc, cfg, seed, d / "drmarl_cb", retrain, log, group_selection="cb")
    cbm = paths["DRMARL (with Q_CB)"] / "prereq_cb"
    paths["MARL (all groups)"] = cbm / "marl"
    paths["DRMARL (random)"] = _train("drmarl", sc, cfg, seed, d / "drmarl_random", retrain, log, group_selection="random")
    paths["DRMARL (exhaustive)"] = _train("drmarl", sc, cfg, seed, d / "drmarl_exhaustive", retrain, log, group_selection="exhaustive")
    gs_groups = [g - 1 for g in plan.large_group_specific_groups]
    gs_path = _train("group-marl", sc, cfg, seed, d / "group_specific", retrain, log, groups=gs_groups)
    floor = sc.floor()
    res = {}
    for m, p in paths.items():
        res[m] = evaluate(floor, load_policy(p, sc.config.floor), list(range(G)), plan.test_days_large, [0], sc.groups.labels)
    gs_res = evaluate(floor, load_policy(gs_path, sc.config.floor), gs_groups, plan.test_days_large, [0], sc.groups.labels)
    res["static (own group's forecast)"] = evaluate(floor, ForecastStaticPolicy(sc.config.floor, sc.groups, years, "group"), list(range(G)), plan.test_days_large, [0], sc.groups.labels)
    res["static (Year-4 forecast)"] = evaluate(floor, ForecastStaticPolicy(sc.config.floor, sc.groups, years, "year4"), list(range(G)), plan.test_days_large, [0], sc.groups.labels)
    res["reactive"] = evaluate(floor, ReactivePolicy(sc.config.floor), list(range(G)), plan.test_days_large, [0], sc.groups.labels)
    base = res["MARL (Year 4)"]
    L = [
        "## Large-scale floor (Section 5.2, Tables 2-3, Figs. 6, 8-10)",
        "",
        f"Seed {seed}; {plan.large_episodes} training episodes per method (Q_CB {plan.large_cb_episodes}); "
        f"group-specific MARL for groups {', '.join(map(str, plan.large_group_specific_groups))} only (one per year and "
        "the paper's group 20; all 21 would take about 21 times one method's training); each policy tested on "
        f"{plan.test_days_large} day(s) of each of the 21 groups (test seed 0). The paper reports only relative "
        "improvements over MARL trained on Year 4; we give those and the absolute numbers.",
        "",
        "### Table 2 analog: relative improvement over MARL (Year 4), averaged over the 21 groups",
        "",
        "| policy | recirc rate reduction | throughput increase | recirc amount reduction | paper |",
        "|---|---|---|---|---|",
    ]
    rel = {}
    for m in res:
        if m == "MARL (Year 4)":
            continue
        r = np.array([_rel(b, n) for b, n in zip(base, res[m])])
        rel[m] = r
        pk = "DRMARL" if m == "DRMARL (with Q_CB)" else m
        paper = PAPER_TABLE2.get(pk)
        ptxt = f"{paper[0]:.2f}% / {paper[1]:.2f}% / {paper[2]:.2f}%" if paper else ""
        L.append(f"| {m} | {r[:, 0].mean():.2f}% | {r[:, 1].mean():.2f}% | {r[:, 2].mean():.2f}% | {ptxt} |")
    gs_rel = np.array([_rel(base[g], r) for g, r in zip(gs_groups, gs_res)])
    dr_on_gs = rel["DRMARL (with Q_CB)"][gs_groups]
    p = PAPER_TABLE2["MARL (group-specific)"]
    L.append(f"| MARL (group-specific), groups {', '.join(map(str, plan.large_group_specific_groups))} | {gs_rel[:, 0].mean():.2f}% | {gs_rel[:, 1].mean():.2f}% | {gs_rel[:, 2].mean():.2f}% | {p[0]:.2f}% / {p[1]:.2f}% / {p[2]:.2f}% (all 21) |")
    L.append(f"| DRMARL (with Q_CB) on those groups | {dr_on_gs[:, 0].mean():.2f}% | {dr_on_gs[:, 1].mean():.2f}% | {dr_on_gs[:, 2].mean():.2f}% | |")
    L += ["", "Absolute numbers (recirculation rate %, mean ± std over groups, worst group; throughput a day):", "",
          "| policy | recirculation rate | worst group | throughput |", "|---|---|---|---|"]
    for m, rr in res.items():
        s = summarise(rr)
        thr = np.mean([x.mean("throughput") for x in rr])
        L.append(f"| {m} | {100 * s['mean']:.2f}% ± {100 * s['std']:.2f}% | {100 * s['worst']:.2f}% (group {s['worst_group']}) | {thr:.0f} |")
    s = summarise(gs_res)
    L.append(f"| MARL (group-specific), its {len(gs_groups)} groups | {100 * s['mean']:.2f}% ± {100 * s['std']:.2f}% | {100 * s['worst']:.2f}% (group {s['worst_group']}) | {np.mean([x.mean('throughput') for x in gs_res]):.0f} |")
    # Table 3
    L += ["", "### Table 3 analog: DRMARL (with Q_CB) over MARL (Year 4), per group", "",
          "| group | year | recirc rate reduction | throughput increase | recirc amount reduction | paper |", "|---|---|---|---|---|---|"]
    r = rel["DRMARL (with Q_CB)"]
    for g in range(G):
        p = PAPER_TABLE3[g]
        L.append(f"| {g + 1} | {years[g]} | {r[g, 0]:.2f} | {r[g, 1]:.2f} | {r[g, 2]:.2f} | {p[0]:.2f} / {p[1]:.2f} / {p[2]:.2f} |")
    # Fig. 6: degradation of MARL-Y4 on Years 1-3
    y = np.array(years)
    base_rates = _rates(base)
    y4_mean = base_rates[y == 4].mean()
    degr = 100 * (base_rates - y4_mean) / y4_mean
    bars_by_group({"MARL (Year 4)": list(degr)}, list(range(1, G + 1)), "recirculation rate vs Year 4 (%)", "MARL trained on Year 4: degradation on other years", out / "results_large_degradation.png")
    L += ["", "### Fig. 6 analog: MARL (Year 4) on out-of-distribution years", "",
          "Relative change of its recirculation rate against its mean on Year 4: " + ", ".join(f"Year {k}: {degr[y == k].mean():+.1f}%" for k in (1, 2, 3, 4)) + ".",
          "", "![degradation](results_large_degradation.png)", ""]
    bars_by_group({m: list(100 * _rates(rr)) for m, rr in res.items()}, list(range(1, G + 1)), "recirculation rate (%)", "large-scale: recirculation rate by group", out / "results_large_groups.png")
    L += ["![large: by group](results_large_groups.png)", ""]
    # Fig. 8: outside the ambiguity set
    outside = sc.history.out_of_set_distributions()
    osc = Scenario(sc.config, groups=GroupSet(outside))
    ofloor = osc.floor()
    ores = {m: evaluate(ofloor, load_policy(paths[m], sc.config.floor), list(range(len(outside))), plan.test_days_large, [0], osc.groups.labels)
            for m in ("MARL (Year 4)", "MARL (all groups)", "DRMARL (with Q_CB)")}
    ores["reactive"] = evaluate(ofloor, ReactivePolicy(sc.config.floor), list(range(len(outside))), plan.test_days_large, [0], osc.groups.labels)
    L += ["### Fig. 8 analog: distributions outside the ambiguity set", "",
          "The four Year-5 distributions (docs/model.md): recirculation rate % and DRMARL's reduction against two MARL policies, "
          "one trained inside the set (all 21 groups) and one trained on Year 4:", "",
          "| distribution | MARL (Year 4) | MARL (all groups) | DRMARL (with Q_CB) | reactive | reduction vs MARL (Year 4) | vs MARL (all groups) |",
          "|---|---|---|---|---|---|---|"]
    for k, dist in enumerate(outside):
        a, b, c, rv = (ores[m][k].mean("recirculation_rate") for m in ("MARL (Year 4)", "MARL (all groups)", "DRMARL (with Q_CB)", "reactive"))
        L.append(f"| {dist.name} | {100 * a:.2f} | {100 * b:.2f} | {100 * c:.2f} | {100 * rv:.2f} | {100 * (a - c) / a:.1f}% | {100 * (b - c) / b:.1f}% |")
    # Q_CB (Fig. 9)
    cb_net, marl_net = load_model(cbm, sc.config.floor).net, load_model(paths["MARL (all groups)"], sc.config.floor).net
    cbe = evaluate_cb(sc, cfg, cb_net, marl_net, plan.cb_eval_days, seed=0)
    cbe_own = evaluate_cb(sc, cfg, cb_net, load_model(paths["DRMARL (with Q_CB)"], sc.config.floor).net, plan.cb_eval_days, seed=0, value_net=marl_net)
    L += ["", "### Fig. 9 analog: Q_CB prediction error over the day", "",
          f"On {plan.cb_eval_days} test day(s): mean abs error {cbe.abs_error_pct:.3f}% of a step's packages (worst-group error "
          f"{cbe.max_abs_error_pct:.3f}%); Q_CB's argmin is the true worst group at {100 * cbe.argmin_hit_rate:.0f}% of steps; the regret of its "
          f"pick is {cbe.regret_pct:.3f}% against {cbe.random_regret_pct:.3f}% for a random pick. Paper: errors below 1% of the recirculation rate.", ""]
    lines({"mean abs error": ([h["hour"] for h in cbe.by_hour], [h["abs_error_pct"] for h in cbe.by_hour]),
           "worst-group abs error": ([h["hour"] for h in cbe.by_hour], [h["max_abs_error_pct"] for h in cbe.by_hour])},
          "hour of the day", "% of a step's packages", "large-scale: Q_CB prediction error by hour", out / "results_large_cb.png")
    L += ["![Q_CB error by hour](results_large_cb.png)", ""]
    # Fig. 10: training time
    L += ["### Fig. 10 analog: training time", "",
          "| method | wall time (s) | simulated steps | paper |", "|---|---|---|---|"]
    paths_t = {**paths, "MARL (group-specific), all its groups": gs_path}
    for m in ("MARL (Year 4)", "MARL (all groups)", "DRMARL (random)", "DRMARL (with Q_CB)", "DRMARL (exhaustive)", "MARL (group-specific), all its groups"):
        mf = read_manifest(paths_t[m])
        t = mf["training"]
        wall = _wall(paths_t[m])
        ss = t.get("simulated_steps", "")
        note = "about 924 h on 64 vCPUs" if m == "DRMARL (exhaustive)" else ""
        L.append(f"| {m} | {wall:.0f} | {ss} | {note} |")
    curves = {m: _curve(paths[m]) for m in ("MARL (Year 4)", "DRMARL (random)", "DRMARL (with Q_CB)", "DRMARL (exhaustive)")}
    lines(curves, "training wall time (s)", "worst-group recirculation (%)", "large-scale: validation worst group during training", out / "results_large_convergence.png")
    L += ["", "![large: convergence](results_large_convergence.png)", ""]
    L += _claims_large(res, rel, gs_res, gs_groups)
    dr = read_manifest(paths["DRMARL (with Q_CB)"])["training"]
    L += _analysis_large(res, rel, years, degr, cbe, G, float(dr["wall_s"]), float(dr.get("prerequisite_wall_s", 0.0)),
                         _wall(paths["DRMARL (exhaustive)"]), ores, outside, plan.large_cb_episodes, float(gs_rel[:, 0].mean()), cbe_own)
    return L


def _analysis_large(res, rel, years, degr, cbe, G: int, own_s: float, pre_s: float, exh_s: float, ores, outside,
                    cb_episodes: int, gs_reduction: float, cbe_own) -> list[str]:
    """Why the large-scale numbers differ from the paper's, from the measurements above."""
    y = np.array(years)

    def worst(m):
        return 100 * summarise(res[m])["worst"]

    def mean(m):
        return 100 * summarise(res[m])["mean"]

    r = rel["DRMARL (with Q_CB)"][:, 0]
    per_year = ", ".join(f"Year {k}: {r[y == k].mean():+.1f}%" for k in (1, 2, 3, 4))
    paper_y = ", ".join(f"Year {k}: {np.mean([PAPER_TABLE3[g][0] for g in range(G) if years[g] == k]):.1f}%" for k in (1, 2, 3, 4))
    out_red = [100 * (ores["MARL (all groups)"][k].mean("recirculation_rate") - ores["DRMARL (with Q_CB)"][k].mean("recirculation_rate"))
               / ores["MARL (all groups)"][k].mean("recirculation_rate") for k in range(len(outside))]
    best_out = min(ores, key=lambda m: np.mean([x.mean("recirculation_rate") for x in ores[m]]))
    learners = ("MARL (Year 4)", "MARL (all groups)", "DRMARL (random)", "DRMARL (with Q_CB)", "DRMARL (exhaustive)")
    exh_best = worst("DRMARL (exhaustive)") <= min(worst(m) for m in learners)
    shift_gain = min(r[y == 1].mean(), r[y == 2].mean()) > r[y == 4].mean()
    L = ["### Analysis", "",
         f"- How much there is to gain. MARL trained on Year 4 changes its rate by {degr[y == 1].mean():+.1f}% / {degr[y == 2].mean():+.1f}% / "
         f"{degr[y == 3].mean():+.1f}% on Years 1 / 2 / 3 against its own year (Fig. 6 analog), and the group-specific "
         f"lower bound is {gs_reduction:.1f}% below it on its groups (paper: {PAPER_TABLE2['MARL (group-specific)'][0]:.2f}%). "
         + (f"The paper's DRMARL reduction (Table 2: {PAPER_TABLE2['DRMARL'][0]:.2f}%) is larger than our lower bound's, so no "
            "policy we trained could reach it here: the shift between years on our synthetic history (docs/model.md) "
            "leaves MARL (Year 4) far less to lose than the paper's data did. " if PAPER_TABLE2["DRMARL"][0] > gs_reduction else "")
         + 
         f"DRMARL (with Q_CB)'s rate reduction by year: {per_year} (paper: {paper_y})."
         + (" The gain is where the shift is (Years 1 and 2); on Year 4, the groups MARL (Year 4) was trained on, "
            "DRMARL gives up rate to cover the other years." if shift_gain else ""),
         f"- Q_CB is the weak link on this floor. After {cb_episodes} training episodes it names the true worst group at "
         f"{100 * cbe.argmin_hit_rate:.0f}% of steps (a random pick: {100 / G:.0f}%), with a mean error of "
         f"{cbe.abs_error_pct:.1f}% of a step's packages against the paper's below 1%; on the trained DRMARL policy's own "
         f"states it finds the worst group at {100 * cbe_own.argmin_hit_rate:.0f}% of steps. DRMARL with Q_CB therefore "
         "learns from the true worst group's transition at a minority of steps; its worst group is "
         f"{worst('DRMARL (with Q_CB)'):.2f}% against {worst('DRMARL (random)'):.2f}% with random selection and "
         f"{worst('DRMARL (exhaustive)'):.2f}% with exhaustive selection (the same update with the true argmin)"
         + (", the best worst group of every learner: the group-DRO objective works here when the group is chosen right."
            if exh_best else "."),
         f"- Against the reactive baseline DRMARL (with Q_CB)'s mean rate is {mean('DRMARL (with Q_CB)'):.2f}% vs "
         f"{mean('reactive'):.2f}% ({mean('reactive') - mean('DRMARL (with Q_CB)'):+.2f} points in its favour, one training "
         f"seed) and its worst group {worst('DRMARL (with Q_CB)'):.2f}% vs {worst('reactive'):.2f}%"
         + ("; the reactive rule is the more robust of the two here." if worst("reactive") < worst("DRMARL (with Q_CB)") else "."),
         f"- Training time: DRMARL with Q_CB took {own_s:.0f} s for its own phase plus {pre_s:.0f} s of prerequisites; "
         f"exhaustive DRMARL {exh_s:.0f} s. As on the simplified floor, the batched step makes the exhaustive search "
         "cheap, so the paper's 924-hour figure has no counterpart here.",
         f"- Outside the ambiguity set (Year 5), DRMARL (with Q_CB) changes the rate by "
         + ", ".join(f"{-x:+.1f}%" for x in out_red) +
         f" against MARL trained on all groups; the best policy there is {best_out}. The paper's Fig. 8 claim "
         f"(DRMARL better outside the set too) holds on {sum(x > 0 for x in out_red)} of the {len(out_red)} distributions.",
         ""]
    return L


def _claims_large(res, rel, gs_res, gs_groups) -> list[str]:
    def worst(m):
        return 100 * summarise(res[m])["worst"]

    def mean(m):
        return 100 * summarise(res[m])["mean"]

    def on_gs(m):
        return 100 * float(np.mean([res[m][g].mean("recirculation_rate") for g in gs_groups]))

    gs_mean = 100 * summarise(gs_res)["mean"]

    checks = [
        ("DRMARL (Q_CB) has a lower worst-group recirculation rate than MARL (Year 4)", worst("DRMARL (with Q_CB)") < worst("MARL (Year 4)"), f"{worst('DRMARL (with Q_CB)'):.2f}% vs {worst('MARL (Year 4)'):.2f}%"),
        ("DRMARL (Q_CB) improves on MARL (Year 4) on average (recirculation rate)", rel["DRMARL (with Q_CB)"][:, 0].mean() > 0, f"{rel['DRMARL (with Q_CB)'][:, 0].mean():.2f}% reduction"),
        ("DRMARL (Q_CB) is close to exhaustive DRMARL on the worst group (within 1 point)", abs(worst("DRMARL (with Q_CB)") - worst("DRMARL (exhaustive)")) < 1.0, f"{worst('DRMARL (with Q_CB)'):.2f}% vs {worst('DRMARL (exhaustive)'):.2f}%"),
        ("random group selection is worse on the worst group than Q_CB", worst("DRMARL (random)") > worst("DRMARL (with Q_CB)"), f"{worst('DRMARL (random)'):.2f}% vs {worst('DRMARL (with Q_CB)'):.2f}%"),
        ("group-specific MARL is the lower bound (mean over its groups, against every learner there)",
         gs_mean <= min(on_gs(m) for m in ("MARL (Year 4)", "DRMARL (with Q_CB)", "DRMARL (random)", "DRMARL (exhaustive)")),
         f"{gs_mean:.2f}% vs DRMARL (Q_CB) {on_gs('DRMARL (with Q_CB)'):.2f}%, MARL (Year 4) {on_gs('MARL (Year 4)'):.2f}% on groups {', '.join(str(g + 1) for g in gs_groups)}"),
        ("DRMARL (Q_CB) beats the reactive baseline (mean)", mean("DRMARL (with Q_CB)") < mean("reactive"), f"{mean('DRMARL (with Q_CB)'):.2f}% vs {mean('reactive'):.2f}%"),
        ("DRMARL (Q_CB) beats the static plan (own forecast, mean)", mean("DRMARL (with Q_CB)") < mean("static (own group's forecast)"), f"{mean('DRMARL (with Q_CB)'):.2f}% vs {mean('static (own group' + chr(39) + 's forecast)'):.2f}%"),
    ]
    L = ["### What the paper claims, measured here", "", "| claim | holds here | numbers |", "|---|---|---|"]
    for text, ok, nums in checks:
        L.append(f"| {text} | {'yes' if ok else '**no**'} | {nums} |")
    L.append("")
    return L


def build(plan: Plan, runs: Path, out: Path, retrain: bool, only: str | None = None) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    runs.mkdir(parents=True, exist_ok=True)
    log = BuildLog(runs / "report.log")

    t0 = time.time()
    body = []
    if only in (None, "simplified"):
        body += simplified_section(plan, runs, out, retrain, log)
    if only in (None, "large_scale"):
        body += large_section(plan, runs, out, retrain, log)
    head = [
        "# Results: the paper's experiments on our simulator",
        "",
        f"Generated by `{COMMAND}{'' if plan.name == 'full' else ' --plan ' + plan.name}{' --only ' + only if only else ''}` ({dt.date.today().isoformat()}, "
        f"{(time.time() - t0) / 60:.1f} min; its {len(log.training_s)} training runs, {log.reused} of them reused from "
        f"earlier builds, took {sum(log.training_s) / 3600:.1f} h of training in all). The floors, their parameters and how "
        "they differ from the paper's are in [model.md](model.md); how the learners are set up is in "
        "[learning.md](learning.md). Paper numbers are quoted from the paper; every other number is measured by "
        "the command above.",
        "",
    ]
    # a partial build never overwrites the full document
    name = "results" + ("" if plan.name == "full" else f"_{plan.name}") + (f"_{only}" if only else "") + ".md"
    path = out / name
    path.write_text("\n".join(head + body) + "\n")
    log(f"wrote {path}")
    return path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", default="runs/report", help="where training runs are kept (and reused)")
    p.add_argument("--out", default="docs")
    p.add_argument("--plan", default="full", choices=sorted(PLANS))
    p.add_argument("--only", choices=("simplified", "large_scale"), help="one floor, written to results_<floor>.md")
    p.add_argument("--retrain", action="store_true")
    args = p.parse_args(argv)
    build(PLANS[args.plan], Path(args.runs), Path(args.out), args.retrain, args.only)
    return 0


if __name__ == "__main__":
    sys.exit(main())
