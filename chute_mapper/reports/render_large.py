"""The large-scale floor's section of docs/results.md (Tables 2-3, Figs. 6 and 8-10 analogs, the claims and the
analysis), written from the measurements in ``compute.LargeResults``: formatting only, no training or evaluation."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from chute_mapper.mapping.evaluation import summarise
from chute_mapper.reports.claims import claims_table, paired, resolved, versus
from chute_mapper.reports.compute import TUNED_INDUCTION, LargeResults, group_rates, relative
from chute_mapper.reports.paper import PAPER_TABLE2, PAPER_TABLE3
from chute_mapper.reports.plots import bars_by_group, lines

Y4, ALL, CB = "MARL (Year 4)", "MARL (all groups)", "DRMARL (with Q_CB)"
RANDOM, EXH = "DRMARL (random)", "DRMARL (exhaustive)"
STATIC_OWN = "static (own group's forecast)"
TUNED = "reactive (tuned)"
INDUCTION = TUNED_INDUCTION  # "induction (tuned)"


def _by_seed(data: LargeResults, m: str, stat: str) -> np.ndarray:
    """A policy's ``stat`` (mean or worst group, %) per training seed; a rule's has one value."""
    runs = data.per_seed.get(m, [data.res[m]])
    return np.array([100 * summarise(r)[stat] for r in runs])


def _worst(data: LargeResults, m: str) -> float:
    """Worst-group rate (%), averaged over training seeds."""
    return float(_by_seed(data, m, "worst").mean())


def _mean(data: LargeResults, m: str) -> float:
    return float(_by_seed(data, m, "mean").mean())


def _vs(data: LargeResults, a: str, b: str, stat: str = "worst") -> str:
    """``a`` against ``b`` on ``stat``: seed means, the paired difference and its standard error."""
    return versus(_by_seed(data, a, stat), _by_seed(data, b, stat))


def _table2(data: LargeResults) -> list[str]:
    plan, rel, gs_rel = data.plan, data.rel, data.gs_rel
    gs_names = ", ".join(map(str, plan.large_group_specific_groups))
    L = [
        "## Large-scale floor (Section 5.2, Tables 2-3, Figs. 6, 8-10)",
        "",
        f"{len(data.seeds)} training seed(s) ({', '.join(map(str, data.seeds))}), {plan.large_episodes} training "
        f"episodes per method (Q_CB {plan.large_cb_episodes}); group-specific MARL for groups {gs_names} only and "
        f"for seed {data.seeds[0]} only (one per year and the paper's group 20; all 21 would take about 21 times one "
        f"method's training); each policy tested on {plan.test_days_large} day(s) of each of the 21 groups (test "
        "seed 0, days never used in training or checkpoint selection). A learner's per-group rate is the mean over "
        "its training seeds; its worst group is the worst group of each seed, averaged over seeds. The paper "
        "reports only relative improvements over MARL trained on Year 4; we give those and the absolute numbers.",
        "",
        "### Table 2 analog: relative improvement over MARL (Year 4), averaged over the 21 groups (seed-averaged)",
        "",
        "| policy | recirc rate reduction | throughput increase | recirc amount reduction | paper |",
        "|---|---|---|---|---|",
    ]
    for m, r in rel.items():
        paper = PAPER_TABLE2.get("DRMARL" if m == CB else m)
        ptxt = f"{paper[0]:.2f}% / {paper[1]:.2f}% / {paper[2]:.2f}%" if paper else ""
        L.append(f"| {m} | {r[:, 0].mean():.2f}% | {r[:, 1].mean():.2f}% | {r[:, 2].mean():.2f}% | {ptxt} |")
    dr_on_gs = rel[CB][data.gs_groups]
    p = PAPER_TABLE2["MARL (group-specific)"]
    L.append(f"| MARL (group-specific), groups {gs_names} | {gs_rel[:, 0].mean():.2f}% | {gs_rel[:, 1].mean():.2f}% | "
             f"{gs_rel[:, 2].mean():.2f}% | {p[0]:.2f}% / {p[1]:.2f}% / {p[2]:.2f}% (all 21) |")
    L.append(f"| DRMARL (with Q_CB) on those groups | {dr_on_gs[:, 0].mean():.2f}% | {dr_on_gs[:, 1].mean():.2f}% | "
             f"{dr_on_gs[:, 2].mean():.2f}% | |")
    return L


def _absolute_row(data: LargeResults, name: str, results) -> str:
    s = summarise(results)
    thr = np.mean([x.mean("throughput") for x in results])
    if name not in data.per_seed:
        worst = f"{100 * s['worst']:.2f}% (group {s['worst_group']})"
    else:
        w = [summarise(r) for r in data.per_seed[name]]
        ws = np.array([100 * x["worst"] for x in w])
        worst = (f"{ws.mean():.2f}% ± {ws.std():.2f}% (groups {', '.join(str(x['worst_group']) for x in w)})"
                 if ws.size > 1 else f"{ws[0]:.2f}% (group {w[0]['worst_group']})")
    return f"| {name} | {100 * s['mean']:.2f}% ± {100 * s['std']:.2f}% | {worst} | {thr:.0f} |"


def _absolute_and_table3(data: LargeResults) -> list[str]:
    L = ["", "Absolute numbers (recirculation rate %, mean ± std over groups; worst group: a learner's seed mean ± "
         "std over seeds, with each seed's worst group; throughput a day):", "",
         "| policy | recirculation rate | worst group | throughput |", "|---|---|---|---|"]
    L += [_absolute_row(data, m, rr) for m, rr in data.res.items()]
    L.append(_absolute_row(data, f"MARL (group-specific), its {len(data.gs_groups)} groups", data.gs_res))
    L += ["", "### Table 3 analog: DRMARL (with Q_CB) over MARL (Year 4), per group (seed-averaged)", "",
          "| group | year | recirc rate reduction | throughput increase | recirc amount reduction | paper |",
          "|---|---|---|---|---|---|"]
    r = data.rel[CB]
    for g in range(len(data.years)):
        p = PAPER_TABLE3[g]
        L.append(f"| {g + 1} | {data.years[g]} | {r[g, 0]:.2f} | {r[g, 1]:.2f} | {r[g, 2]:.2f} | "
                 f"{p[0]:.2f} / {p[1]:.2f} / {p[2]:.2f} |")
    return L


def _fig6_and_groups(data: LargeResults, out: Path) -> list[str]:
    """Fig. 6 analog (MARL (Year 4) on the other years) and every policy's rate by group."""
    y, degr, groups = np.array(data.years), data.degr, list(range(1, len(data.years) + 1))
    bars_by_group({Y4: list(degr)}, groups, "recirculation rate vs Year 4 (%)",
                  "MARL trained on Year 4: degradation on other years", out / "results_large_degradation.png")
    bars_by_group({m: list(100 * group_rates(rr)) for m, rr in data.res.items()}, groups, "recirculation rate (%)",
                  "large-scale: recirculation rate by group", out / "results_large_groups.png")
    return ["", "### Fig. 6 analog: MARL (Year 4) on out-of-distribution years", "",
            "Relative change of its recirculation rate against its mean on Year 4: "
            + ", ".join(f"Year {k}: {degr[y == k].mean():+.1f}%" for k in (1, 2, 3, 4)) + ".",
            "", "![degradation](results_large_degradation.png)", "",
            "![large: by group](results_large_groups.png)", ""]


