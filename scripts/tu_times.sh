#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The per-translation-unit cost of a full build (docs/performance.md, "Compile time"): configures
# BUILD_DIR as the test command's plain build (Release, -O2 -DNDEBUG; no ccache), builds every
# target with -j JOBS while /usr/bin/time records each compiler call's user CPU seconds and peak
# memory, and prints the total and the TOP heaviest translation units.
#   bash scripts/tu_times.sh [BUILD_DIR (default build-tu)] [JOBS (default 2)] [TOP (default 10)]
set -euo pipefail
cd "$(dirname "$0")/.."
dir="${1:-build-tu}"; jobs="${2:-2}"; top="${3:-10}"
log="$(pwd)/$dir/tu_times.log"
rm -rf "$dir" && mkdir -p "$dir"
cmake -S . -B "$dir" -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE="-O2 -DNDEBUG" \
  -DCMAKE_CXX_COMPILER_LAUNCHER="/usr/bin/time;-a;-o;$log;-f;%U %M %C" > /dev/null
start=$(date +%s)
cmake --build "$dir" -j "$jobs" > "$dir/build.log" 2>&1 || { tail -20 "$dir/build.log"; exit 1; }
wall=$(( $(date +%s) - start ))
python3 - "$log" "$top" "$wall" "$jobs" <<'PY'
import re, sys
log, top, wall, jobs = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
rows = []
for line in open(log):
    m = re.match(r'([0-9.]+) ([0-9]+) (.*)', line.strip())
    if not m: continue
    src = [t for t in m.group(3).split() if t.endswith(('.cpp', '.cc', '.cxx'))]
    if src: rows.append((float(m.group(1)), int(m.group(2)) // 1024, src[-1]))
rows.sort(reverse=True)
total = sum(r[0] for r in rows)
print(f"{len(rows)} translation units, {total:.0f} s user CPU in all, {wall} s wall at -j{jobs}")
print("| translation unit | user CPU (s) | peak MB | share |")
print("|---|---|---|---|")
for u, mb, src in rows[:top]:
    src = re.sub(r'^.*?/(examples|tests|python|include)/', r'\1/', src)
    print(f"| `{src}` | {u:.1f} | {mb} | {100 * u / total:.1f} % |")
PY
