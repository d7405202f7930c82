#!/usr/bin/env bash
# Builds the libFuzzer target with clang-14 (ASan + UBSan) and fuzzes the .bary parser for
# SECONDS (default 300), keeping the corpus in build/fuzz-corpus (seeded with the vectors).
# Usage: native/fuzz/run_libfuzzer.sh [SECONDS] [extra libFuzzer flags...]
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
seconds=${1:-300}
shift || true
clang=$(command -v clang++-14 || command -v clang++) || { echo "run_libfuzzer: clang++-14 missing" >&2; exit 2; }
cmake -S "$root/native" -B "$root/build/fuzz" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DMICROBAKE_PYTHON=OFF \
  -DMICROBAKE_FUZZ=ON -DCMAKE_CXX_COMPILER="$clang" >/dev/null
cmake --build "$root/build/fuzz" --target bary_fuzz
corpus="$root/build/fuzz-corpus"
mkdir -p "$corpus"
cp -n "$root"/../shared/vectors/bary/*/*.bary "$corpus"/ 2>/dev/null || true
exec "$root/build/fuzz/bary_fuzz" -max_total_time="$seconds" -max_len=4096 \
  -artifact_prefix="$root/build/fuzz-" "$@" "$corpus"
