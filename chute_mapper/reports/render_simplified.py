"""The simplified floor's section of docs/results.md (Table 1, Figs. 5 and 7 analogs, the claims and the analysis),
written from the measurements in ``compute.SimplifiedResults``: formatting only, no training or evaluation."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from chute_mapper.reports.claims import claims_table, paired, resolved, versus
from chute_mapper.reports.compute import (
    GS_PRICED,
    ONLINE,
    SIMPLIFIED_METHODS,
    TUNED_INDUCTION,
    SimplifiedResults,
    group_rates,
)
from chute_mapper.reports.paper import PAPER_TABLE1
from chute_mapper.reports.plots import bars_by_group, lines
from chute_mapper.reports.runs import SETTLED_TAIL, good_checkpoints, settled

LEARNERS = ("MARL", "DRMARL (random)", "DRMARL (with Q_CB)", ONLINE, "DRMARL (exhaustive)")


def summarise_simplified(data: SimplifiedResults) -> dict[str, dict]:
    """Per method and baseline, in %: mean rate, worst group (seed-averaged for the learners), rate per group."""
    summary = {}
    for m in SIMPLIFIED_METHODS:
        rates = np.mean(data.per_seed[m], axis=0)
        worst_by_seed = [100 * r.max() for r in data.per_seed[m]]
        summary[m] = {"mean": 100 * rates.mean(), "worst": float(np.mean(worst_by_seed)),
                      "worst_std": float(np.std(worst_by_seed)), "per_group": 100 * rates,
                      "mean_seeds": [100 * r.mean() for r in data.per_seed[m]], "worst_seeds": worst_by_seed}
    for n, res in data.baselines.items():
        r = group_rates(res)
        summary[n] = {"mean": 100 * r.mean(), "worst": 100 * r.max(), "per_group": 100 * r,
                      "mean_seeds": [100 * r.mean()], "worst_seeds": [100 * r.max()]}
    return summary


def _table1(data: SimplifiedResults) -> list[str]:
    plan, seeds = data.plan, list(data.plan.simplified_seeds)
    L = [
        "## Simplified floor (Section 5.1, Table 1)",
        "",
        f"{len(seeds)} training seed(s) ({', '.join(map(str, seeds))}), {plan.simplified_episodes} episodes each "
        f"(Q_CB: {plan.simplified_cb_episodes} episodes); each policy tested on {plan.test_days_simplified} day(s) "
        "per group (test seed 0, days never used in training). Rates are in %; 'mean ± std' is over the 9 groups "
        "of the seed-averaged per-group rates; 'worst' is the worst group, averaged over seeds (± std over seeds).",
        "",
        "| policy | recirculation rate | throughput | recirculation amount | worst group | paper: rate "
        "| paper: throughput | paper: amount |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for m in SIMPLIFIED_METHODS:
        rates = np.mean(data.per_seed[m], axis=0)
        worst_by_seed = [100 * r.max() for r in data.per_seed[m]]
        thr = np.mean([x["throughput"] for x in data.metrics[m]])
        amt = np.mean([x["recirculation_amount"] for x in data.metrics[m]])
        pr = PAPER_TABLE1[m]
        L.append(
            f"| {m} | {100 * rates.mean():.2f}% ± {100 * rates.std():.2f}% | {thr:.1f} | {amt:.1f} | "
            f"{np.mean(worst_by_seed):.2f}% ± {np.std(worst_by_seed):.2f}% | {pr[0]} | {pr[1]} | {pr[2]} |"
        )
    for n, res in data.baselines.items():
        r = group_rates(res)
        thr = np.mean([x.mean("throughput") for x in res])
        amt = np.mean([x.mean("recirculation_amount") for x in res])
        L.append(f"| {n} | {100 * r.mean():.2f}% ± {100 * r.std():.2f}% | {thr:.1f} | {amt:.1f} | "
                 f"{100 * r.max():.2f}% | | | |")
    return L


def _per_group(data: SimplifiedResults, summary: dict[str, dict], out: Path) -> list[str]:
    names, G = list(summary), len(data.labels)
    L = ["", "Per group (recirculation rate %, seed-averaged):", ""]
    L.append("| group | " + " | ".join(names) + " |")
    L.append("|---|" + "---|" * len(names))
    for g in range(G):
        L.append(f"| {g + 1} ({data.labels[g]}) | "
                 + " | ".join(f"{summary[n]['per_group'][g]:.2f}" for n in names) + " |")
    bars_by_group({n: list(summary[n]["per_group"]) for n in names}, list(range(1, G + 1)), "recirculation rate (%)",
                  "simplified floor: recirculation rate by group", out / "results_simplified_groups.png")
    return L + ["", "![simplified: recirculation by group](results_simplified_groups.png)", ""]


def _training_time(data: SimplifiedResults, out: Path) -> list[str]:
    """Fig. 5 analog: wall time, simulated steps and the validation curves of the first seed."""
    L = [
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
    for m in SIMPLIFIED_METHODS:
        walls, steps = data.walls[m], data.sim_steps[m]
        ss = f"{np.mean(steps):.0f}" if steps else "9 x (one MARL run)"
        L.append(f"| {m} | {np.mean(walls):.1f} ± {np.std(walls):.1f} | {ss} | {paper_t.get(m, '')} |")
    lines(data.curves, "training wall time (s)", "worst-group recirculation (%)",
          f"simplified: validation worst group during training (seed {data.plan.simplified_seeds[0]})",
          out / "results_simplified_convergence.png")
    return L + ["", "![simplified: convergence](results_simplified_convergence.png)", ""]


def _cb_prediction(data: SimplifiedResults, out: Path) -> list[str]:
    """Fig. 7 analog: Q_CB against the truth per seed, and its training error."""
    L = [
        "### Q_CB prediction (Fig. 7 analog)",
        "",
        f"Q_CB against the truth on {data.plan.cb_eval_days} test day(s) per seed, every step and every group (the "
        "truth from the batched step), errors in % of a step's packages:",
        "",
        "| seed | mean abs error | worst-group abs error | worst group found | regret of its pick "
        "| regret of a random pick |",
        "|---|---|---|---|---|---|",
    ]
    for s, e in zip(data.plan.simplified_seeds, data.cb_evals):
        L.append(f"| {s} | {e.abs_error_pct:.2f} | {e.max_abs_error_pct:.2f} | {100 * e.argmin_hit_rate:.0f}% | "
                 f"{e.regret_pct:.2f} | {e.random_regret_pct:.2f} |")
    lines({"abs error of the chosen group": data.cb_curve}, "Q_CB training episode",
          "abs error (% of a step's packages)", "simplified: Q_CB training error", out / "results_simplified_cb.png")
    return L + ["", "![simplified: Q_CB training](results_simplified_cb.png)", ""]


def _claims(s: dict[str, dict], walls: dict[str, list[float]]) -> list[str]:
    def w(m):
        return s[m]["worst"]

    def vs(a, b, stat="worst"):
        """Seed means with the paired difference over seeds and its standard error (a rule: one value)."""
        return versus(s[a].get(f"{stat}_seeds", [s[a][stat]]), s[b].get(f"{stat}_seeds", [s[b][stat]]))

    def both(a, b):
        return s[a]["mean"] < s[b]["mean"] and w(a) < w(b)

    cb = "DRMARL (with Q_CB)"
    dr, exh = np.mean(walls[cb]), np.mean(walls["DRMARL (exhaustive)"])
    return claims_table([
        ("DRMARL with Q_CB has a lower worst-group recirculation rate than MARL", w(cb) < w("MARL"), vs(cb, "MARL")),
        ("DRMARL with Q_CB is close to exhaustive DRMARL on the worst group (within 1 point)",
         abs(w(cb) - w("DRMARL (exhaustive)")) < 1.0, vs(cb, "DRMARL (exhaustive)")),
        ("... at a fraction of exhaustive DRMARL's training time", dr < exh, f"{dr:.1f} s vs {exh:.1f} s"),
        ("DRMARL with Q_CB refitted online (not in the paper) is within 1 point of exhaustive DRMARL on the worst "
         "group", abs(w(ONLINE) - w("DRMARL (exhaustive)")) < 1.0, vs(ONLINE, "DRMARL (exhaustive)")),
        ("random group selection is worse on the worst group than Q_CB", w("DRMARL (random)") > w(cb),
         vs("DRMARL (random)", cb)),
        ("group-specific MARL is the lower bound (mean rate below every other learner)",
         all(s["MARL (group-specific)"]["mean"] <= s[m]["mean"] for m in LEARNERS),
         ", ".join(f"{m}: {s[m]['mean']:.2f}%" for m in ("MARL (group-specific)", "MARL", cb))),
        ("DRMARL with Q_CB beats the reactive baseline (mean)", s[cb]["mean"] < s["reactive"]["mean"],
         vs(cb, "reactive", "mean")),
        ("DRMARL with Q_CB beats the tuned reactive rule (mean and worst group)", both(cb, "reactive (tuned)"),
         f"mean {vs(cb, 'reactive (tuned)', 'mean')}, worst {vs(cb, 'reactive (tuned)')}"),
        ("DRMARL with Q_CB beats the tuned induction rule (mean and worst group)", both(cb, TUNED_INDUCTION),
         f"mean {vs(cb, TUNED_INDUCTION, 'mean')}, worst {vs(cb, TUNED_INDUCTION)}"),
        ("DRMARL with Q_CB beats the static plan made without knowing the group (worst group)",
         w(cb) < s["static (mixture forecast)"]["worst"], vs(cb, "static (mixture forecast)")),
    ])


def _seed_table(data: SimplifiedResults, W: dict[str, np.ndarray]) -> list[str]:
    """Each seed's worst group per learner, and how well its Q_CB finds the worst group."""
    arg = {m: [int(np.argmax(r)) + 1 for r in data.per_seed[m]] for m in LEARNERS}
    L = ["### Analysis", "",
         "Worst-group recirculation rate (%) of each training seed, the worst group in parentheses, and how often "
         "that seed's Q_CB names the true worst group on the MARL policy's trajectories (the contexts it was trained "
         "on) and on the trained DRMARL (with Q_CB) policy's own, with the regret of its pick against a random pick's "
         "in parentheses (% of a step's packages; near-ties make a miss cheap, so the regret is the fairer measure):",
         "",
         "| seed | " + " | ".join(LEARNERS) + " | Q_CB finds the worst group: MARL's states | DRMARL's states "
         "| refitted online, on its policy's states |",
         "|---|" + "---|" * (len(LEARNERS) + 3)]
    for k, sd in enumerate(data.plan.simplified_seeds):
        cells = " | ".join(f"{W[m][k]:.2f} ({arg[m][k]})" for m in LEARNERS)
        cb = "".join(f" | {100 * e.argmin_hit_rate:.0f}% ({e.regret_pct:.2f} vs {e.random_regret_pct:.2f})"
                     for e in (data.cb_evals[k], data.cb_evals_own[k], data.cb_evals_online[k]))
        L.append(f"| {sd} | " + cells + cb + " |")
    return L


