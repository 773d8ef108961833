#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# GardensPoint in localization mode next to the sessions protocol (docs/evaluation.md
# "Localization mode"): map day_left, walks day_right and night_right, N = 20, seeds 1-5, the
# region policy uncapped and at a budget of 4 loads per step (--region-order spread, as the
# equal-cost table), unbounded memory as the ceiling. Each walk as keyframes (the current
# protocol) and with --localization (each image a RegionMemory::localize() query, no node added).
# One JSON report per run in OUT_DIR, a Markdown summary (means over the seeds) on stdout.
#   bash scripts/replay_gp_localization.sh BUILD_DIR OUT_DIR [DATA_DIR]
set -euo pipefail
build="$1"; out="$2"; data="${3:-$(cd "$(dirname "$0")/../.." && pwd)/shared/data}"
replay="$build/examples/regionmem-replay"; [ -x "$replay" ] || replay="$build/regionmem-replay"
mkdir -p "$out"
for session in day_right night_right; do for seed in 1 2 3 4 5; do for mode in keyframes localization; do
  flag=(); [ "$mode" = localization ] && flag=(--localization)
  "$replay" --gardens-point "$data/gardens_point" --session "$session" --protocol sessions --wm-size 20 \
    --seed "$seed" --policies region,unbounded --max-loads 0 --no-progress "${flag[@]}" \
    --report "$out/gp_${session}_${mode}_uncapped_s${seed}.json" > /dev/null
  "$replay" --gardens-point "$data/gardens_point" --session "$session" --protocol sessions --wm-size 20 \
    --seed "$seed" --policies region --max-loads 4 --region-order spread --no-progress "${flag[@]}" \
    --report "$out/gp_${session}_${mode}_b4_s${seed}.json" > /dev/null
done; done; done
python3 - "$out" <<'PY'
import glob, json, os, re, sys
rows = {}
for f in sorted(glob.glob(os.path.join(sys.argv[1], 'gp_*_s*.json'))):
    session, mode, budget = re.search(r'gp_(\w+?_right)_(keyframes|localization)_(uncapped|b4)_s', f).groups()
    j = json.load(open(f))
    for name, p in j['policies'].items():
        r = rows.setdefault((session, name, budget, mode), dict(top1=0, images=0, correct=0, false=0, added=0, loads=0.0, runs=0))
        r['top1'] += p['wm_top1_true']; r['images'] += len(p['images']); r['correct'] += p['correct_closures']
        r['false'] += p['false_accepts']; r['added'] += p.get('nodes_added', len(p['images']))
        r['loads'] += p['retrieved_per_step']; r['runs'] += 1
print('| walk | policy | budget | mode | best candidate true (mean of seeds) | correct / false accepts (mean) | nodes added (mean) | loads / step | runs |')
print('|---|---|---|---|---|---|---|---|---|')
for (s, name, b, m), r in sorted(rows.items()):
    k = r['runs']
    print(f"| {s} | {name} | {b} | {m} | {r['top1'] / k:.1f}/{r['images'] // k} | {r['correct'] / k:.1f} / {r['false'] / k:.1f} | "
          f"{r['added'] / k:.0f} | {r['loads'] / k:.2f} | {k} |")
PY
