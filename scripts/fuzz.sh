#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Builds every libFuzzer target (tests/fuzz.cmake) with clang + ASan + UBSan in build-fuzz, replays
# the seed corpora and crash regressions (tests/fuzz/corpus/NAME, tests/fuzz/regressions/NAME, and
# the documents the current savers write, build-fuzz/seeds/NAME), then
# fuzzes each target for a bounded time. Exits non-zero on any crash, leak, sanitizer report or
# failed check; the crashing input is left in build-fuzz/artifacts/.
# Usage: bash scripts/fuzz.sh [seconds-per-target]
# Environment: FUZZ_SECONDS (default 30; the argument wins), JOBS (targets fuzzed at once; nproc),
#              FUZZ_TARGETS (space-separated subset of target names),
#              FUZZ_SEED (libFuzzer -seed; default 1 so a CI run is reproducible: the same seed
#              explores the same inputs in the same order, a slower machine just stops earlier.
#              FUZZ_SEED=0 lets libFuzzer pick a random seed, for campaigns off CI).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/deps.sh clang-14 libclang-rt-14-dev
secs="${1:-${FUZZ_SECONDS:-30}}"
jobs="${JOBS:-$(nproc)}"
seed="${FUZZ_SEED:-1}"
if ! [[ "$seed" =~ ^[0-9]+$ ]]; then echo "fuzz.sh: FUZZ_SEED must be a non-negative integer, got '$seed'" >&2; exit 2; fi
if ! [[ "$secs" =~ ^[1-9][0-9]*$ ]]; then echo "fuzz.sh: seconds must be a positive integer, got '$secs'" >&2; exit 2; fi
launcher=()
if command -v ccache >/dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi

echo "== regionmem: build fuzz targets (clang-14, libFuzzer + ASan + UBSan)"
cmake -S . -B build-fuzz -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_BUILD_TYPE=Debug \
  -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g" -DREGIONMEM_FUZZ=ON -DREGIONMEM_BUILD_EXAMPLES=OFF \
  -DREGIONMEM_PACKAGE_TESTS=OFF -DREGIONMEM_HEADER_CHECK=OFF -DREGIONMEM_INSTALL=OFF "${launcher[@]}" >/dev/null
targets=()
dicts=()
while read -r name dict; do
  [ -n "$name" ] || continue
  if [ -n "${FUZZ_TARGETS:-}" ] && [[ " $FUZZ_TARGETS " != *" $name "* ]]; then continue; fi
  targets+=("$name")
  dicts+=("$dict")
done < build-fuzz/fuzz_targets.txt
cmake --build build-fuzz -j "$jobs" --target regionmem_fuzz_all

export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:allocator_may_return_null=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
out=build-fuzz/runs
rm -rf "$out"
mkdir -p "$out" build-fuzz/artifacts

# Targets of versioned documents write seeds with the current savers (LLVMFuzzerInitialize).
for name in "${targets[@]}"; do
  mkdir -p "build-fuzz/seeds/$name"
  REGIONMEM_FUZZ_SEED_DIR="build-fuzz/seeds/$name" "build-fuzz/$name" -runs=0 >"$out/$name.seed.log" 2>&1 ||
    { echo "FAIL: $name could not write its seeds" >&2; tail -20 "$out/$name.seed.log" >&2; exit 1; }
done

echo "== regionmem: replay seed corpora and crash regressions"
for name in "${targets[@]}"; do
  inputs=()
  for d in tests/fuzz/corpus/$name tests/fuzz/regressions/$name build-fuzz/seeds/$name; do
    if [ -d "$d" ]; then while IFS= read -r -d '' f; do inputs+=("$f"); done < <(find "$d" -type f -print0 | sort -z); fi
  done
  if ((${#inputs[@]})); then
    if ! "build-fuzz/$name" "${inputs[@]}" >"$out/$name.replay.log" 2>&1; then
      echo "FAIL: $name on a stored input; log:" >&2
      tail -40 "$out/$name.replay.log" >&2
      exit 1
    fi
    echo "$name: ${#inputs[@]} stored inputs pass"
  fi
done

echo "== regionmem: fuzz each target for ${secs} s ($jobs at once, seed ${seed})"
run_one() {
  local name="$1" dict="$2" work="build-fuzz/corpus/$1"
  mkdir -p "$work"
  local seeds=()
  [ -d "tests/fuzz/corpus/$name" ] && seeds+=("tests/fuzz/corpus/$name")
  [ -d "tests/fuzz/regressions/$name" ] && seeds+=("tests/fuzz/regressions/$name")
  [ -n "$(ls -A "build-fuzz/seeds/$name")" ] && seeds+=("build-fuzz/seeds/$name")
  if "build-fuzz/$name" -max_total_time="$secs" -seed="$seed" -timeout=10 -rss_limit_mb=2048 -max_len=8192 \
       -dict="tests/fuzz/$dict" -print_final_stats=1 -artifact_prefix="build-fuzz/artifacts/$name-" \
       "$work" "${seeds[@]}" >"$out/$name.log" 2>&1; then
    echo ok >"$out/$name.status"
  else
    echo fail >"$out/$name.status"
  fi
}
for i in "${!targets[@]}"; do
  while (($(jobs -rp | wc -l) >= jobs)); do wait -n || true; done
  run_one "${targets[$i]}" "${dicts[$i]}" &
done
wait

failed=0
for name in "${targets[@]}"; do
  log="$out/$name.log"
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | cut -d' ' -f2 || true)
  if [ "$(cat "$out/$name.status" 2>/dev/null)" = ok ]; then
    echo "$name: ${runs:-?} executions in ${secs} s, coverage ${cov:-?} edges, no crash"
  else
    failed=1
    echo "FAIL: $name crashed; reproducer in build-fuzz/artifacts/, log $log:" >&2
    grep -v '^#' "$log" | tail -60 >&2
  fi
done
exit "$failed"
