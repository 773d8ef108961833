#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The test command: installs missing dependencies, checks the headers' format (scripts/format.sh),
# builds everything with warnings as errors and runs the whole suite; then builds the unit tests again under AddressSanitizer + UBSan and runs
# them (the example smoke runs are left to the plain pass to keep CI short), then the threading
# tests under ThreadSanitizer, then fuzzes.
# Usage: bash scripts/test.sh [--no-sanitizers]
# Environment: REGIONMEM_DATA_DIR (default ../shared/data), JOBS (default: nproc).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/deps.sh
echo "== regionmem: tree checks (scripts/check_tree.sh) and clang-format (scripts/format.sh)"
bash scripts/check_tree.sh
bash scripts/format.sh
jobs="${JOBS:-$(nproc)}"
data="${REGIONMEM_DATA_DIR:-$(cd .. && pwd)/shared/data}"
launcher=()
if command -v ccache >/dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
# The Python bindings build against (and pytest runs with) Debian's interpreter, which has the
# python3-* packages deps.sh installs, not whatever python3 comes first on PATH.
python=()
if [ -x /usr/bin/python3 ]; then python=(-DPython_EXECUTABLE=/usr/bin/python3); fi

echo "== regionmem: build (Release, warnings as errors)"
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE="-O2 -DNDEBUG" -DCMAKE_COMPILE_WARNING_AS_ERROR=ON \
  -DREGIONMEM_DATA_DIR="$data" "${launcher[@]}" "${python[@]}" >/dev/null
cmake --build build -j "$jobs"
echo "== regionmem: tests"
(cd build && ctest -j "$jobs" --output-on-failure)
echo "== regionmem: plain build and tests took ${SECONDS} s"

# The same suite without the evaluation data: every data-backed case must report "skipped" (exit
# 77 from tests/support/if_data.sh), none may fail. The packaging cases read no data: not rerun.
echo "== regionmem: tests with an empty data folder (data-backed cases must be skipped, not failed)"
empty="$(mktemp -d)"
cmake -S . -B build -DREGIONMEM_DATA_DIR="$empty" >/dev/null
set +e
(cd build && ctest -j "$jobs" --output-on-failure -E '^package_') > build/ctest_without_data.log 2>&1
rc=$?
set -e
cmake -S . -B build -DREGIONMEM_DATA_DIR="$data" >/dev/null
rmdir "$empty"
tail -n 25 build/ctest_without_data.log
if [ "$rc" -ne 0 ]; then echo "FAIL: the suite fails without the data folder" >&2; exit 1; fi
if ! grep -q "(Skipped)" build/ctest_without_data.log; then
  echo "FAIL: no data-backed case reported skipped without the data folder" >&2; exit 1
fi
echo "== regionmem: without data: $(grep -c '(Skipped)' build/ctest_without_data.log) cases skipped, none failed (${SECONDS} s)"

if [ "${1:-}" != "--no-sanitizers" ]; then
  echo "== regionmem: build (ASan + UBSan)"
  san="-fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=all -fno-omit-frame-pointer"
  cmake -S . -B build-sanitize -DCMAKE_BUILD_TYPE=Debug -DCMAKE_COMPILE_WARNING_AS_ERROR=ON \
    -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g1" -DCMAKE_CXX_FLAGS="$san" -DCMAKE_EXE_LINKER_FLAGS="$san" \
    -DREGIONMEM_PACKAGE_TESTS=OFF -DREGIONMEM_HEADER_CHECK=OFF -DREGIONMEM_BUILD_EXAMPLES=OFF -DREGIONMEM_PYTHON=OFF \
    -DREGIONMEM_LIGHT_TESTS_O0=ON \
    -DREGIONMEM_DATA_DIR="$data" "${launcher[@]}" >/dev/null
  cmake --build build-sanitize -j "$jobs"
  echo "== regionmem: tests under ASan + UBSan"
  (cd build-sanitize && ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
     ctest -j "$jobs" --output-on-failure)
  echo "== regionmem: sanitizer build and tests done at ${SECONDS} s"
  # ThreadSanitizer: the threading contract (test_threads), the threaded host pattern (10^4
  # keyframes through a tracking, a loop-closing, a loader and a viewer thread, decisions equal to
  # the single-threaded run; its loads asynchronous, every 7th failing) and the memory tests,
  # asynchronous loads included.
  echo "== regionmem: build (ThreadSanitizer)"
  tsan="-fsanitize=thread -fno-omit-frame-pointer"
  cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=Debug -DCMAKE_COMPILE_WARNING_AS_ERROR=ON \
    -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g1" -DCMAKE_CXX_FLAGS="$tsan" -DCMAKE_EXE_LINKER_FLAGS="$tsan" \
    -DREGIONMEM_PACKAGE_TESTS=OFF -DREGIONMEM_HEADER_CHECK=OFF -DREGIONMEM_PYTHON=OFF -DREGIONMEM_LIGHT_TESTS_O0=ON \
    -DREGIONMEM_DATA_DIR="$data" "${launcher[@]}" >/dev/null
  cmake --build build-tsan -j "$jobs" --target test_threads test_memory test_memory_parts test_async_loads regionmem-threaded-host
  echo "== regionmem: tests under ThreadSanitizer"
  (cd build-tsan && TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1 \
     ctest -j "$jobs" --output-on-failure -R '^(test_threads|test_memory|test_memory_parts|test_async_loads|example_threaded_host_tsan)$')
  echo "== regionmem: ThreadSanitizer pass done at ${SECONDS} s"
  bash scripts/fuzz.sh
  echo "== regionmem: fuzzing done at ${SECONDS} s"
fi
