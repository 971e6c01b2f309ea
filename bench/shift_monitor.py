"""Shift monitor (issue 11): per-step update time on the large floor, and the calibration's wall time.

Run: .venv/bin/python bench/shift_monitor.py [--calibration-days 2000] [--days 20]
Goal (issue 11): the per-step update "well under a millisecond" on the large floor (120 destinations,
21 groups, 132 steps). Timed: ``ShiftMonitor.update`` (input checks, the fit, the statistic) on fresh
in-set days (single groups and Dirichlet mixtures) and on the Year-5 distributions, every step of every
day, by the wall clock and by the thread's CPU time (the same without the preemption of a busy machine);
the day's sampling is outside the timer. The calibration is timed as ``calibrate`` runs it (sampling
included), and its false-alarm rate is rechecked on as many fresh in-set days.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import numpy as np  # noqa: E402

from chute_mapper.mapping.shift import ShiftGroups, ShiftMonitor, calibrate, in_set_day  # noqa: E402
from sim_node.scenario import Scenario  # noqa: E402

FRESH_SEED = 515151  # not the calibration's seed


def timed_day(monitor: ShiftMonitor, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray, int | None]:
    """Per-step update times (s) of one day, wall clock and this thread's CPU, and the step it was flagged at."""
    monitor.reset()
    wall, cpu = np.empty(len(counts)), np.empty(len(counts))
    for t, row in enumerate(counts):
        start, start_cpu = time.perf_counter(), time.thread_time()
        reading = monitor.update(t, row)
        wall[t], cpu[t] = time.perf_counter() - start, time.thread_time() - start_cpu
    return wall, cpu, reading.flagged_since


def report(label: str, days: list[tuple[np.ndarray, np.ndarray, int | None]]) -> None:
    """Wall clock (what the mapper waits for) and CPU time (the same without other processes' preemption)."""
    for clock, k in (("wall", 0), ("CPU", 1)):
        us = 1e6 * np.concatenate([d[k] for d in days])
        per_step = 1e6 * np.mean(np.stack([d[k] for d in days]), axis=0)
        print(f"  {label:<12s} {clock:<4s} update mean {us.mean():5.0f} us, p50 {np.median(us):5.0f}, "
              f"p99 {np.quantile(us, 0.99):5.0f}, max {us.max():6.0f}; over 1 ms: {np.mean(us > 1000):.2%} of "
              f"steps; first 6 steps {per_step[:6].mean():.0f} us, last 6 {per_step[-6:].mean():.0f} us")
    print(f"  {label:<12s} days flagged: {np.mean([d[2] is not None for d in days]):.0%}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="large_scale")
    p.add_argument("--calibration-days", type=int, default=2000)
    p.add_argument("--alpha", type=float, default=0.01)
    p.add_argument("--days", type=int, default=20, help="timed in-set days (and Year-5 days, split over the four)")
    args = p.parse_args()
    sc = Scenario.load(args.scenario)
    groups = ShiftGroups.of(sc.groups)
    G, T, D = groups.shape
    print(f"{args.scenario}: {G} groups, {T} steps, {D} destinations, {groups.mode} volume {groups.volume:.0f}")
    cal = calibrate(groups, alpha=args.alpha, days=args.calibration_days)
    print(f"  calibration: {cal.days} in-set days in {cal.seconds:.1f} s ({1e3 * cal.seconds / cal.days:.1f} ms a "
          f"day), threshold {cal.threshold:.3f} at alpha {cal.alpha}")
    monitor = ShiftMonitor(groups, cal)
    report("in-set days", [timed_day(monitor, in_set_day(groups, FRESH_SEED, d)[1]) for d in range(args.days)])
    if sc.history is not None:
        outside = sc.history.out_of_set_distributions()
        days = [d.sample_day(np.random.default_rng([FRESH_SEED, i, k])) for k in range(max(1, args.days // 4))
                for i, d in enumerate(outside)]
        report("Year-5 days", [timed_day(monitor, x) for x in days])
    start = time.perf_counter()
    fresh = [monitor.run_day(in_set_day(groups, FRESH_SEED + 1, d)[1])[-1].flagged_since is not None
             for d in range(args.calibration_days)]
    rate = float(np.mean(fresh))
    se = np.sqrt(args.alpha * (1 - args.alpha) / len(fresh))
    print(f"  false alarms on {len(fresh)} fresh in-set days: {rate:.4f} (alpha {args.alpha}, binomial SE {se:.4f}; "
          f"{time.perf_counter() - start:.1f} s)")
    print("  goal: per-step update well under 1 ms")


if __name__ == "__main__":
    main()
