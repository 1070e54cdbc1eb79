"""Timing helpers shared by the benchmark scripts: medians of repeated calls and peak NumPy memory."""

from __future__ import annotations

import statistics
import time
import tracemalloc


def median_time(fn, repeats):
    """Median wall time of ``repeats`` calls after one warm-up call (compilation)."""
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def timed(fn):
    """(wall time, result) of one call."""
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def once_time(fn):
    """Wall time of one call (for references too slow to repeat)."""
    return timed(fn)[0]


def peak_mb(fn):
    """Peak memory of NumPy allocations (tracemalloc) during one call, in MB."""
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20