def _seed_spread(W: dict[str, np.ndarray], n_seeds: int, optimum: float) -> list[str]:
    """Whether the seed-to-seed spread or the gap between methods is the larger."""
    at_opt = {m: int(np.sum(W[m] <= optimum + 0.05)) for m in LEARNERS}
    spread = {m: (W[m].min(), W[m].max()) for m in LEARNERS}
    widest = max(hi - lo for lo, hi in spread.values())
    means = [W[m].mean() for m in LEARNERS]
    gap = max(means) - min(means)
    verdict = (f"The widest seed-to-seed spread ({widest:.2f} points) is larger than the largest gap between two "
               f"methods' seed means ({gap:.2f} points), so with {n_seeds} seeds the claims table ranks training luck "
               "as much as methods." if widest > gap else
               f"The largest gap between two methods' seed means ({gap:.2f} points) exceeds the widest seed-to-seed "
               f"spread ({widest:.2f} points).")
    return ["",
            "- Every learner's worst group swings with the training seed: "
            + "; ".join(f"{m} from {lo:.2f}% to {hi:.2f}%" for m, (lo, hi) in spread.items())
            + f". The floor's best worst group is {optimum:.2f}% (the static plan tuned on each group); seeds that "
            "reach it: " + ", ".join(f"{m} {at_opt[m]} of {n_seeds}" for m in LEARNERS) + ". " + verdict]


