#!/usr/bin/env bash
# Feeds COUNT (default 10^6) random byte mutations of the valid .bary vectors to the parser
# built with ASan + UBSan (build/asan, `make native-tools`). Any crash or sanitizer report
# aborts with a non-zero exit. Usage: native/fuzz/run_mutations.sh [COUNT] [SEED]
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
count=${1:-1000000}
seed=${2:-$(date +%s)}
shared="$root/../shared/vectors/bary"
[ -d "$shared/valid" ] || { echo "run_mutations: $shared/valid is missing" >&2; exit 2; }
tool="$root/build/asan/bary_mutate"
[ -x "$tool" ] || { echo "run_mutations: $tool not built; run 'make native-tools'" >&2; exit 2; }
echo "seed $seed, $count mutations of $(ls "$shared"/valid/*.bary | wc -l) seed files"
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  "$tool" "$count" "$seed" "$shared"/valid/*.bary
