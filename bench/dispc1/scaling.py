"""Two-thread scaling of the DispC1 mesh compressor, repeated, for the cases near the target.

    .venv/bin/python bench/dispc1/scaling.py [--rounds 5] [--repeat 7]

Each round times one and two threads alternating (best of --repeat each, bench/common.py
timed_pair) and prints the ratio, so the spread between rounds shows how much the shared VM
moves the number.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from common import timed_pair

from bench import quad_grid, values_for
from microbake import dispc1

CASES = [(96, 4, "smooth"), (32, 4, "smooth"), (32, 5, "smooth"), (32, 5, "detail"), (96, 5, "detail")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    for n, level, kind in CASES:
        indices = quad_grid(n)
        levels = np.full(len(indices), level)
        values = values_for(indices, n, level, kind)

        def run(i: np.ndarray = indices, lv: np.ndarray = levels, v: np.ndarray = values) -> float:
            one, two, _ = timed_pair(
                *(lambda th=th: dispc1.compress_mesh(i, lv, v, threads=th) for th in (1, 2)), args.repeat
            )
            return one / two

        ratios = [run() for _ in range(args.rounds)]
        print(f"{n}x{n} L{level} {kind:6s} two threads / one: " + " ".join(f"{r:.2f}" for r in ratios))


if __name__ == "__main__":
    main()
