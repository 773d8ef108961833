#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# What including regionmem costs a host, in user CPU seconds of g++ at -O2 (docs/performance.md,
# "Compile time"): the umbrella header alone with an empty main, and a small host using
# RegionMemory (examples/usage/readme_usage.cpp), RUNS times each (default 2), no ccache.
#   bash scripts/compile_times.sh [RUNS]
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-2}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
printf '#include <regionmem/regionmem.hpp>\nint main() {}\n' > "$tmp/umbrella.cpp"
flags=(-std=c++20 -O2 -DNDEBUG -Iinclude -Iexamples -I/usr/include/eigen3 -c -o "$tmp/out.o")
measure() {  # name file
  local i
  for ((i = 1; i <= runs; ++i)); do
    /usr/bin/time -f "%U %M" -o "$tmp/t" g++ "${flags[@]}" "$2"
    read -r user kb < "$tmp/t"
    echo "$1 run $i: ${user} s user, $((kb / 1024)) MB peak (load $(cut -d' ' -f1 /proc/loadavg))"
  done
}
echo "g++ $(g++ -dumpfullversion), $(nproc) cores"
measure "umbrella header + empty main" "$tmp/umbrella.cpp"
measure "small host (examples/usage/readme_usage.cpp)" examples/usage/readme_usage.cpp
