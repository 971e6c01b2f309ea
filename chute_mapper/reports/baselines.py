"""docs/baselines.md: facts of the simulated floors, the baseline policies on them, the induction shift.

Rebuild: .venv/bin/python -m chute_mapper.reports.baselines --days 3 --out docs/baselines.md
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys

import numpy as np
from scipy.optimize import nnls

from chute_mapper.mapping.baselines import forecast_distribution, make_baseline
from chute_mapper.mapping.runner import simulate
from sim_node.floor import FloorDynamics
from sim_node.scenario import Scenario

COMMAND = ".venv/bin/python -m chute_mapper.reports.baselines --days {days} --out docs/baselines.md"


def _rate(scenario, policy, g, days, seed=0):
    return simulate(scenario.floor(), policy, g, days, seed).mean()


def distance_to_mixtures(P: np.ndarray, p: np.ndarray) -> float:
    """Total variation from ``p`` to the closest mixture of the rows of ``P`` (NNLS, sum-to-one row)."""
    A = np.vstack([P.reshape(len(P), -1).T, 1e3 * np.ones(len(P))])
    b = np.concatenate([p.ravel(), [1e3]])
    q, _ = nnls(A, b, maxiter=5000)
    return 0.5 * float(np.abs(np.tensordot(q, P, axes=1) - p).sum())


def floor_facts() -> list[str]:
    simple, large = Scenario.load("simplified"), Scenario.load("large_scale")
    lines = ["## Floor facts", ""]
    sp = simple.groups.probs()[:, 0, :] * simple.groups.volume  # same every step
    busiest = sp.max(axis=1)
    k = simple.config.floor.chute_capacity
    lines += [
        "* simplified, expected packages a step at the busiest destination, per group (mu = -4..4): "
        + ", ".join(f"{v:.0f}" for v in busiest)
        + f"; groups whose busiest destination needs a second chute at capacity {k}: "
        + ", ".join(simple.groups.labels[g] for g in np.flatnonzero(busiest > k)),
        "* simplified, destinations with at least one expected package a step, per group: "
        + ", ".join(str(int((row >= 1).sum())) for row in sp),
    ]
    cfg = large.config.floor
    P = large.groups.probs() * large.groups.volume  # (G, T, D)
    step_total = P.sum(axis=2)
    need = np.ceil(P / cfg.chute_capacity).sum(axis=2).max(axis=1)
    share = P.sum(axis=1) / P.sum(axis=(1, 2))[:, None]
    vehicles = P.sum(axis=1).max(axis=1) / cfg.vehicle_capacity
    last = FloorDynamics.build(cfg).last_departure
    hours = (last + 1) * cfg.step_minutes / 60
    probs = large.groups.probs()
    loo = [distance_to_mixtures(np.delete(probs, g, axis=0), probs[g]) for g in range(len(probs))]
    out = [distance_to_mixtures(probs, d.probs) for d in large.history.out_of_set_distributions()]
    lines += [
        f"* large_scale, mean packages a step: {step_total.mean():.0f}; busiest step of any group: "
        f"{step_total.max():.0f} (induct capacity {cfg.induct_capacity})",
        f"* large_scale, chutes needed at the busiest step (sum of ceil(expected / {cfg.chute_capacity})), "
        f"range over groups: {need.min():.0f}-{need.max():.0f} (the floor has {cfg.n_chutes})",
        f"* large_scale, busiest destination's share of the day, range over groups: "
        f"{100 * share.max(axis=1).min():.1f}-{100 * share.max(axis=1).max():.1f} %; its vehicles a day: "
        f"{vehicles.min():.1f}-{vehicles.max():.1f}",
        f"* large_scale, final departures between hour {hours.min():.1f} and {hours.max():.1f} of the day",
        f"* large_scale, total-variation distance of each group to the mixtures of the other 20: "
        f"{min(loo):.3f}-{max(loo):.3f}; of the out-of-set (Year 5) distributions to the mixtures of all 21: "
        f"{min(out):.3f}-{max(out):.3f}",
        "",
    ]
    return lines


def _baseline_metrics(sc: Scenario, plan: str, days: int) -> list[list[dict]]:
    """Each group's mean metrics under the five baselines (the static plan from the group's own forecast, from
    the floor's ``plan`` forecast, reactive, reactive with its knobs tuned on validation days, random)."""
    cfg, groups, years = sc.config.floor, sc.groups, sc.years()
    table = []
    for g in range(len(groups)):
        cols = []
        for pol, fc in (("static", "group"), ("static", plan), ("reactive", None), ("tuned_reactive", None),
                        ("random", None)):
            f = forecast_distribution(groups, years, fc, g) if fc else None
            cols.append(_rate(sc, make_baseline(pol, cfg, f, seed=0, scenario=sc.name), g, days))
        table.append(cols)
    return table


