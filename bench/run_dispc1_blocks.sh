#!/usr/bin/env bash
# Builds bench/native/bench_dispc1.cpp (Release) and runs it.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cmake -S "$root/native" -B "$root/build/bench" -G Ninja -DCMAKE_BUILD_TYPE=Release -DMICROBAKE_PYTHON=OFF \
  -DMICROBAKE_BENCH=ON >/dev/null
cmake --build "$root/build/bench" --target bench_dispc1 >/dev/null
"$root/build/bench/bench_dispc1"