def _paired_table(W: dict[str, np.ndarray]) -> list[str]:
    L = ["", "| comparison (worst group, paired by seed) | mean difference | standard error | verdict |",
         "|---|---|---|---|"]
    for a, b in (("DRMARL (with Q_CB)", "MARL"), ("DRMARL (with Q_CB)", "DRMARL (exhaustive)"),
                 (ONLINE, "DRMARL (exhaustive)"), ("DRMARL (random)", "DRMARL (with Q_CB)"),
                 ("DRMARL (exhaustive)", "MARL")):
        mu, se = paired(W[a], W[b])
        L.append(f"| {a} minus {b} | {mu:+.2f} points | {f'{se:.2f}' if np.isfinite(se) else '-'} | "
                 f"{resolved(mu, se)} |")
    return L


def _cb_and_time(data: SimplifiedResults, W: dict[str, np.ndarray]) -> list[str]:
    """How often Q_CB finds the worst group, what its misses cost, and what it costs to train."""
    own, pre = np.mean([x[0] for x in data.split]), np.mean([x[1] for x in data.split])
    hit = np.mean([e.argmin_hit_rate for e in data.cb_evals])
    hit_own = np.mean([e.argmin_hit_rate for e in data.cb_evals_own])
    hit_online = [100 * e.argmin_hit_rate for e in data.cb_evals_online]
    mu, se = paired(W["DRMARL (with Q_CB)"], W["DRMARL (exhaustive)"])
    gap = (f"the {mu:+.2f}-point gap to exhaustive DRMARL (the same update with the true worst group) is "
           f"{resolved(mu, se).split(' (')[0]}"
           + (", so with a predictor this accurate the gap comes from the steps it misses and from training noise."
              if min(hit, hit_own) >= 0.75 else ", and the steps where Q_CB misses are a likely part of it."))
    random_pick = 100 / data.per_seed["MARL"][0].size
    return ["",
            f"- Q_CB names the true worst group at {100 * hit:.0f}% of steps on the MARL policy's trajectories and at "
            f"{100 * hit_own:.0f}% on the DRMARL policy's own (a random pick: {random_pick:.0f}%). "
            + ("It is trained only on the first kind, and the policy it guides leads the floor to states where it is "
               "less reliable; " if hit_own < hit - 0.05 else "") + gap
            + f" Refitted online on the policy's own trajectories (`cb_online`), Q_CB (as it was at the selected "
            f"checkpoint, kept with it) names it at {np.mean(hit_online):.0f}% of that policy's steps "
            f"({', '.join(f'{h:.0f}' for h in hit_online)} by seed).",
            f"- Training time: DRMARL with Q_CB costs {own:.1f} s for its own DRMARL phase plus {pre:.1f} s for its "
            "prerequisites (the MARL exploration policy and Q_CB); exhaustive DRMARL costs "
            f"{np.mean(data.walls['DRMARL (exhaustive)']):.1f} s. "
            "The paper's saving comes from not simulating every group at every step; our simulator advances all "
            "groups in one batched step (the 'simulated steps' column), so the exhaustive search it avoids is nearly "
            "free here and the prerequisites make Q_CB the slower method.",
            ""]