def _fig8(data: LargeResults) -> list[str]:
    L = ["### Fig. 8 analog: distributions outside the ambiguity set", "",
         "The four Year-5 distributions (docs/model.md): recirculation rate % and DRMARL's reduction against two MARL "
         "policies, one trained inside the set (all 21 groups) and one trained on Year 4 (learners: seed-averaged):",
         "",
         f"| distribution | MARL (Year 4) | MARL (all groups) | DRMARL (with Q_CB) | reactive | {TUNED} | {INDUCTION} "
         "| reduction vs MARL (Year 4) | vs MARL (all groups) |",
         "|---|---|---|---|---|---|---|---|---|"]
    for k, name in enumerate(data.outside):
        a, b, c, rv, tv, iv = (data.ores[m][k].mean("recirculation_rate")
                               for m in (Y4, ALL, CB, "reactive", TUNED, INDUCTION))
        L.append(f"| {name} | {100 * a:.2f} | {100 * b:.2f} | {100 * c:.2f} | {100 * rv:.2f} | {100 * tv:.2f} | "
                 f"{100 * iv:.2f} | {100 * (a - c) / a:.1f}% | {100 * (b - c) / b:.1f}% |")
    return L


def _fig9(data: LargeResults, out: Path) -> list[str]:
    first = data.cbe[0]
    hours = [h["hour"] for h in first.by_hour]
    lines({"mean abs error": (hours, [h["abs_error_pct"] for h in first.by_hour]),
           "worst-group abs error": (hours, [h["max_abs_error_pct"] for h in first.by_hour])},
          "hour of the day", "% of a step's packages",
          f"large-scale: Q_CB prediction error by hour (seed {data.seeds[0]})",
          out / "results_large_cb.png")
    L = ["", "### Fig. 9 analog: Q_CB prediction error over the day", "",
         f"Each seed's Q_CB on {data.plan.cb_eval_days} test day(s) of the MARL (all groups) policy it was trained on "
         "(errors in % of a step's packages; the regret of its pick against a random pick's); paper: errors below 1% "
         "of the recirculation rate.", "",
         "| seed | mean abs error | worst-group abs error | worst group found | regret of its pick "
         "| regret of a random pick |", "|---|---|---|---|---|---|"]
    for sd, e in zip(data.seeds, data.cbe):
        L.append(f"| {sd} | {e.abs_error_pct:.3f} | {e.max_abs_error_pct:.3f} | {100 * e.argmin_hit_rate:.0f}% | "
                 f"{e.regret_pct:.3f} | {e.random_regret_pct:.3f} |")
    return L + ["", "![Q_CB error by hour](results_large_cb.png)", ""]


