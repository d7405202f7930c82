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