def _settling(data: SimplifiedResults, W: dict[str, np.ndarray], optimum: float) -> list[str]:
    """How often each learner's training sits at a good policy: its validation checkpoints within 1 point of the
    best any learner's checkpoint reaches; and whether a seed's test result follows from having one."""
    curves = {m: data.validation_worsts[m] for m in LEARNERS if data.validation_worsts.get(m)}
    if not curves:
        return []
    best, counts = good_checkpoints([c for cs in curves.values() for c in cs], 1.0)
    it = iter(counts)
    good = {m: [next(it) for _ in cs] for m, cs in curves.items()}
    n = {m: [len(c) for c in cs] for m, cs in curves.items()}
    pairs = [(g > 0, W[m][k] <= optimum + 1.0) for m in curves for k, g in enumerate(good[m])]
    agree = sum(a == b for a, b in pairs)
    stays = {m: sum(settled(c, best + 1.0) for c in cs) for m, cs in curves.items()}
    always = [m for m in curves if stays[m] == len(curves[m])]
    rest = [m for m in curves if m not in always]
    return ["",
            "- How often training sits at a good policy: the validation checkpoints whose worst group is within 1 "
            f"point of the best any learner reaches ({best:.2f}%), per seed: "
            + "; ".join(f"{m} {', '.join(f'{g}/{t}' for g, t in zip(good[m], n[m]))}" for m in curves)
            + f". Runs that settle there (their last {SETTLED_TAIL} checkpoints all good): "
            + ", ".join(f"{m} {stays[m]} of {len(curves[m])}" for m in curves)
            + f". In {agree} of {len(pairs)} runs the test worst group is within 1 point of the floor's best "
            f"({optimum:.2f}%) exactly when the run had such a checkpoint. "
            + (f"{', '.join(always)}: every seed settles, so the result does not rest on checkpoint selection. "
               if always else "")
            + (f"{', '.join(rest)}: a seed that reaches the optimum may have found a good checkpoint rather than "
               "learned a policy that stays good. " if rest else "")
            + "What makes training settle is measured in learning_ablation.md ('Q_CB on the states that matter': the "
            "chute price in the TD reward, docs/learning.md)."]


