#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The demo command: regionmem inside a real laser graph-SLAM, on a real building.
#
#   bash scripts/demo.sh
#     installs what is missing (the core packages, MRPT's libmrpt-slam-dev libmrpt-graphslam-dev,
#     zlib1g-dev), builds the MRPT host (examples/hosts/mrpt_graphslam: regionmem-mrpt-graphslam and
#     regionmem-mrpt-picture) in build-demo/, maps the shipped Intel Research Lab log
#     (examples/data/intel.rawlog) three times at once — RTAB-Map's memory policy and the region
#     policy with a working memory of N = 50 nodes, and unbounded memory as the reference —, prints
#     the recall / closures / cost table and writes out/demo.svg and out/demo.png: the three optimised
#     maps side by side (scan points, trajectory, closures; unbounded memory's closures a run missed
#     marked in magenta). Per-run reports and maps in out/demo/. Progress on stderr. Needs nothing
#     outside this repository.
#
#   bash scripts/demo.sh --synthetic [regionmem-replay arguments]
#     the built-in synthetic town (no data needed): regionmem-replay's RTAB-Map baseline, region
#     policy and unbounded memory on the same drive, as a table on stdout, with a JSON report and an
#     SVG picture in out/. Extra arguments go to regionmem-replay (e.g.
#     --trajectory ../shared/data/kitti/poses/00.txt --format kitti).
set -euo pipefail
cd "$(dirname "$0")/.."
launcher=()
if command -v ccache >/dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi

if [ "${1:-}" = "--synthetic" ]; then
  shift
  bash scripts/deps.sh --core
  cmake -S . -B build-demo -DCMAKE_BUILD_TYPE=Release -DREGIONMEM_BUILD_TESTS=OFF "${launcher[@]}" >/dev/null
  echo "regionmem: building the demo (first run: about a minute)" >&2
  cmake --build build-demo -j "$(nproc)" --target regionmem-replay >/dev/null
  mkdir -p out
  ./build-demo/examples/regionmem-replay --report out/replay.json --svg out/replay.svg "$@"
  echo "wrote out/replay.json and out/replay.svg"
  exit 0
fi
if [ $# -gt 0 ]; then
  echo "usage: bash scripts/demo.sh [--synthetic [regionmem-replay arguments]]" >&2
  exit 2
fi

log=examples/data/intel.rawlog
policies=(unbounded rtabmap region)  # started in this order: the longest run first
start=$SECONDS
phase=$SECONDS
step() { echo "regionmem demo: $1 ($((SECONDS - phase)) s; $((SECONDS - start)) s in all)" >&2; phase=$SECONDS; }

bash scripts/deps.sh --core libmrpt-slam-dev libmrpt-graphslam-dev zlib1g-dev
step "dependencies present"

echo "regionmem demo: building the MRPT host (first run: 1-2 minutes on 2 cores)" >&2
cmake -S . -B build-demo -DCMAKE_BUILD_TYPE=Release -DREGIONMEM_BUILD_TESTS=OFF "${launcher[@]}" >/dev/null
targets="$(cmake --build build-demo --target help)"
if ! grep -q "regionmem-mrpt-picture" <<<"$targets"; then
  echo "regionmem demo: cmake did not find MRPT (mrpt-slam, mrpt-graphslam) or zlib; see build-demo/CMakeCache.txt" >&2
  exit 1
fi
cmake --build build-demo -j "$(nproc)" --target regionmem-mrpt-graphslam regionmem-mrpt-picture >/dev/null
step "built"

echo "regionmem demo: mapping $log (13,631 laser scans -> 1,730 keyframes) with ${policies[*]}, all at once;" \
  "each run reports every 250 keyframes" >&2
mkdir -p out/demo
pids=()
for p in "${policies[@]}"; do
  ./build-demo/examples/regionmem-mrpt-graphslam --rawlog "$log" --policy "$p" --capacity 50 \
    --out "out/demo/$p.json" --map "out/demo/$p.map.json" >/dev/null &
  pids+=($!)
done
failed=0
for pid in "${pids[@]}"; do wait "$pid" || failed=1; done
if [ "$failed" -ne 0 ]; then
  echo "regionmem demo: a mapping run failed (its error is above)" >&2
  exit 1
fi
step "mapped"

./build-demo/examples/regionmem-mrpt-picture --reports out/demo/rtabmap.json,out/demo/region.json,out/demo/unbounded.json \
  --maps out/demo/rtabmap.map.json,out/demo/region.map.json,out/demo/unbounded.map.json \
  --svg out/demo.svg --png out/demo.png \
  --title "regionmem demo: the Intel Research Lab, mapped by MRPT laser graph-SLAM, working memory N = 50" \
  --footer "Data: Intel Research Lab (Seattle) by Dirk Haehnel, Radish repository, CC BY 3.0; converted to MRPT rawlog by MRPT's carmen2rawlog"
echo "wrote out/demo.svg and out/demo.png (per-run reports and maps in out/demo/)"
step "done"
