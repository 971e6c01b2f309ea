"""How often any predictor could name the worst group: the ceiling on Q_CB's hit rate, on both floors.

Rebuild (reads finished runs only; about 10 minutes on one core):
    .venv/bin/python -m chute_mapper.reports.cb_ceiling --out docs

Issue 10 asks Q_CB to name a step's true worst group at >= 80 % of steps. The truth is the argmin of the groups'
targets on one draw of the step's packages, which the predictor cannot see; ``cb_ceiling.hit_ceiling`` measures
what seeing the state allows. Each row is one trained policy with the Q_CB that guided it: the report's DRMARL
(with Q_CB) (Q_CB fitted once on its MARL policy's states, Algorithm 1) on the MARL policy's states and on its
own, the levers' simplified runs whose Q_CB was fitted once with full feedback (``cb.feedback: full``), on the
same two, and the levers' runs whose Q_CB was refitted online on the policy's own states (the Q_CB kept with the
selected checkpoint, or with 'last checkpoint' the one training ended with, beside the final policy). The numbers go to
``docs/cb_ceiling.json`` and a section of ``docs/learning_ablation.md`` (between the ``cb_ceiling`` markers).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from chute_mapper.learning.learned_policy import load_policy
from chute_mapper.learning.model_io import load_model
from chute_mapper.learning.training.cb_ceiling import hit_ceiling
from chute_mapper.reports.runs import judging_config
from chute_mapper.reports.sections import write_section
from sim_node.scenario import Scenario

COMMAND = ".venv/bin/python -m chute_mapper.reports.cb_ceiling --out docs"
START, END = "<!-- cb_ceiling:start -->", "<!-- cb_ceiling:end -->"
TITLE = "# Learner settings: the measurements behind them"


@dataclass(frozen=True)
class Case:
    """One policy and the Q_CB that guided it, judged against one truth (the value of the next state by
    ``value``: the MARL policy Q_CB was fitted with, or the policy itself)."""

    floor: str
    method: str
    states: str  # whose greedy days: "MARL's" or "its own"
    seed: int
    policy: Path
    cb: Path
    value: Path


def cases(report: Path, levers: Path) -> list[Case]:
    """Every case whose runs are finished under ``report`` (results report) and ``levers`` (levers report)."""
    out = []
    for floor in ("simplified", "large_scale"):
        for d in sorted((report / floor).glob("seed_*/drmarl_cb")):
            seed, marl = int(d.parent.name.split("_")[1]), d / "prereq_cb" / "marl"
            out += [Case(floor, "DRMARL (with Q_CB), Q_CB fitted once", "MARL's", seed, marl, d / "prereq_cb", marl),
                    Case(floor, "DRMARL (with Q_CB), Q_CB fitted once", "its own", seed, d, d / "prereq_cb", marl)]
    for d in sorted((levers / "qcb_simplified").glob("seed*/cb_full_feedback")):
        seed, marl = int(d.parent.name[4:]), d / "prereq_cb" / "marl"
        method = "DRMARL (with Q_CB), Q_CB fitted once with full feedback"
        out += [Case("simplified", method, "MARL's", seed, marl, d / "prereq_cb", marl),
                Case("simplified", method, "its own", seed, d, d / "prereq_cb", marl)]
    for slug, method in (("cb_online_per_agent", "DRMARL, Q_CB refitted online"),
                         ("cb_online_full_feedback", "DRMARL, Q_CB refitted online with full feedback"),
                         ("cb_online_full_feedback_probe2",
                          "DRMARL, Q_CB refitted online with full feedback, probe every 2nd step"),
                         ("cb_online", "DRMARL (joint TD), Q_CB refitted online"),
                         ("cb_online_price0.1", "DRMARL (chute price 0.1), Q_CB refitted online"),
                         ("cb_online_full_feedback_price0.1",
                          "DRMARL (chute price 0.1), Q_CB refitted online with full feedback"),
                         ("cb_online_full_feedback_price0.1_random2",
                          "DRMARL (chute price 0.1), Q_CB refitted online with full feedback, probes at random "
                          "steps, one in 2"),
                         ("cb_online_full_feedback_price0.1_random2_final",
                          "DRMARL (chute price 0.1), Q_CB refitted online with full feedback, probes at random "
                          "steps, one in 2, last checkpoint")):
        for d in sorted((levers / "qcb_simplified").glob(f"seed*/{slug}")):
            out.append(Case("simplified", method, "its own", int(d.parent.name[4:]), d, d / "q_cb_online", d))
    for d in sorted((levers / "Q_CB_online").glob("seed*")):
        out.append(Case("large_scale", "DRMARL (induction rule), Q_CB refitted online", "its own",
                        int(d.name[4:]), d, d / "q_cb_online", d))
    return [c for c in out if all((p / "manifest.json").is_file() for p in (c.policy, c.cb, c.value))]


def measure(all_cases: list[Case], days: dict[str, int], draws: int, seed: int) -> list[dict]:
    rows = []
    for c in all_cases:
        sc = Scenario.load(c.floor)
        policy = load_policy(c.policy, sc.config.floor)
        cfg = judging_config(c.floor, c.policy, policy.observation.name)
        cb = load_model(c.cb, sc.config.floor, kind="cb").net
        value = load_model(c.value, sc.config.floor).net
        h = hit_ceiling(sc, cfg, policy.net, days[c.floor], seed, draws, cb=cb, value_net=value)
        rows.append({"floor": c.floor, "method": c.method, "states": c.states, "seed": c.seed, **h.to_dict()})
        print(f"{c.floor} {c.method} on {c.states} states, seed {c.seed}: ceiling {100 * h.ceiling:.0f} %, "
              f"Q_CB {100 * h.cb_hit_rate:.0f} % ({h.steps} steps)", file=sys.stderr, flush=True)
    return rows


def _pct(xs: list[float]) -> str:
    return f"{100 * np.mean(xs):.0f} % ({', '.join(f'{100 * x:.0f}' for x in xs)})"


def markdown(m: dict) -> list[str]:
    rows, days = m["rows"], m["days"]
    L = [START, "", "### Q_CB's hit rate against what any predictor could reach", "",
         f"Generated by `{COMMAND}` ({m['date']}; `chute_mapper/learning/training/cb_ceiling.py`). Q_CB's hit rate "
         "counts the steps at which argmin Q_CB is the group whose target (the step's scaled reward plus gamma times "
         "the value of the next state, eq. 17) is worst on the day's own draw of packages. A predictor sees the state "
         "and the action, not that draw. Here each step is also advanced under "
         f"{m['draws']} fresh draws of the day's noise (the day itself goes on under its own): the group most often "
         "worst over those draws is the best pick any predictor of the state can make, and its hit rate is the "
         "**ceiling**. 'Q_CB names the expected worst group' counts how often Q_CB picks the group worst on average "
         "over the draws (what its regression aims at). Test days: "
         + ", ".join(f"{days[f]} on the {f} floor" for f in days) + f" (seed {m['test_seed']}); a random pick hits "
         "1 / groups.", "",
         "| floor | method | states | seeds | ceiling | Q_CB hit rate | Q_CB names the expected worst group | "
         "random pick |", "|---|---|---|---|---|---|---|---|"]
    floors = list(dict.fromkeys(r["floor"] for r in rows))
    keys = sorted(dict.fromkeys((r["floor"], r["method"], r["states"]) for r in rows),
                  key=lambda k: floors.index(k[0]))  # by floor, in the order measured within one
    for k in keys:
        rs = [r for r in rows if (r["floor"], r["method"], r["states"]) == k]
        L.append(f"| {k[0]} | {k[1]} | {k[2]} | {', '.join(str(r['seed']) for r in rs)} | "
                 f"{_pct([r['ceiling'] for r in rs])} | {_pct([r['cb_hit_rate'] for r in rs])} | "
                 f"{_pct([r['cb_expected_hit_rate'] for r in rs])} | {100 * rs[0]['random_hit_rate']:.0f} % |")
    return L + ["", *_reading(rows), "", END]


def _reading(rows: list[dict]) -> list[str]:
    """What the table says about the issue's 80 % goal, floor by floor, from the numbers."""
    out = []
    for floor in dict.fromkeys(r["floor"] for r in rows):
        rs = [r for r in rows if r["floor"] == floor]
        ceil = [r["ceiling"] for r in rs]
        own = [r for r in rs if r["states"] == "its own"]
        means = {m: np.mean([r["cb_hit_rate"] for r in own if r["method"] == m])
                 for m in dict.fromkeys(r["method"] for r in own)}
        best = max(means, key=means.get) if means else None
        best_cb = means[best] if best else float("nan")
        if max(ceil) < 0.8:
            out.append(f"- {floor}: the ceiling is {100 * min(ceil):.0f}–{100 * max(ceil):.0f} %, below the issue's "
                       "80 %: on this floor the realised worst group is decided by the step's draw of packages more "
                       "often than not, so no predictor of the state can reach the goal as the issue states it. The "
                       "goal that can be met is a share of the ceiling, or the regret of the pick (Fig. 9 analog in "
                       f"results.md). The best Q_CB here reaches {100 * best_cb:.0f} % on its policy's own states.")
        else:
            verdict = ("the goal is met" if best_cb >= 0.8 else "the gap is the predictor's")
            out.append(f"- {floor}: the ceiling is {100 * min(ceil):.0f}–{100 * max(ceil):.0f} %: the goal is "
                       f"within reach of a predictor of the state, and the best Q_CB on its policy's own states "
                       f"reaches {100 * best_cb:.0f} % ({best}): {verdict}.")
    return out


