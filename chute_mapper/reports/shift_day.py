"""``chute-mapper shift BAG``: the shift monitor run over each recorded day of a bag (issue 11).

For each complete recorded day (bag.recorded.read_days: its per-step arrivals) the monitor of a model (default:
the shipped model of the recorded floor) is run from the day's first step; the command prints the top groups'
weights and the statistic against its threshold through the day, and when the flag was raised, and draws a PNG
per day: the weights as a stacked area over the day, and the statistic against its threshold.

A bag recorded with the guarded mapper (issue 11) also holds what the mapper's own monitor said live: its readings
(``mapper/shift``) and its day report (``mapper/day_report``: monitor on or off, guard, flag, switches). Those are
printed next to the monitor run here (a ``live`` column, and a line per day), so the two can be compared.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from chute_mapper.bag.recorded import read_days  # noqa: E402
from chute_mapper.learning.model_io import read_manifest, resolve_model  # noqa: E402
from chute_mapper.learning.monitor_io import load_monitor  # noqa: E402
from chute_mapper.mapping.shift import ShiftMonitor, ShiftReading  # noqa: E402

SHOWN_GROUPS = 6  # groups drawn on their own in the stacked area; the rest are one band


@dataclass
class DayTrace:
    day: int
    date: dt.date
    group: int | None  # 1-based, as the simulator reported it
    readings: list[ShiftReading]
    live: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)  # step -> the mapper's recorded reading
    mapper_report: dict[str, Any] | None = None  # the mapper's recorded day report

    @property
    def flagged_at(self) -> int | None:
        return self.readings[-1].flagged_since if self.readings else None


@dataclass
class BagTrace:
    bag: Path
    model: Path
    model_name: str
    step_minutes: float
    monitor: ShiftMonitor
    days: list[DayTrace]


def trace_bag(bag: str | Path, model: str = "default") -> BagTrace:
    """Run the model's monitor over every complete day of ``bag`` (BagError, ModelError name what is wrong)."""
    days = read_days(bag)
    scenario = days[0].scenario
    path = resolve_model(model, scenario.name)
    monitor = load_monitor(path, scenario.floor)
    traces = [DayTrace(d.day, d.date, d.group, monitor.run_day(d.arrivals), d.shift, d.mapper_report) for d in days]
    return BagTrace(Path(bag), path, read_manifest(path).name, scenario.floor.step_minutes, monitor, traces)


def clock(step: int, step_minutes: float) -> str:
    """Time into the day at the end of ``step`` as h:mm."""
    minutes = int(round((step + 1) * step_minutes))
    return f"{minutes // 60}:{minutes % 60:02d}"


def mapper_line(day: DayTrace, step_minutes: float) -> str | None:
    """What the mapper recorded about the day (its day report), or None when the bag has no mapper day report."""
    r = day.mapper_report
    if r is None:
        return None
    if r.get("monitor") != "on":
        return f"  recorded by the mapper: shift monitor off ({r.get('monitor_error')}), guard {r.get('guard')}"
    f, g = r.get("flagged_at"), r.get("guard_from")
    flag = f"flagged at step {f} ({clock(f, step_minutes)})" if f is not None else "not flagged"
    took = f", {r.get('guard')} mapped from step {g}" if g is not None else ""
    stopped = f"; its monitor stopped: {r['monitor_error']}" if r.get("monitor_error") else ""
    return (f"  recorded by the mapper: guard {r.get('guard')}, {flag}{took}; {r.get('switches')} switch(es), "
            f"{r.get('guard_decisions')} of {r.get('decisions')} decisions by the guard{stopped}")


def day_lines(trace: BagTrace, day: DayTrace, every_hours: float = 1.0) -> list[str]:
    """The day's summary line and a row per ``every_hours``: top groups' weights and the statistic (and the
    statistic the mapper recorded live at that step, when the bag has it)."""
    sm = trace.step_minutes
    group = f", group {day.group}" if day.group is not None else ""
    f = day.flagged_at
    flag = f"flagged at step {f} ({clock(f, sm)} into the day)" if f is not None else "not flagged"
    live = " live" if day.live else ""
    lines = [f"day {day.day} ({day.date}{group}): {flag}"]
    mapper = mapper_line(day, sm)
    if mapper:
        lines.append(mapper)
    lines.append(f"  {'time':>5s} {'step':>4s} {'statistic':>9s}{'  live' if live else ''} {'threshold':>9s} "
                 f"{'out':>3s}  top groups (weight)")
    every = max(1, int(round(every_hours * 60 / sm)))
    shown = [r for r in day.readings if (r.step + 1) % every == 0 or r.step == len(day.readings) - 1]
    for r in shown:
        tops = ", ".join(f"{label} {w:.2f}" for _, label, w in r.top_groups)
        rec = day.live.get(r.step)
        rec_stat = (f" {float(rec['statistic'][0]):>5.2f}" if rec is not None else f" {'-':>5s}") if live else ""
        lines.append(f"  {clock(r.step, sm):>5s} {r.step:>4d} {r.statistic:>9.2f}{rec_stat} {r.threshold:>9.2f} "
                     f"{'yes' if r.out_of_set else 'no':>3s}  {tops}")
    return lines


def plot_day(trace: BagTrace, day: DayTrace, path: Path) -> Path:
    """Stacked area of the weights over the day (the heaviest groups of the day, the rest as one band) above the
    statistic against its threshold, with the flag's step marked."""
    hours = (np.arange(len(day.readings)) + 1) * trace.step_minutes / 60
    w = np.stack([r.weights for r in day.readings])  # (T, G)
    labels = trace.monitor.groups.labels
    order = np.argsort(-w.max(axis=0), kind="stable")[:SHOWN_GROUPS]
    bands = [w[:, g] for g in order] + [w.sum(axis=1) - w[:, order].sum(axis=1)]
    names = [labels[g] for g in order] + ["other groups"]
    fig, (top, low) = plt.subplots(2, 1, figsize=(7.4, 5.6), sharex=True, height_ratios=(1.2, 1))
    top.stackplot(hours, *bands, labels=names, alpha=0.85)
    top.set_ylim(0, 1)
    top.set_ylabel("mixture weight")
    top.set_title(f"{trace.bag.name}, day {day.day} ({day.date}): shift monitor of {trace.model_name}")
    top.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    low.plot(hours, [r.statistic for r in day.readings], lw=1.4, label="statistic")
    low.axhline(day.readings[0].threshold, color="tab:red", ls="--", lw=1.2, label="threshold")
    if day.flagged_at is not None:
        for ax in (top, low):
            ax.axvline((day.flagged_at + 1) * trace.step_minutes / 60, color="black", lw=1.0, ls=":")
        low.plot([], [], color="black", lw=1.0, ls=":", label="flag raised")
    low.set_xlabel("hours into the day")
    low.set_ylabel("standardised deviance")
    low.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    for ax in (top, low):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def png_paths(out: Path, n_days: int) -> list[Path]:
    """One PNG per day: ``out`` itself for one day, else ``out``'s stem with ``_dayK`` per day."""
    if n_days == 1:
        return [out]
    return [out.with_name(f"{out.stem}_day{k}{out.suffix or '.png'}") for k in range(n_days)]
