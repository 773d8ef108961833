#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The demo command: installs missing dependencies, builds the example programs and runs the main
# demo on the built-in synthetic town (no data needed). Extra arguments go to the demo program.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/deps.sh
launcher=()
if command -v ccache >/dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
cmake -S . -B build-demo -DCMAKE_BUILD_TYPE=Release -DREGIONMEM_BUILD_TESTS=OFF "${launcher[@]}" >/dev/null
cmake --build build-demo -j "$(nproc)" --target regionmem-trajectory >/dev/null
mkdir -p out
./build-demo/examples/regionmem-trajectory --json out/trajectory.json --svg out/trajectory.svg "$@"
echo "wrote out/trajectory.json and out/trajectory.svg"
