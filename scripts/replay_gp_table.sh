#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The GardensPoint table of docs/evaluation.md ("Real appearance"): regionmem-replay --gardens-point
# on the real MobileNetV1 embeddings, map day_left, walks day_right and night_right, WM = 10 and 20,
# seeds 1-5 (predictor training and odometry noise), policies rtabmap, proximity, region,
# unbounded; one JSON report and one SVG per run in OUT_DIR, then a Markdown table on stdout.
#   [POLICIES=...] [RAISED="day_right_20=K1,K2 ..."] bash scripts/replay_gp_table.sh BUILD_DIR OUT_DIR [DATA_DIR] [extra replay flags...]
# POLICIES replaces the policy list; RAISED gives rtabmap-raised its counts per walk and N (key
# SESSION_N); the random rows' --control-seed is the run's seed.
# The similarity threshold (0.80) was chosen on day_right images 0-99 with unbounded memory only.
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
for session in day_right night_right; do
  for n in 20 10; do
    for seed in 1 2 3 4 5; do
      f="$out/gp_${session}_n${n}_s${seed}"
      echo "replay_gp_table: GardensPoint $session, N=$n, seed $seed" >&2
      start=$(date +%s.%N)
      "$replay" --gardens-point "$data/gardens_point" --session "$session" --protocol sessions --wm-size "$n" \
        --policies "$policies" --seed "$seed" --control-seed "$seed" $(raised_flags "${session}_$n") --no-progress --report "$f.json" --svg "$f.svg" "$@" > "$f.txt"
      end=$(date +%s.%N)
      python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.2f}')" "$start" "$end" > "$f.seconds"
    done
  done
done
python3 - "$out" <<'PY'
import glob, json, os, sys
out = sys.argv[1]
rows = {}
for f in sorted(glob.glob(os.path.join(out, 'gp_*_n*_s*.json'))):
    j = json.load(open(f))
    key = (j['session'], j['wm_size'])
    secs = float(open(f[:-5] + '.seconds').read())
    for name, p in j['policies'].items():
        r = rows.setdefault(key + (name,), dict(top=[], correct=0, false=0, retr=[], top1=[], secs=[], runs=0))
        r['top'].append(p['wm_top1_true']); r['correct'] += p['correct_closures']; r['false'] += p['false_accepts']
        r['retr'].append(p['retrieved_per_step']); r['top1'].append(p['predictor_top1'] or 0); r['secs'].append(secs)
        r['runs'] += 1
print('| walk | N | policy | best WM candidate is a true match (of 200; mean, min-max over seeds) | share of unbounded | correct / false accepts (sum of seeds) | retrieved / step | predictor top-1 | max run s |')
print('|---|---|---|---|---|---|---|---|---|')
order = {'rtabmap': 0, 'rtabmap-no-rehearsal': 1, 'rtabmap-raised': 2, 'proximity': 3, 'region': 4, 'random-uncapped': 5,
         'unbounded': 6}
for key in sorted(rows, key=lambda k: (k[0], -k[1], order.get(k[2], 9))):
    r = rows[key]
    u = rows.get((key[0], key[1], 'unbounded'))
    mean = lambda v: sum(v) / len(v)
    share = f"{mean(r['top']) / mean(u['top']):.2f}" if u and mean(u['top']) > 0 else '-'
    print(f"| {key[0]} | {key[1]} | {key[2]} | {mean(r['top']):.1f} ({min(r['top'])}-{max(r['top'])}) | {share} | "
          f"{r['correct']} / {r['false']} | {mean(r['retr']):.2f} | {mean(r['top1']):.2f} | {max(r['secs']):.1f} |")
PY