def _rates_pct(table: list[list[dict]]) -> np.ndarray:
    """(group, baseline) recirculation rates in %."""
    return np.array([[100 * c["recirculation_rate"] for c in row] for row in table])


def _baseline_table(name: str, plan: str, labels: list[str], table: list[list[dict]]) -> list[str]:
    """Per group rate (throughput) under each baseline, then the mean and the worst group."""
    lines = [f"## `{name}`", ""]
    head = (f"| group | label | static (own forecast) | static ({plan} forecast) | reactive | reactive (tuned) "
            "| random |")
    lines += [head, "|" + "---|" * 7]
    for g, cols in enumerate(table):
        cells = " | ".join(f"{100 * c['recirculation_rate']:.2f} ({c['throughput']:.0f})" for c in cols)
        lines.append(f"| {g + 1} | {labels[g]} | {cells} |")
    rates = _rates_pct(table)
    return lines + [
        "",
        "| | static (own) | static (" + plan + ") | reactive | reactive (tuned) | random |",
        "|---|---|---|---|---|---|",
        "| mean | " + " | ".join(f"{v:.2f}" for v in rates.mean(axis=0)) + " |",
        "| worst group | " + " | ".join(f"{v:.2f}" for v in rates.max(axis=0)) + " |",
        "",
    ]


def _induction_shift(rates: np.ndarray, years: list[int]) -> list[str]:
    """The large-scale floor: what a static plan tuned on Year 4 loses on the older years."""
    y = np.array(years)
    old, new = rates[y < 4], rates[y == 4]

    def row(label: str, r: np.ndarray) -> str:
        return f"| {label} | {r[:, 1].mean():.2f} | {r[:, 0].mean():.2f} | {r[:, 1].mean() - r[:, 0].mean():+.2f} |"

    return [
        "### The induction shift",
        "",
        "A static plan tuned on Year 4 (the latest year) against a plan tuned on each group's own",
        "distribution, recirculation rate in %:",
        "",
        "| evaluated on | plan tuned on Year 4 | plan tuned on the group | Year-4 plan's excess |",
        "|---|---|---|---|",
        row("Years 1-3 (16 groups)", old),
        row("Year 4 (5 groups)", new),
        "",
        "Per year (Year-4 plan, mean over the year's groups): "
        + ", ".join(f"Year {k}: {rates[y == k, 1].mean():.2f}" for k in (1, 2, 3, 4))
        + ".",
        "",
    ]


MIXTURE_NOTE = [
    "The mixture forecast is what an operator who does not know the day's group would plan from;",
    "on the simplified floor chutes are never released, so a plan committed at the first step",
    "cannot recover when the busiest destination needs a second chute (the low-mean groups).",
    "",
]


def build(days: int) -> str:
    lines = [
        "# The simulated floors: facts, baseline policies, the induction shift",
        "",
        f"Generated by `{COMMAND.format(days=days)}` ({dt.date.today().isoformat()}); "
        f"{days} seeded days per cell (seed 0), recirculation rate in %, throughput in packages a day.",
        "The policies and the floor are described in [model.md](model.md).",
        "",
    ]
    lines += floor_facts()
    for name, plan in (("simplified", "mixture"), ("large_scale", "year4")):
        sc = Scenario.load(name)
        table = _baseline_metrics(sc, plan, days)
        lines += _baseline_table(name, plan, sc.groups.labels, table)
        if name == "large_scale":
            lines += _induction_shift(_rates_pct(table), sc.years())
        else:
            lines += MIXTURE_NOTE
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--days", type=int, default=3)
    p.add_argument("--out", default="-")
    args = p.parse_args(argv)
    text = build(args.days)
    if args.out == "-":
        sys.stdout.write(text + "\n")
    else:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
