#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The MRPT host's equal-cost table (docs/hosts.md, "Equal retrieval cost"): Intel and ACES at
# N = 50, every row at --max-loads 4 and uncapped (--max-loads 0), with the LTM's scans on disk
# (--ltm-on-disk) and, as a check, the same run with every scan in RAM.
#   bash scripts/host_budget_table.sh HOST OUT_DIR [DATA_DIR] [SEEDS]
# HOST is regionmem-mrpt-graphslam; DATA_DIR holds radish/{intel,aces}.rawlog, aces.clf and
# aces.relations; SEEDS the random row's control seeds (default "1 2 3 4 5").
# Phase 1 per log: unbounded (the reference) and the region policy uncapped, whose mean loads per
# step m set rtabmap-raised (MaxRetrieved = ceil(m / 2), MaxLocalRetrieved = floor(m / 2), m rounded
# to the nearest integer first), as scripts/replay_budget_table.sh does. Phase 2: region (order
# ORDER, default spread), region-oldest-first (the paper's order), rtabmap, rtabmap-raised (its
# raised counts, no other budget) and random (seeds SEEDS) at both budgets. oracle-region is not
# run: the logs have no ground-truth poses. Summary (Markdown) on stdout: host_budget_summary.py.
set -euo pipefail
host="$1"; out="$2"; data="${3:-$(cd "$(dirname "$0")/../.." && pwd)/shared/data}"; seeds="${4:-1 2 3 4 5}"
order="${ORDER:-spread}"; n=50
here="$(cd "$(dirname "$0")" && pwd)"
mkdir -p "$out"
D="$data/radish"
# run NAME LOG_ARGS... -- HOST_ARGS...: the run with the LTM on disk (NAME.json) and in RAM (NAME.ram.json)
run() {
  local name="$1"; shift
  echo "host_budget_table: $name" >&2
  "$host" "$@" --ltm-on-disk "$out/$name.sqlite" --out "$out/$name.json" > /dev/null 2> "$out/$name.log"
  rm -f "$out/$name.sqlite" "$out/$name.sqlite-wal" "$out/$name.sqlite-shm"
  "$host" "$@" --out "$out/$name.ram.json" > /dev/null 2>> "$out/$name.log"
}
raised() {  # raised FILE: "K1 K2" from the uncapped region row's mean loads per step
  python3 - "$1" <<'PY'
import json, sys
m = int(round(json.load(open(sys.argv[1]))['loads_per_step']['mean']))
print((m + 1) // 2, m // 2)
PY
}
for log in intel aces; do
  args=(--rawlog "$D/$log.rawlog")
  [ "$log" = aces ] && args+=(--clf "$D/aces.clf" --relations "$D/aces.relations")
  run "${log}_unbounded" "${args[@]}" --policy unbounded
  ref=(--reference "$out/${log}_unbounded.ram.json" --capacity "$n")
  run "${log}_region_b0" "${args[@]}" "${ref[@]}" --policy region --region-order "$order" --max-loads 0
  read -r k1 k2 < <(raised "$out/${log}_region_b0.json")
  echo "host_budget_table: $log rtabmap-raised $k1 + $k2" >&2
  run "${log}_rtabmap-raised" "${args[@]}" "${ref[@]}" --policy rtabmap-raised --raised-retrieved "$k1" \
    --raised-local-retrieved "$k2"
  for b in 4 0; do
    [ "$b" = 4 ] && run "${log}_region_b4" "${args[@]}" "${ref[@]}" --policy region --region-order "$order" --max-loads 4
    run "${log}_region-oldest-first_b$b" "${args[@]}" "${ref[@]}" --policy region-oldest-first --max-loads "$b"
    run "${log}_rtabmap_b$b" "${args[@]}" "${ref[@]}" --policy rtabmap --max-loads "$b"
    for s in $seeds; do
      run "${log}_random_b${b}_s$s" "${args[@]}" "${ref[@]}" --policy random --region-order "$order" --max-loads "$b" \
        --control-seed "$s"
    done
  done
done
python3 "$here/host_budget_summary.py" "$out"
