"""The benchmarks' one timer: the median of repeated wall-clock runs (robust to a stray slow run)."""

from __future__ import annotations

import statistics
import time


def median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)