def _group_specific_price(data: SimplifiedResults) -> list[str]:
    """Why group-specific MARL is trained without the chute price: its validation mean with and without it."""
    v = data.group_specific_validation
    if not v:
        return []
    off, on = v["MARL (group-specific)"], v[GS_PRICED]
    better = "lower" if np.mean(off) < np.mean(on) else "not lower"
    return ["",
            "- Group-specific MARL (the lower bound) is trained without the chute price that every other learner "
            f"here trains with (docs/learning.md): on validation days the mean over the {len(data.labels)} groups of "
            "its chosen checkpoints is "
            f"{np.mean(off):.2f}% without it and {np.mean(on):.2f}% with it (per seed: "
            + ", ".join(f"{a:.2f} vs {b:.2f}" for a, b in zip(off, on)) + f"), {better} without."]


def _analysis(data: SimplifiedResults, optimum: float) -> list[str]:
    """Why the claims that fail here fail: measured per seed, with the spread that decides them."""
    W = {m: np.array([100 * r.max() for r in data.per_seed[m]]) for m in LEARNERS}
    return (_seed_table(data, W) + _seed_spread(W, len(data.plan.simplified_seeds), optimum)
            + _settling(data, W, optimum) + _group_specific_price(data) + _paired_table(W) + _cb_and_time(data, W))


def simplified_markdown(data: SimplifiedResults, out: Path) -> list[str]:
    """The section's Markdown lines; its figures are written under ``out``."""
    summary = summarise_simplified(data)
    L = _table1(data) + _per_group(data, summary, out) + _training_time(data, out) + _cb_prediction(data, out)
    return L + _claims(summary, data.walls) + _analysis(data, summary["static (own group's forecast)"]["worst"])
