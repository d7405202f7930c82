#!/bin/bash
# Old / new OMM baker comparison that a busy shared machine does not blur, for
# docs/benchmarks.md:
#   bash bench/omm/compare.sh OLD_TREE NEW_TREE [ROUNDS] [CASE_PATTERN]
# builds bench/omm/bake_driver.cpp against each tree's native/ (g++ -O3, as the extension's
# Release build), then per case (1) instructions and simulated branch mispredictions inside
# omm::bake (valgrind callgrind, one thread: deterministic), (2) process CPU time of one
# thread, best of ROUNDS x 5 calls, the two builds alternating; and the output hash of both.
# OLD_TREE: e.g. `git archive <commit> native | tar -x -C /tmp/old` then /tmp/old.
set -e
OLD=$1; NEW=$2; R=${3:-3}; ONLY=${4:-.}
HERE=$(cd "$(dirname "$0")" && pwd); V=$HERE/../../../shared/vectors/omm; W=$(mktemp -d)
for t in old new; do
  src=$OLD; [ $t = new ] && src=$NEW
  g++ -std=c++20 -O3 -DNDEBUG -I"$src/native/include" -I"$src/native/src" "$HERE/bake_driver.cpp" \
    "$src/native/src/omm_bake.cpp" "$src/native/src/pages.cpp" -o "$W/drv_$t" -lpthread
done
# synth200 (bench.py's) and the one leaf triangle as raw inputs
(cd "$HERE/../.." && .venv/bin/python - "$W" "$V") <<'PY'
import os, shutil, struct, sys
sys.path[:0] = ["bench/omm", "bench", "."]
from bench import synth200
w, v = sys.argv[1], sys.argv[2]
for d in ("synth200", "one"):
    os.makedirs(f"{w}/{d}", exist_ok=True)
u, t = synth200()
u.tofile(f"{w}/synth200/uv.f32"); t.astype("uint32").tofile(f"{w}/synth200/indices.u32")
shutil.copy(f"{v}/synth10k/inputs/texture.u8", f"{w}/synth200/texture.u8")
open(f"{w}/one/uv.f32", "wb").write(struct.pack("6f", 0, 0, 1, 0, 0, 1))
open(f"{w}/one/indices.u32", "wb").write(struct.pack("3I", 0, 1, 2))
shutil.copy(f"{v}/GlassVaseFlowers/inputs/texture.u8", f"{w}/one/texture.u8")
PY
cases=("2-triangles_L4 $V/AlphaBlendModeTest/inputs 4 4" "2-triangles_L6 $V/AlphaBlendModeTest/inputs 6 4"
  "2-triangles_L8 $V/AlphaBlendModeTest/inputs 8 4" "synth200_L4 $W/synth200 4 4" "synth200_L6 $W/synth200 6 4"
  "synth200_L8 $W/synth200 8 4" "synth10k_L4_2-state $V/synth10k/inputs 4 2" "synth10k_L4 $V/synth10k/inputs 4 4"
  "synth10k_L6 $V/synth10k/inputs 6 4" "leaves_L4 $V/GlassVaseFlowers/inputs 4 4"
  "leaves_L6 $V/GlassVaseFlowers/inputs 6 4" "leaves_L8 $V/GlassVaseFlowers/inputs 8 4"
  "one-leaf-triangle_L8 $W/one 8 4" "one-leaf-triangle_L10 $W/one 10 4" "one-leaf-triangle_L12 $W/one 12 4")
printf "%-22s %12s %12s %9s %9s %8s %9s %9s %7s %s\n" case old_Ir new_Ir old_miss new_miss Ir_ratio old_cpu_ms new_cpu_ms ratio output
for c in "${cases[@]}"; do
  set -- $c
  [[ $1 =~ $ONLY ]] || continue
  for t in old new; do
    valgrind --tool=callgrind --branch-sim=yes --callgrind-out-file="$W/cg.$t" \
      --toggle-collect='microbake::omm::bake(microbake::omm::BakeInput const&, microbake::omm::BakeOptions const&, microbake::omm::BakeOutput const&)' \
      "$W/drv_$t" "$2" 1024 1024 "$3" "$4" 1 1 >/dev/null 2>&1
    read -r ir miss < <(callgrind_annotate "$W/cg.$t" | grep "PROGRAM TOTALS" | awk '{gsub(",", ""); print $1, $5 + $9}')
    eval "ir_$t=$ir miss_$t=$miss"
  done
  best_old=1e9; best_new=1e9
  for ((k = 0; k < R; k++)); do
    for t in old new; do
      out=$("$W/drv_$t" "$2" 1024 1024 "$3" "$4" 5 1)
      ms=$(echo "$out" | awk '{print $4}'); eval "hash_$t=$(echo "$out" | awk '{print $6}')"
      eval "best_$t=\$(python3 -c \"print(min(\$best_$t, $ms))\")"
    done
  done
  printf "%-22s %12d %12d %9d %9d %8.3f %9.2f %9.2f %7.3f %s\n" "$1" "$ir_old" "$ir_new" "$miss_old" "$miss_new" \
    "$(python3 -c "print($ir_old / $ir_new)")" "$best_old" "$best_new" "$(python3 -c "print($best_old / $best_new)")" \
    "$([ "$hash_old" = "$hash_new" ] && echo same || echo DIFFERENT)"
done
rm -rf "$W"