def _fig10(data: LargeResults, out: Path) -> list[str]:
    L = ["### Fig. 10 analog: training time", "",
         f"Seed {data.seeds[0]}'s runs (two at a time on this machine's two cores): wall time, simulated steps and "
         "validation curves.", "",
         "| method | wall time (s) | simulated steps | paper |",
         "|---|---|---|---|"]
    for m, wall, ss in data.training:
        note = "about 924 h on 64 vCPUs" if m == EXH else ""
        L.append(f"| {m} | {wall:.0f} | {ss} | {note} |")
    lines(data.curves, "training wall time (s)", "worst-group recirculation (%)",
          "large-scale: validation worst group during training", out / "results_large_convergence.png")
    return L + ["", "![large: convergence](results_large_convergence.png)", ""]


def _claims(data: LargeResults) -> list[str]:
    def on_gs(m):
        return 100 * float(np.mean([data.res[m][g].mean("recirculation_rate") for g in data.gs_groups]))

    def both(a, b):
        return _mean(data, a) < _mean(data, b) and _worst(data, a) < _worst(data, b)

    gs_mean = 100 * summarise(data.gs_res)["mean"]
    gs_names = ", ".join(str(g + 1) for g in data.gs_groups)
    # Table 2's measure per seed: the relative rate reduction of each group, averaged over groups
    red = np.array([np.mean([relative(b, n)[0] for b, n in zip(y4, cb)])
                    for y4, cb in zip(data.per_seed[Y4], data.per_seed[CB])])
    mu, se = paired(red, np.zeros_like(red))
    red_txt = (f"{mu:.2f}% reduction (± {se:.2f} over {red.size} seeds, {resolved(mu, se).split(' (')[0]})"
               if np.isfinite(se) else f"{mu:.2f}% reduction (one seed)")
    return claims_table([
        ("DRMARL (Q_CB) has a lower worst-group recirculation rate than MARL (Year 4)",
         _worst(data, CB) < _worst(data, Y4), _vs(data, CB, Y4)),
        ("DRMARL (Q_CB) improves on MARL (Year 4) on average (recirculation rate)", mu > 0, red_txt),
        ("DRMARL (Q_CB) is close to exhaustive DRMARL on the worst group (within 1 point)",
         abs(_worst(data, CB) - _worst(data, EXH)) < 1.0, _vs(data, CB, EXH)),
        ("random group selection is worse on the worst group than Q_CB", _worst(data, RANDOM) > _worst(data, CB),
         _vs(data, RANDOM, CB)),
        ("group-specific MARL is the lower bound (mean over its groups, against every learner there)",
         gs_mean <= min(on_gs(m) for m in (Y4, CB, RANDOM, EXH)),
         f"{gs_mean:.2f}% vs DRMARL (Q_CB) {on_gs(CB):.2f}%, MARL (Year 4) {on_gs(Y4):.2f}% on groups {gs_names} "
         f"(seed {data.seeds[0]}'s group-specific policies; learners seed-averaged)"),
        ("DRMARL (Q_CB) beats the reactive baseline (mean)", _mean(data, CB) < _mean(data, "reactive"),
         _vs(data, CB, "reactive", "mean")),
        ("DRMARL (Q_CB) beats the tuned reactive rule (mean and worst group)", both(CB, TUNED),
         f"mean {_vs(data, CB, TUNED, 'mean')}, worst {_vs(data, CB, TUNED)}"),
        ("DRMARL (Q_CB) beats the tuned induction rule (mean and worst group)", both(CB, INDUCTION),
         f"mean {_vs(data, CB, INDUCTION, 'mean')}, worst {_vs(data, CB, INDUCTION)}"),
        ("DRMARL (Q_CB) beats the static plan (own forecast, mean)", _mean(data, CB) < _mean(data, STATIC_OWN),
         _vs(data, CB, STATIC_OWN, "mean")),
    ])


