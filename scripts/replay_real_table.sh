#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The real-appearance table of docs/evaluation.md ("Real appearance"): regionmem-replay on KITTI 00
# with its real LiDAR objects (--objects kitti/objects/00.txt), protocols online, prefix and paper,
# WM = 50 and 20, policies rtabmap, proximity, region, unbounded; one JSON report and one SVG per
# run in OUT_DIR, the wall time of each run, then a Markdown table on stdout.
#   [POLICIES=...] [RAISED="online_50=K1,K2 ..."] bash scripts/replay_real_table.sh BUILD_DIR OUT_DIR [DATA_DIR] [extra replay flags...]
# POLICIES replaces the policy list; RAISED gives rtabmap-raised its counts per protocol and N (key
# PROTOCOL_N); the random rows' seed is --control-seed among the extra flags (default 1).
# CONTROL_SEEDS="2 3 4 5" runs random-uncapped again at each of those control seeds
# (OUT_DIR/kitti00_objects_PROTOCOL_nN_cS.json) and adds a row per protocol and N: the mean over
# the main run's random-uncapped row and those seeds (min-max of events and correct closures).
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
    for c in ${CONTROL_SEEDS:-}; do
      echo "replay_real_table: KITTI 00 objects, $protocol, N=$n, random-uncapped, control seed $c" >&2
      "$replay" --trajectory "$data/kitti/poses/00.txt" --format kitti --objects "$data/kitti/objects/00.txt" \
        --protocol "$protocol" --wm-size "$n" --policies random-uncapped --no-progress \
        --report "${f}_c$c.json" "$@" --control-seed "$c" > /dev/null
    done
  done
done
python3 - "$out" "${CONTROL_SEEDS:-}" <<'PY'
import json, os, sys
out = sys.argv[1]
seeds = sys.argv[2].split()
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
        runs = [j['policies'].get('random-uncapped')] + [
            json.load(open(f'{base}_c{c}.json'))['policies']['random-uncapped'] for c in seeds]
        if not seeds or runs[0] is None:
            continue
        k = len(runs)
        mean = lambda key: sum(p[key] for p in runs) / k
        det = [p['events_detected'] for p in runs]
        cor = [p['correct_closures'] for p in runs]
        unb = j['policies'].get('unbounded')
        share = f"{mean('correct_closures') / unb['correct_closures']:.2f}" if unb and unb['correct_closures'] else '-'
        print(f"| {label} | {n} | random-uncapped, mean of {k} control seeds | {mean('events_detected'):.1f}/{ev} ({min(det)}-{max(det)}) | "
              f"{mean('wm_hit_events'):.1f}/{ev} | {mean('correct_closures'):.1f} ({min(cor)}-{max(cor)}) | {share} | "
              f"{mean('false_accepts'):.1f} ({mean('false_accepts_beyond_15m'):.1f}) | "
              f"{max(p['false_accept_distance_m']['max'] for p in runs):.1f} | {mean('retrieved_per_step'):.2f} | - | "
              f"{mean('candidates_compared'):.0f} | - |")
PY
