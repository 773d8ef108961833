#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# OpenLORIS in localization mode next to the sessions protocol (docs/evaluation.md
# "Localization mode: OpenLORIS"): session 1 explores and trains, each later session runs
# against it as keyframes (the current protocol) and with --localization (each node a
# RegionMemory::localize() query, no node added); N = 50 and 20, seeds 1-5, the policies rtabmap,
# proximity, region and unbounded. One JSON report per run in OUT_DIR, a Markdown summary (sums
# over the seeds) on stdout.
#   bash scripts/replay_openloris_localization.sh BUILD_DIR OUT_DIR [DATA_DIR] [SCENE:SESSIONS ...]
# SCENE:SESSIONS defaults to market:1,2 market:1,3 (development data), e.g. cafe:1,2.
set -euo pipefail
build="$1"; out="$2"; data="${3:-$(cd "$(dirname "$0")/../.." && pwd)/shared/data}"
shift $(( $# < 3 ? $# : 3 ))
runs=("$@"); [ ${#runs[@]} -gt 0 ] || runs=(market:1,2 market:1,3)
replay="$build/examples/regionmem-replay"; [ -x "$replay" ] || replay="$build/regionmem-replay"
mkdir -p "$out"
for r in "${runs[@]}"; do scene="${r%%:*}"; sessions="${r#*:}"
  for n in 50 20; do for seed in 1 2 3 4 5; do for mode in keyframes localization; do
    flag=(); [ "$mode" = localization ] && flag=(--localization)
    "$replay" --trajectory "$data/openloris/gt_${scene}_1.txt" --format openloris --protocol sessions \
      --sessions "$sessions" --wm-size "$n" --policies rtabmap,proximity,region,unbounded --seed "$seed" \
      --no-progress "${flag[@]}" --report "$out/ol_${scene}_${sessions/,/-}_n${n}_${mode}_s${seed}.json" > /dev/null
  done; done; done
done
python3 - "$out" <<'PY'
import glob, json, os, re, sys
rows = {}
for f in sorted(glob.glob(os.path.join(sys.argv[1], 'ol_*_s*.json'))):
    scene, sessions, n, mode = re.search(r'ol_(\w+?)_(\d+-\d+)_n(\d+)_(keyframes|localization)_s', f).groups()
    j = json.load(open(f))
    for name, p in j['policies'].items():
        r = rows.setdefault((scene, sessions, int(n), name, mode),
                            dict(det=0, ev=0, correct=0, false=0, added=[], loads=0.0, compared=0, runs=0))
        r['det'] += p['events_detected']; r['ev'] += j['ground_truth_events']; r['correct'] += p['correct_closures']
        r['false'] += p['false_accepts']; r['added'].append(p.get('nodes_added'))
        r['loads'] += p['retrieved_per_step']; r['compared'] += p['candidates_compared']; r['runs'] += 1
print('| scene | sessions | N | policy | mode | events detected (5 seeds) | correct / false (5 seeds) | nodes added | loads / step (mean) | candidates compared (mean) |')
print('|---|---|---|---|---|---|---|---|---|---|')
order = {'rtabmap': 0, 'proximity': 1, 'region': 2, 'unbounded': 3}
for (s, ss, n, name, m), r in sorted(rows.items(), key=lambda kv: (kv[0][0], kv[0][1], -kv[0][2], order.get(kv[0][3], 9), kv[0][4])):
    k = r['runs']
    added = 'every node' if m == 'keyframes' else ('0' if all(a == 0 for a in r['added']) else str(r['added']))
    print(f"| {s} | {ss.replace('-', ' → ')} | {n} | {name} | {m} | {r['det']}/{r['ev']} | {r['correct']} / {r['false']} | "
          f"{added} | {r['loads'] / k:.2f} | {r['compared'] / k:.0f} |")
PY