def _gain(data: LargeResults) -> str:
    """How much there is to gain over MARL (Year 4), and where DRMARL gains it."""
    y, degr, G = np.array(data.years), data.degr, len(data.years)
    gs_reduction = float(data.gs_rel[:, 0].mean())
    r = data.rel[CB][:, 0]
    per_year = ", ".join(f"Year {k}: {r[y == k].mean():+.1f}%" for k in (1, 2, 3, 4))
    paper_y = ", ".join(f"Year {k}: {np.mean([PAPER_TABLE3[g][0] for g in range(G) if data.years[g] == k]):.1f}%"
                        for k in (1, 2, 3, 4))
    shift_gain = min(r[y == 1].mean(), r[y == 2].mean()) > r[y == 4].mean()
    return (f"- How much there is to gain. MARL trained on Year 4 changes its rate by {degr[y == 1].mean():+.1f}% / "
            f"{degr[y == 2].mean():+.1f}% / {degr[y == 3].mean():+.1f}% on Years 1 / 2 / 3 against its own year "
            f"(Fig. 6 analog), and the group-specific lower bound is {gs_reduction:.1f}% below it on its groups "
            f"(paper: {PAPER_TABLE2['MARL (group-specific)'][0]:.2f}%). "
            + (f"The paper's DRMARL reduction (Table 2: {PAPER_TABLE2['DRMARL'][0]:.2f}%) is larger than our lower "
               "bound's, so no policy we trained could reach it here: the shift between years on our synthetic "
               "history (docs/model.md) leaves MARL (Year 4) far less to lose than the paper's data did. "
               if PAPER_TABLE2["DRMARL"][0] > gs_reduction else "")
            + f"DRMARL (with Q_CB)'s rate reduction by year: {per_year} (paper: {paper_y})."
            + (" The gain is where the shift is (Years 1 and 2); on Year 4, the groups MARL (Year 4) was trained on, "
               "DRMARL gives up rate to cover the other years." if shift_gain else ""))


