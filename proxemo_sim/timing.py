"""Wall-time measurement for the benchmarks: medians, because these machines are noisy."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def median_us(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``fn()`` over ``repeats`` calls, in microseconds."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats!r}")
    times = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - t0
    return float(np.median(times) * 1e6)
