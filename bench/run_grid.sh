#!/usr/bin/env bash
# Builds bench/native/bench_grid.cpp (Release) and runs it at levels 6, 9 and 12.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cmake -S "$root/native" -B "$root/build/bench" -G Ninja -DCMAKE_BUILD_TYPE=Release -DMICROBAKE_PYTHON=OFF \
  -DMICROBAKE_BENCH=ON >/dev/null
cmake --build "$root/build/bench" --target bench_grid >/dev/null
for level in 6 9 12; do "$root/build/bench/bench_grid" "$level"; done
