"""docs/learning_ablation.md: the evidence behind the learner settings of each floor (docs/learning.md).

Rebuild: .venv/bin/python -m chute_mapper.reports.ablation --runs runs/ablation --out docs
(about half an hour on a 2-core machine; finished runs under --runs are reused).

Each floor's section is measured first (``measure_*``: training and evaluation, returning a dataclass) and
written second (``*_markdown``: the table), so the numbers can be checked without the Markdown.
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys
from dataclasses import dataclass
from pathlib import Path

from chute_mapper.learning.learned_policy import load_policy
from chute_mapper.learning.training.config import TrainConfig, default_train_config
from chute_mapper.mapping.baselines import ForecastStaticPolicy, ReactivePolicy
from chute_mapper.mapping.evaluation import evaluate, summarise
from chute_mapper.reports import cb_ceiling, levers
from chute_mapper.reports.runs import RunSet
from chute_mapper.reports.sections import keep_sections
from chute_mapper.sweep.engine import SweepError, add_engine_arguments
from sim_node.scenario import Scenario

COMMAND = ".venv/bin/python -m chute_mapper.reports.ablation --runs runs/ablation --out docs"
SIMPLIFIED_TDS = ("joint", "per_agent", "priced")
LARGE_SETTINGS = (("per_agent", "q_noise"), ("joint", "q_noise"), ("per_agent", "per_agent"),
                  ("per_agent", "uniform_joint"))


def _run(runs: RunSet, sc: Scenario, cfg: TrainConfig, out: Path, groups) -> Path:
    """MARL (seed 0) on ``groups``: listed while ``runs`` collects, read back after the sweep."""
    return runs("marl", sc, cfg, 0, out, groups=groups, command="(ablation) marl")


@dataclass
class SimplifiedAblation:
    """Recirculation rates (fractions) of each TD target on the simplified floor."""

    episodes: int
    days: int
    alone: dict[str, tuple[float, float]]  # td -> % rate of the group-specific policy on group 1 and on group 9
    all_groups: dict[str, dict]  # td -> ``summarise`` of MARL trained on all groups
    optimum: dict[int, float]  # 0-based group -> the static plan from its own forecast


@dataclass
class LargeAblation:
    """Recirculation rates of MARL (Year 4) per TD target and exploration on the large-scale floor."""

    episodes: int
    days: int
    reactive: dict  # ``summarise`` of the reactive baseline on the Year-4 groups
    settings: dict[tuple[str, str], dict]  # (td, exploration) -> ``summarise`` of the trained policy


def simplified_runs(runs: RunSet) -> dict[tuple[str, str], Path]:
    """(td, groups 'group1' / 'group9' / 'all') -> its run: each TD target on groups 1 and 9 alone and on all."""
    sc, base = Scenario.load("simplified"), default_train_config("simplified")
    out = {}
    for td in SIMPLIFIED_TDS:
        cfg = base.with_overrides(td=td, double_q=(td == "joint"))
        for name, groups in (("group1", [0]), ("group9", [8]), ("all", list(range(9)))):
            out[td, name] = _run(runs, sc, cfg, runs.root / "simplified" / f"{td}_{name}", groups)
    return out


def measure_simplified(runs: RunSet, days: int) -> SimplifiedAblation:
    """Test each TD target's runs (finished) and the static plans from each group's own forecast."""
    sc = Scenario.load("simplified")
    base = default_train_config("simplified")
    paths = simplified_runs(runs)
    floor = sc.floor()
    own = ForecastStaticPolicy(sc.config.floor, sc.groups, sc.years(), "group")
    opt = {g: evaluate(floor, own, [g], days, [0], sc.groups.labels)[0].mean("recirculation_rate") for g in (0, 8)}

    def test(p: Path, groups: list[int]):
        return evaluate(floor, load_policy(p, sc.config.floor), groups, days, [0], sc.groups.labels)

    alone, all_groups = {}, {}
    for td in SIMPLIFIED_TDS:
        alone[td] = tuple(100 * test(paths[td, f"group{g + 1}"], [g])[0].mean("recirculation_rate") for g in (0, 8))
        all_groups[td] = summarise(test(paths[td, "all"], list(range(9))))
    return SimplifiedAblation(base.episodes, days, alone, all_groups, opt)


def simplified_markdown(a: SimplifiedAblation) -> list[str]:
    L = [
        "## Simplified floor: the TD target",
        "",
        f"{a.episodes} episodes, seed 0, tested on {a.days} day(s) per group. Group-specific policies are tested on "
        "their own group; the static plan from the group's own forecast is close to that group's optimum.",
        "",
        "| TD target | group 1 (mu=-4) alone | group 9 (mu=4) alone | MARL on all groups: mean | MARL: worst group |",
        "|---|---|---|---|---|",
    ]
    for td in SIMPLIFIED_TDS:
        (g1, g9), s = a.alone[td], a.all_groups[td]
        L.append(f"| {td}{' (double DQN)' if td == 'joint' else ''} | {g1:.2f} | {g9:.2f} | {100 * s['mean']:.2f} | "
                 f"{100 * s['worst']:.2f} |")
    L.append(f"| static plan from the group's own forecast | {100 * a.optimum[0]:.2f} | {100 * a.optimum[8]:.2f} | | |")
    L.append("")
    return L


def large_runs(runs: RunSet, episodes: int) -> dict[tuple[str, str], Path]:
    """(td, exploration) -> MARL trained on Year 4 with them."""
    sc = Scenario.load("large_scale")
    base = default_train_config("large_scale").with_overrides(episodes=episodes)
    y4 = [g for g, y in enumerate(sc.years()) if y == 4]
    return {(td, expl): _run(runs, sc, base.with_overrides(td=td, exploration=expl),
                             runs.root / "large_scale" / f"{td}_{expl}", y4)
            for td, expl in LARGE_SETTINGS}


def measure_large(runs: RunSet, days: int, episodes: int) -> LargeAblation:
    """Test each (td, exploration) run (finished) and the reactive rule on the Year-4 groups."""
    sc = Scenario.load("large_scale")
    floor = sc.floor()
    y4 = [g for g, y in enumerate(sc.years()) if y == 4]
    reactive = summarise(evaluate(floor, ReactivePolicy(sc.config.floor), y4, days, [0], sc.groups.labels))
    settings = {}
    for (td, expl), p in large_runs(runs, episodes).items():
        pol = load_policy(p, sc.config.floor)
        settings[td, expl] = summarise(evaluate(floor, pol, y4, days, [0], sc.groups.labels))
    return LargeAblation(episodes, days, reactive, settings)


def large_markdown(a: LargeAblation) -> list[str]:
    L = [
        "## Large-scale floor: the TD target and the exploration",
        "",
        f"MARL trained on Year 4 for {a.episodes} episodes (seed 0), tested on {a.days} day(s) of each Year-4 group; "
        f"recirculation rate %. The reactive baseline there: {100 * a.reactive['mean']:.2f}% "
        f"(worst {100 * a.reactive['worst']:.2f}%).",
        "",
        "| TD target | exploration | mean | worst group |",
        "|---|---|---|---|",
    ]
    for (td, expl), s in a.settings.items():
        L.append(f"| {td} | {expl} | {100 * s['mean']:.2f} | {100 * s['worst']:.2f} |")
    L.append("")
    return L


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", default="runs/ablation")
    p.add_argument("--out", default="docs")
    p.add_argument("--days", type=int, default=3)
    p.add_argument("--large-episodes", type=int, default=100)
    add_engine_arguments(p)
    args = p.parse_args(argv)
    out = Path(args.out)
    runs = RunSet(Path(args.runs))
    simplified_runs(runs)
    large_runs(runs, args.large_episodes)
    try:
        runs.sweep("serial" if args.serial else "ray", args.ray_address, retrain=False, num_cpus=args.ray_cpus)
    except SweepError as exc:
        print(f"ablation: error: {exc}", file=sys.stderr)
        return 1
    body = simplified_markdown(measure_simplified(runs, args.days))
    body += large_markdown(measure_large(runs, args.days, args.large_episodes))
    head = [
        "# Learner settings: the measurements behind them",
        "",
        f"Generated by `{COMMAND}` ({dt.date.today().isoformat()}). What the settings are and why: "
        "[learning.md](learning.md).",
        "",
    ]
    out.mkdir(parents=True, exist_ok=True)
    doc = out / "learning_ablation.md"  # keeps the sections chute_mapper.reports.levers and .cb_ceiling write
    doc.write_text(keep_sections(doc, "\n".join(head + body) + "\n",
                                 [(levers.START, levers.END), (cb_ceiling.START, cb_ceiling.END)]))
    print(f"wrote {out / 'learning_ablation.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