def write(m: dict, out: Path) -> None:
    (out / "cb_ceiling.json").write_text(json.dumps(m, indent=1) + "\n")
    write_section(out / "learning_ablation.md", START, END, "\n".join(markdown(m)), TITLE)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--report-runs", default="runs/report", help="the results report's runs")
    p.add_argument("--levers-runs", default="runs/levers", help="the levers report's runs")
    p.add_argument("--out", default="docs")
    p.add_argument("--draws", type=int, default=16, help="fresh draws of the noise per step (default 16)")
    p.add_argument("--simplified-days", type=int, default=20, help="test days per simplified policy (default 20)")
    p.add_argument("--large-days", type=int, default=1, help="test days per large-floor policy (default 1)")
    p.add_argument("--test-seed", type=int, default=901)
    args = p.parse_args(argv)
    found = cases(Path(args.report_runs), Path(args.levers_runs))
    if not found:
        print(f"cb_ceiling: error: no finished runs under {args.report_runs} or {args.levers_runs} "
              "(make report, make levers)", file=sys.stderr)
        return 1
    days = {"simplified": args.simplified_days, "large_scale": args.large_days}
    m = {"date": dt.date.today().isoformat(), "draws": args.draws, "test_seed": args.test_seed, "days": days,
         "rows": measure(found, days, args.draws, args.test_seed)}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write(m, out)
    print(f"wrote {out / 'learning_ablation.md'} and {out / 'cb_ceiling.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
