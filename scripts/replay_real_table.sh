#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The real-appearance table of docs/evaluation.md ("Real appearance"): regionmem-replay on KITTI 00
# with its real LiDAR objects (--objects kitti/objects/00.txt), protocols online, prefix and paper,
# WM = 50 and 20, policies rtabmap, proximity, region, unbounded; one JSON report and one SVG per
# run in OUT_DIR, the wall time of each run, then a Markdown table on stdout.
#   [POLICIES=...] [RAISED="online_50=K1,K2 ..."] bash scripts/replay_real_table.sh BUILD_DIR OUT_DIR [DATA_DIR] [extra replay flags...]
# POLICIES replaces the policy list; RAISED gives rtabmap-raised its counts per protocol and N (key
# PROTOCOL_N); the random rows' seed is --control-seed among the extra flags (default 1).
# KITTI 00 is development data (data/README.md): the descriptor and verification parameters were
# chosen on it with unbounded memory only.
set -euo pipefail
build="$1"; out="$2"; data="${3:-$(cd "$(dirname "$0")/../.." && pwd)/shared/data}"
shift $(( $# >= 3 ? 3 : $# ))
replay="$build/examples/regionmem-replay"
mkdir -p "$out"
policies="${POLICIES:-rtabmap,proximity,region,unbounded}"
raised_flags() {  # raised_flags KEY: the --raised-* flags RAISED="KEY=K1,K2 ..." gives KEY, if any
  local kv k1 k2
  for kv in ${RAISED:-}; do
    if [ "${kv%%=*}" = "$1" ]; then IFS=, read -r k1 k2 <<< "${kv#*=}"; echo "--raised-retrieved $k1 --raised-local-retrieved $k2"; fi
  done
}
for protocol in online prefix paper; do
  for n in 50 20; do
    f="$out/kitti00_objects_${protocol}_n${n}"
    echo "replay_real_table: KITTI 00 objects, $protocol, N=$n" >&2
    start=$(date +%s.%N)
    "$replay" --trajectory "$data/kitti/poses/00.txt" --format kitti --objects "$data/kitti/objects/00.txt" \
      --protocol "$protocol" --wm-size "$n" --policies "$policies" $(raised_flags "${protocol}_$n") --no-progress \
      --report "$f.json" --svg "$f.svg" "$@" > "$f.txt"
    end=$(date +%s.%N)
    python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.2f}')" "$start" "$end" > "$f.seconds"
  done
done
python3 - "$out" <<'PY'
import json, os, sys
out = sys.argv[1]
order = ['rtabmap', 'rtabmap-no-rehearsal', 'rtabmap-raised', 'proximity', 'region', 'random-uncapped', 'unbounded']
print('| protocol | N | policy | events detected | true match in WM during the event | correct closures | share of unbounded | false accepts (> 15 m) | max false-accept distance (m) | retrieved / step | predictor top-1 | candidates | run time (s) |')
print('|---|---|---|---|---|---|---|---|---|---|---|---|---|')
for protocol in ['online', 'prefix', 'paper']:
    for n in [50, 20]:
        base = os.path.join(out, f'kitti00_objects_{protocol}_n{n}')
        j = json.load(open(base + '.json'))
        secs = open(base + '.seconds').read().strip()
        ev = j['ground_truth_events']
        label = protocol if j['protocol_sample'] == protocol else f"{protocol} ({j['protocol_sample']})"
        for name in sorted(j['policies'], key=lambda k: order.index(k) if k in order else 9):
            p = j['policies'][name]
            share = p['closure_share_of_unbounded']
            top1 = p['predictor_top1']
            print(f"| {label} | {n} | {name} | {p['events_detected']}/{ev} | {p['wm_hit_events']}/{ev} | {p['correct_closures']} | "
                  f"{'-' if share is None else f'{share:.2f}'} | {p['false_accepts']} ({p['false_accepts_beyond_15m']}) | "
                  f"{p['false_accept_distance_m']['max']:.1f} | {p['retrieved_per_step']:.2f} | "
                  f"{'-' if top1 is None else f'{top1:.2f}'} | {p['candidates_compared']} | {secs} |")
PY
