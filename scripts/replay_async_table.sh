#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The asynchronous-loads table of docs/evaluation.md: the region policy on synthetic KITTI 00, 02,
# 05, 06, 07, 09 x seeds 1-5 (paper protocol, 60 events), loads synchronous (--load-delay 0) and
# delayed by 1 and 2 steps (each load a candidate that many steps later than a synchronous one),
# uncapped (the paper's setting) and at a budget of 4 loads per step, N = 50 and 20. One JSON
# report per run in OUT_DIR, a Markdown summary on stdout.
#   bash scripts/replay_async_table.sh BUILD_DIR OUT_DIR [DATA_DIR]
set -euo pipefail
build="$1"; out="$2"; data="${3:-$(cd "$(dirname "$0")/../.." && pwd)/shared/data}"
replay="$build/examples/regionmem-replay"; [ -x "$replay" ] || replay="$build/regionmem-replay"
mkdir -p "$out"
for n in 50 20; do for b in 0 4; do for delay in 0 1 2; do
  for seq in 00 02 05 06 07 09; do for seed in 1 2 3 4 5; do
    "$replay" --trajectory "$data/kitti/poses/$seq.txt" --format kitti --protocol paper --wm-size "$n" --seed "$seed" \
      --policies region --max-loads "$b" --load-delay "$delay" --no-progress \
      --report "$out/async_k${seq}_n${n}_b${b}_d${delay}_s${seed}.json" > /dev/null
  done; done
done; done; done
python3 - "$out" <<'PY'
import glob, json, os, re, sys
rows = {}
for f in sorted(glob.glob(os.path.join(sys.argv[1], 'async_k*_n*_b*_d*_s*.json'))):
    n, b, d = map(int, re.search(r'_n(\d+)_b(\d+)_d(\d+)_s', f).groups())
    j = json.load(open(f))
    p = j['policies']['region']
    r = rows.setdefault((n, b, d), dict(events=0, det=0, correct=0, false=0, loads=0.0, runs=0))
    r['events'] += j['ground_truth_events']; r['det'] += p['events_detected']
    r['correct'] += p['correct_closures']; r['false'] += p['false_accepts']
    r['loads'] += p['retrieved_per_step']; r['runs'] += 1
print('| N | budget | load delay (steps) | events detected | correct closures | false accepts | retrieved / step (mean) | runs |')
print('|---|---|---|---|---|---|---|---|')
for (n, b, d), r in sorted(rows.items(), key=lambda kv: (-kv[0][0], kv[0][1], kv[0][2])):
    print(f"| {n} | {b if b else 'uncapped'} | {d if d else '0 (synchronous)'} | {r['det']}/{r['events']} | {r['correct']} | "
          f"{r['false']} | {r['loads'] / r['runs']:.2f} | {r['runs']} |")
PY
