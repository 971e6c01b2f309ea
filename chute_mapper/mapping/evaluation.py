"""Evaluate policies on induction groups: per-group means over days and seeds, and the summaries the
paper's tables use (mean +- std over groups, the worst group)."""

from __future__ import annotations

from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Callable, Iterator, Sequence

import numpy as np

from chute_mapper.mapping.policy import Policy
from chute_mapper.mapping.runner import run_day
from sim_node.floor import DayMetrics, Floor

METRICS = ("recirculation_rate", "throughput", "recirculation_amount", "missed_departure", "chutes_assigned",
           "total_reward")
LOWER_IS_BETTER = ("recirculation_rate", "recirculation_amount", "missed_departure")


@dataclass(frozen=True)
class GroupResult:
    policy: str
    group: int  # 1-based
    label: str
    days: list[DayMetrics]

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
        metrics = []
        for s in seeds:
            for d in range(days):
                metrics.append(run_day(floor, policy, g, s, d))
                done += 1
                if report is not None:
                    report(done, total)
        out.append(GroupResult(policy.name, g + 1, labels[g], metrics))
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
