"""Evaluate policies on induction groups: per-group means over days and seeds, and the summaries the
paper's tables use (mean +- std over groups, the worst group)."""

from __future__ import annotations

from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Callable, Iterator, Sequence

import numpy as np

from chute_mapper.mapping.policy import Policy
from chute_mapper.mapping.runner import run_day
from sim_node.config import FloorConfig
from sim_node.floor import DayMetrics, Floor
from sim_node.induction import GroupSet, InductionDistribution

METRICS = ("recirculation_rate", "throughput", "recirculation_amount", "missed_departure", "chutes_assigned",
           "total_reward")
LOWER_IS_BETTER = ("recirculation_rate", "recirculation_amount", "missed_departure")


@dataclass(frozen=True)
class GroupResult:
    policy: str
    group: int  # 1-based
    label: str
    days: list[DayMetrics]
    reports: list[dict] = field(default_factory=list)  # the policy's day_report() of each day (empty: none)

    def mean(self, key: str) -> float:
        return float(np.mean([getattr(d, key) for d in self.days]))

    def to_dict(self) -> dict:
        out = {"policy": self.policy, "group": self.group, "label": self.label, "n_days": len(self.days)}
        out.update({k: self.mean(k) for k in METRICS})
        return out


DayReporter = Callable[[int, int], None]  # called after each test day with (days done, days in the call)
_reporter: ContextVar[DayReporter | None] = ContextVar("evaluation_day_reporter", default=None)


@contextmanager
def days_reported_to(on_day: DayReporter) -> Iterator[None]:
    """Within the block, ``evaluate`` calls given no ``on_day`` report their test days to this one: how a command
    shows progress for evaluations that a library function runs for it (a trainer's validation runs and test days)."""
    token = _reporter.set(on_day)
    try:
        yield
    finally:
        _reporter.reset(token)


def evaluate(floor: Floor, policy: Policy, groups: Sequence[int], days: int, seeds: Sequence[int],
             labels: Sequence[str], on_day: DayReporter | None = None) -> list[GroupResult]:
    """``groups`` 0-based; every (seed, day) pair is one test day, the same for every policy.

    ``on_day(done, total)`` is called after each test day (a progress bar); without it, and outside
    ``days_reported_to``, evaluation is silent."""
    report = on_day or _reporter.get()
    total, done = len(groups) * len(seeds) * days, 0
    out = []
    for g in groups:
        metrics, reports = [], []
        for s in seeds:
            for d in range(days):
                metrics.append(run_day(floor, policy, g, s, d))
                reports.append(policy.day_report())
                done += 1
                if report is not None:
                    report(done, total)
        out.append(GroupResult(policy.name, g + 1, labels[g], metrics, reports if any(reports) else []))
    return out


def evaluate_distributions(cfg: FloorConfig, policy: Policy, distributions: Sequence[InductionDistribution],
                           days: int, seeds: Sequence[int], on_day: DayReporter | None = None) -> list[GroupResult]:
    """``evaluate`` on days drawn from distributions that are not the floor's groups (outside the ambiguity set:
    they may differ in volume, so each gets a floor of its own); result k is distribution k (``group`` k + 1)."""
    report = on_day or _reporter.get()
    total = len(distributions) * len(seeds) * days
    out = []
    for k, dist in enumerate(distributions):
        def counted(done: int, _n: int, k: int = k) -> None:
            if report is not None:
                report(k * len(seeds) * days + done, total)

        r = evaluate(Floor(cfg, GroupSet([dist])), policy, [0], days, seeds, [dist.name], on_day=counted)[0]
        out.append(GroupResult(r.policy, k + 1, dist.name, r.days, r.reports))
    return out


def summarise(results: Sequence[GroupResult], key: str = "recirculation_rate") -> dict[str, float]:
    v = np.array([r.mean(key) for r in results])
    worst = int(np.argmax(v)) if key in LOWER_IS_BETTER else int(np.argmin(v))
    return {"mean": float(v.mean()), "std": float(v.std()), "worst": float(v[worst]),
            "worst_group": results[worst].group}


METRIC_COLUMNS = (
    ("recirculation_rate", "recirc rate", lambda v: f"{100 * v:8.2f}%"),
    ("throughput", "throughput", lambda v: f"{v:10.1f}"),
    ("recirculation_amount", "recirc amount", lambda v: f"{v:10.1f}"),
    ("missed_departure", "missed", lambda v: f"{v:8.1f}"),
    ("chutes_assigned", "chutes", lambda v: f"{v:8.1f}"),
    ("fallback_steps", "fallbacks", lambda v: f"{v:5.1f}"),
)


def format_table(rows: list[tuple[str, dict]], first: str = "day") -> str:
    head = f"{first:>14s} " + " ".join(f"{label:>13s}" for _, label, _ in METRIC_COLUMNS)
    lines = [head, "-" * len(head)]
    for name, m in rows:
        lines.append(f"{name:>14s} " + " ".join(f"{fmt(m[key]):>13s}" for key, _, fmt in METRIC_COLUMNS))
    return "\n".join(lines)
