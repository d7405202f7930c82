#!/usr/bin/env bash
# The DispC1 mesh compressor of this tree against an older commit, in one run: builds
# bench/native/bench_dispc1_mesh.cpp (Release) against both (the old one from a temporary
# git worktree), then times the cases interleaved, old then new, ROUNDS times.
# Usage: bash bench/run_dispc1_compare.sh OLD_COMMIT [ROUNDS]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
old=${1:?usage: run_dispc1_compare.sh OLD_COMMIT [ROUNDS]}
rounds=${2:-3}
build() {  # source tree, build dir
  cmake -S "$1/native" -B "$2" -G Ninja -DCMAKE_BUILD_TYPE=Release -DMICROBAKE_PYTHON=OFF >/dev/null
  cmake --build "$2" --target microbake_core >/dev/null
  c++ -O3 -DNDEBUG -std=c++20 -I"$1/native/include" "$root/bench/native/bench_dispc1_mesh.cpp" \
    "$2/libmicrobake_core.a" -lpthread -o "$2/bench_dispc1_mesh"
}
tmp="$root/build/compare-$old"
[ -d "$tmp/src" ] || git -C "$root" worktree add --detach "$tmp/src" "$old" >/dev/null
build "$tmp/src" "$tmp/build"
build "$root" "$root/build/compare-new"
for r in $(seq "$rounds"); do
  for c in "32 4 noise" "96 4 noise" "32 5 noise" "32 4 detail" "32 5 detail" "32 5 smooth"; do
    for s in reference optimized; do
      echo "old $("$tmp/build/bench_dispc1_mesh" $c $s 10)"
      echo "new $("$root/build/compare-new/bench_dispc1_mesh" $c $s 10)"
    done
  done
done
