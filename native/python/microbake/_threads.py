"""Thread counts for the native calls: at least 1, at most the CPUs this process may run on
(more gain nothing; the native side applies the same cap, so the output is the same)."""

from __future__ import annotations

import os


def available_cpus() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # no affinity API on this platform
        return max(1, os.cpu_count() or 1)


def clamp(threads: int) -> int:
    return max(1, min(int(threads), available_cpus()))