def _weak_cb(data: LargeResults) -> str:
    """How rarely Q_CB finds the worst group, and what that costs DRMARL against exhaustive selection."""
    hit = 100 * np.mean([e.argmin_hit_rate for e in data.cbe])
    hit_own = 100 * np.mean([e.argmin_hit_rate for e in data.cbe_own])
    err = np.mean([e.abs_error_pct for e in data.cbe])
    exh_best = _worst(data, EXH) <= min(_worst(data, m) for m in (Y4, ALL, RANDOM, CB, EXH))
    return (f"- Q_CB is the weak link on this floor. After {data.plan.large_cb_episodes} training episodes it names "
            f"the true worst group at {hit:.0f}% of steps (mean over {len(data.seeds)} seed(s); a random pick: "
            f"{100 / len(data.years):.0f}%), with a mean error of {err:.1f}% of a step's packages "
            "against the paper's below 1%; on the trained DRMARL policy's own states it finds the worst group at "
            f"{hit_own:.0f}% of steps. DRMARL with Q_CB therefore learns from the true worst "
            f"group's transition at a minority of steps; its worst group is {_worst(data, CB):.2f}% against "
            f"{_worst(data, RANDOM):.2f}% with random selection and {_worst(data, EXH):.2f}% with exhaustive "
            "selection (the same update with the true argmin)"
            + (", the best worst group of every learner: the group-DRO objective works here when the group is "
               "chosen right." if exh_best else "."))


def _reactive_time_outside(data: LargeResults) -> list[str]:
    """DRMARL against the reactive rule, its training time, and how it does outside the ambiguity set."""
    dr, rv = _worst(data, CB), _worst(data, "reactive")
    own_s, pre_s = data.dr_split
    rate = "recirculation_rate"
    out_red = [100 * (data.ores[ALL][k].mean(rate) - data.ores[CB][k].mean(rate)) / data.ores[ALL][k].mean(rate)
               for k in range(len(data.outside))]
    best_out = min(data.ores, key=lambda m: np.mean([x.mean(rate) for x in data.ores[m]]))
    return [f"- Against the reactive baseline DRMARL (with Q_CB)'s mean rate is {_vs(data, CB, 'reactive', 'mean')} "
            f"and its worst group {_vs(data, CB, 'reactive')}"
            + ("; the reactive rule is the more robust of the two here." if rv < dr else "."),
            f"- Training time: DRMARL with Q_CB took {own_s:.0f} s for its own phase plus {pre_s:.0f} s of "
            f"prerequisites; exhaustive DRMARL {data.exhaustive_s:.0f} s. As on the simplified floor, the batched "
            "step makes the exhaustive search cheap, so the paper's 924-hour figure has no counterpart here.",
            "- Outside the ambiguity set (Year 5), DRMARL (with Q_CB) changes the rate by "
            + ", ".join(f"{-x:+.1f}%" for x in out_red)
            + f" against MARL trained on all groups; the best policy there is {best_out}. The paper's Fig. 8 claim "
            f"(DRMARL better outside the set too) holds on {sum(x > 0 for x in out_red)} of the {len(out_red)} "
            "distributions.",
            ""]


def large_markdown(data: LargeResults, out: Path) -> list[str]:
    """The section's Markdown lines; its figures are written under ``out``."""
    L = _table2(data) + _absolute_and_table3(data) + _fig6_and_groups(data, out) + _fig8(data) + _fig9(data, out)
    L += _fig10(data, out) + _claims(data)
    return L + ["### Analysis", "", _gain(data), _weak_cb(data)] + _reactive_time_outside(data)
