"""``chute-mapper``: one command-line entry point with subcommands.

Errors in what the user gave (a scenario file, a group number, a model directory) are printed as one
line naming the input, with exit status 2; a traceback means a bug.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Sequence

from sim_node.config import ConfigError
from sim_node.scenario import Scenario

from .baselines import BASELINES, forecast_distribution, make_baseline
from .runner import RunResult, simulate

METRIC_COLUMNS = (
    ("recirculation_rate", "recirc rate", lambda v: f"{100 * v:8.2f}%"),
    ("throughput", "throughput", lambda v: f"{v:10.1f}"),
    ("recirculation_amount", "recirc amount", lambda v: f"{v:10.1f}"),
    ("missed_departure", "missed", lambda v: f"{v:8.1f}"),
    ("chutes_assigned", "chutes", lambda v: f"{v:8.1f}"),
    ("fallback_steps", "fallbacks", lambda v: f"{v:5.1f}"),
)


class UsageError(Exception):
    """Bad input from the user; printed without a traceback."""


def format_table(rows: list[tuple[str, dict]], first: str = "day") -> str:
    head = f"{first:>14s} " + " ".join(f"{label:>13s}" for _, label, _ in METRIC_COLUMNS)
    lines = [head, "-" * len(head)]
    for name, m in rows:
        lines.append(f"{name:>14s} " + " ".join(f"{fmt(m[key]):>13s}" for key, _, fmt in METRIC_COLUMNS))
    return "\n".join(lines)


def _load_scenario(name: str) -> Scenario:
    try:
        return Scenario.load(name)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None


def cmd_simulate(args: argparse.Namespace) -> int:
    scenario = _load_scenario(args.scenario)
    try:
        g = scenario.group_index(args.group)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    cfg = scenario.config.floor
    try:
        forecast = None
        if args.policy == "static":
            forecast = forecast_distribution(scenario.groups, scenario.years(), args.forecast, g)
        policy = make_baseline(args.policy, cfg, forecast, seed=args.seed)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    result = simulate(scenario.floor(), policy, g, args.days, args.seed)
    print_run(result, scenario, args.json, extra={"forecast": args.forecast if args.policy == "static" else None})
    return 0


def print_run(result: RunResult, scenario: Scenario, as_json: bool, extra: dict | None = None) -> None:
    if as_json:
        out = {
            "scenario": scenario.name,
            "policy": result.policy,
            "group": result.group,
            "group_label": scenario.groups.labels[result.group - 1],
            "seed": result.seed,
            "days": [d.to_dict() for d in result.days],
            "mean": result.mean(),
        }
        out.update({k: v for k, v in (extra or {}).items() if v is not None})
        print(json.dumps(out, indent=2))
        return
    label = scenario.groups.labels[result.group - 1]
    print(f"scenario {scenario.name}, policy {result.policy}, group {result.group} ({label}), seed {result.seed}")
    rows = [(str(i), d.to_dict()) for i, d in enumerate(result.days)]
    rows.append(("mean", result.mean()))
    print(format_table(rows))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="chute-mapper", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("simulate", help="run simulated days with a baseline policy and print the metrics")
    s.add_argument("--scenario", default="simplified", help="simplified, large_scale, or a scenario YAML file")
    s.add_argument("--policy", default="reactive", choices=BASELINES)
    s.add_argument("--group", type=int, default=1, help="induction group, numbered from 1 as in the paper")
    s.add_argument("--days", type=int, default=1)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument(
        "--forecast",
        default="group",
        help="static policy's forecast: group (its own group), mixture (all groups), yearN (e.g. year4)",
    )
    s.add_argument("--json", action="store_true", help="print JSON instead of a table")
    s.set_defaults(func=cmd_simulate)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "days", 1) is not None and getattr(args, "days", 1) < 1:
        parser.error(f"--days must be >= 1, got {args.days}")
    try:
        return args.func(args)
    except UsageError as exc:
        print(f"chute-mapper: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
