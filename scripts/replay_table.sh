#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The KITTI loop-closure table of docs/evaluation.md: regionmem-replay --protocol paper on KITTI
# 00, 02, 05, 06, 07, 09 at WM = 50 and 20, seeds 1-5, policies rtabmap, proximity, region,
# unbounded; one JSON report per run in OUT_DIR, then a Markdown summary (sums over the seeds, and
# min-max of the events detected) on stdout.
#   [POLICIES=...] [RAISED="50=K1,K2 20=K1,K2"] bash scripts/replay_table.sh BUILD_DIR OUT_DIR [DATA_DIR] [extra replay flags...]
# POLICIES replaces the policy list; RAISED gives rtabmap-raised its counts per N (--raised-retrieved,
# --raised-local-retrieved); the random rows' --control-seed is the run's seed.
# KITTI 00, 02, 05 are development data; 06, 07, 09 acceptance data (data/README.md).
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
for seq in 00 02 05 06 07 09; do
  for n in 50 20; do
    for seed in 1 2 3 4 5; do
      f="$out/kitti${seq}_n${n}_s${seed}.json"
      echo "replay_table: KITTI $seq N=$n seed $seed" >&2
      "$replay" --trajectory "$data/kitti/poses/$seq.txt" --format kitti --protocol paper --wm-size "$n" \
        --policies "$policies" --seed "$seed" --control-seed "$seed" $(raised_flags "$n") --no-progress --report "$f" "$@" > /dev/null
    done
  done
done
python3 - "$out" <<'PY'
import glob, json, os, sys
out = sys.argv[1]
rows = {}
for f in sorted(glob.glob(os.path.join(out, 'kitti*_n*_s*.json'))):
    j = json.load(open(f))
    seq = os.path.basename(f).split('_')[0][5:]
    n = j['wm_size']
    for name, p in j['policies'].items():
        r = rows.setdefault((seq, n, name), dict(events=0, det=[], hit=0, correct=0, share=[], false=0, far=0,
                                                 fmax=0.0, retr=[], top1=[], compared=0, runs=0))
        r['events'] += j['ground_truth_events']; r['det'].append(p['events_detected']); r['hit'] += p['wm_hit_events']
        r['correct'] += p['correct_closures']; r['false'] += p['false_accepts']; r['far'] += p['false_accepts_beyond_15m']
        r['fmax'] = max(r['fmax'], p['false_accept_distance_m']['max']); r['retr'].append(p['retrieved_per_step'])
        if p.get('closure_share_of_unbounded') is not None: r['share'].append(p['closure_share_of_unbounded'])
        if p.get('predictor_top1') is not None: r['top1'].append(p['predictor_top1'])
        r['compared'] += p['candidates_compared']; r['runs'] += 1
print('| seq | N | policy | events detected (sum of 5 seeds; per seed min-max) | true match in WM during the event | correct closures | share of unbounded (mean) | false accepts (> 15 m) | max false-accept distance (m) | retrieved / step | predictor top-1 | candidates / run |')
print('|---|---|---|---|---|---|---|---|---|---|---|---|')
order = {'rtabmap': 0, 'rtabmap-no-rehearsal': 1, 'rtabmap-raised': 2, 'proximity': 3, 'region': 4, 'random-uncapped': 5,
         'unbounded': 6}
for (seq, n, name) in sorted(rows, key=lambda k: (k[0], -k[1], order.get(k[2], 9))):
    r = rows[(seq, n, name)]
    mean = lambda v: sum(v) / len(v) if v else float('nan')
    print(f"| {seq} | {n} | {name} | {sum(r['det'])}/{r['events']} ({min(r['det'])}-{max(r['det'])}) | {r['hit']}/{r['events']} | "
          f"{r['correct']} | {mean(r['share']):.2f} | {r['false']} ({r['far']}) | {r['fmax']:.1f} | {mean(r['retr']):.2f} | "
          f"{mean(r['top1']):.2f} | {r['compared'] // r['runs']} |")
tot = {}
for (seq, n, name), r in rows.items():
    t = tot.setdefault((n, name), [0, 0, 0, 0])
    t[0] += sum(r['det']); t[1] += r['events']; t[2] += r['hit']; t[3] += r['false']
print()
print('| N | policy | events detected, all six sequences x 5 seeds | true match in WM | false accepts |')
print('|---|---|---|---|---|')
for (n, name) in sorted(tot, key=lambda k: (-k[0], order.get(k[1], 9))):
    t = tot[(n, name)]
    print(f"| {n} | {name} | {t[0]}/{t[1]} | {t[2]}/{t[1]} | {t[3]} |")
PY
