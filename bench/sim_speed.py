"""Simulator speed: a large-scale day, the 21-group batched step vs a single step, a simplified day.

Run: .venv/bin/python bench/sim_speed.py   (or `make bench`)
Goals (issue 2): large-scale day under 20 ms; batched 21-group step under 3x a single step.
Every figure is a median over repeats; the batched and single steps are timed interleaved, from the same
mid-day state, so their ratio is measured side by side.
"""

from __future__ import annotations

import os
import statistics
import time

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import numpy as np  # noqa: E402

from chute_mapper.mapping.baselines import ReactivePolicy  # noqa: E402
from chute_mapper.mapping.runner import run_day  # noqa: E402
from sim_node.scenario import Scenario  # noqa: E402
from timing import median_ms  # noqa: E402  (bench/ is the script's directory)


def main() -> None:
    large = Scenario.load("large_scale")
    simple = Scenario.load("simplified")
    lf, sf = large.floor(), simple.floor()
    lpol, spol = ReactivePolicy(large.config.floor), ReactivePolicy(simple.config.floor)
    _ = large.groups  # build (or load the cached) SAA groups outside the timings
    day = iter(range(10**9))

    large_day = median_ms(lambda: run_day(lf, lpol, 20, 0, next(day)), 30)
    simple_day = median_ms(lambda: run_day(sf, spol, 4, 0, next(day)), 200)

    # side-by-side: batched (21 groups) vs single step from the same mid-day state
    lf.reset([1, 1], 20)
    obs = lf.observe()
    for _ in range(60):
        lf.step(lpol.act(obs))
        obs = lf.observe()
    a = lpol.act(obs)
    snap = lf.snapshot()
    batched, single = [], []
    for _ in range(400):
        t0 = time.perf_counter()
        lf.step_all_groups(a)
        batched.append(time.perf_counter() - t0)
        lf.restore(snap)
        t0 = time.perf_counter()
        lf.step(a)
        single.append(time.perf_counter() - t0)
        lf.restore(snap)
    b_us, s_us = 1e6 * statistics.median(batched), 1e6 * statistics.median(single)

    print("simulator speed (median)")
    print(f"  large-scale day, 132 steps, reactive policy : {large_day:8.2f} ms   (goal < 20 ms)")
    print(f"  simplified day, 10 steps, reactive policy   : {simple_day:8.3f} ms")
    print(f"  single step (large-scale)                   : {s_us:8.1f} us")
    print(f"  batched step, all 21 groups                 : {b_us:8.1f} us")
    print(f"  batched / single                            : {b_us / s_us:8.2f} x    (goal < 3x)")
    print(f"  per group in the batched step               : {b_us / len(large.groups):8.1f} us")


if __name__ == "__main__":
    np.seterr(all="raise")
    main()
