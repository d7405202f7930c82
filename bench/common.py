"""What the Python benchmarks share."""

from __future__ import annotations

import time
from typing import Any


def timed(fn: Any, repeat: int) -> tuple[float, Any]:
    """(best wall time of ``repeat`` calls, the last result)."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def timed_pair(one: Any, two: Any, repeat: int) -> tuple[float, float, Any]:
    """(best time of ``one``, best time of ``two``, ``one``'s last result), the calls
    alternating: both see the same phases of a shared machine, so their ratio (two-thread
    scaling) is not one quiet moment against one busy one."""
    best1, best2, out = float("inf"), float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = one()
        t1 = time.perf_counter()
        two()
        t2 = time.perf_counter()
        best1, best2 = min(best1, t1 - t0), min(best2, t2 - t1)
    return best1, best2, out
