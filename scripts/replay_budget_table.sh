#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The equal-cost tables of docs/evaluation.md ("Equal retrieval cost"): every replay at a per-step
# LTM load budget (--max-loads), with the controls (random, random-uncapped, oracle-region), RTAB-Map's
# rules with its rehearsal (rtabmap) and without it (rtabmap-no-rehearsal), and RTAB-Map's rules
# without rehearsal, retrieval counts raised to the region policy's measured uncapped loads.
#   bash scripts/replay_budget_table.sh BUILD_DIR OUT_DIR [DATA_DIR] [synthetic|objects|gp|all]
# Phase 1 of each part measures the region policy uncapped (--max-loads 0, the paper's setting);
# its mean loads per step (over the part's runs at that N) set rtabmap-raised: MaxRetrieved =
# ceil(mean / 2), MaxLocalRetrieved = floor(mean / 2), rounded to the nearest integer first.
# Synthetic: KITTI 00, 02, 05, 06, 07, 09 x seeds 1-5, paper protocol, N = 50 and 20, budget 4.
# Objects: KITTI 00's LiDAR objects, protocols prefix and online, N = 50 and 20, budgets 4 and 2;
#   random and random-uncapped for control seeds 1-5. GardensPoint: day_right and night_right
#   against day_left, N = 20, budget 4, seeds 1-5 (odometry; the random row's control seed = seed).
# The region row uses --region-order ORDER (default spread; region-oldest-first is the paper's).
# Summary (Markdown) on stdout: scripts/budget_summary.py OUT_DIR.
set -euo pipefail
build="$1"; out="$2"; data="${3:-$(cd "$(dirname "$0")/../.." && pwd)/shared/data}"; part="${4:-all}"
replay="$build/examples/regionmem-replay"; [ -x "$replay" ] || replay="$build/regionmem-replay"
order="${ORDER:-spread}"
here="$(cd "$(dirname "$0")" && pwd)"
mkdir -p "$out"
raised() {  # raised() FILES...: "K1 K2" from the uncapped region rows' mean loads per step
  python3 - "$@" <<'PY'
import json, sys
v = [json.load(open(f))['policies']['region']['loads_per_step']['mean'] for f in sys.argv[1:]]
m = int(round(sum(v) / len(v)))
print((m + 1) // 2, m // 2)
PY
}
controls="region,region-oldest-first,random,random-uncapped,oracle-region,rtabmap,rtabmap-no-rehearsal,rtabmap-raised,unbounded"

if [ "$part" = all ] || [ "$part" = synthetic ]; then
  for n in 50 20; do
    for seq in 00 02 05 06 07 09; do for seed in 1 2 3 4 5; do
      "$replay" --trajectory "$data/kitti/poses/$seq.txt" --format kitti --protocol paper --wm-size "$n" --seed "$seed" \
        --policies region --max-loads 0 --no-progress --report "$out/syn_k${seq}_n${n}_s${seed}_uncapped.json" > /dev/null
    done; done
    read -r k1 k2 < <(raised "$out"/syn_k*_n${n}_s*_uncapped.json)
    echo "replay_budget_table: synthetic N=$n rtabmap-raised $k1 + $k2" >&2
    for seq in 00 02 05 06 07 09; do for seed in 1 2 3 4 5; do
      "$replay" --trajectory "$data/kitti/poses/$seq.txt" --format kitti --protocol paper --wm-size "$n" --seed "$seed" \
        --policies "$controls" --max-loads 4 --region-order "$order" --control-seed "$seed" \
        --raised-retrieved "$k1" --raised-local-retrieved "$k2" --no-progress \
        --report "$out/syn_k${seq}_n${n}_s${seed}_b4.json" > /dev/null
    done; done
  done
fi

if [ "$part" = all ] || [ "$part" = objects ]; then
  obj=(--trajectory "$data/kitti/poses/00.txt" --format kitti --objects "$data/kitti/objects/00.txt")
  for proto in prefix online; do for n in 50 20; do
    f="$out/obj_${proto}_n${n}_uncapped.json"
    "$replay" "${obj[@]}" --protocol "$proto" --wm-size "$n" --policies region --max-loads 0 --no-progress \
      --report "$f" > /dev/null
    read -r k1 k2 < <(raised "$f")
    echo "replay_budget_table: objects $proto N=$n rtabmap-raised $k1 + $k2" >&2
    for b in 4 2; do
      "$replay" "${obj[@]}" --protocol "$proto" --wm-size "$n" --policies "$controls" --max-loads "$b" \
        --region-order "$order" --control-seed 1 --raised-retrieved "$k1" --raised-local-retrieved "$k2" \
        --no-progress --report "$out/obj_${proto}_n${n}_b${b}_c1.json" > /dev/null
      for c in 2 3 4 5; do
        "$replay" "${obj[@]}" --protocol "$proto" --wm-size "$n" --policies random,random-uncapped --max-loads "$b" \
          --region-order "$order" --control-seed "$c" --no-progress \
          --report "$out/obj_${proto}_n${n}_b${b}_c${c}.json" > /dev/null
      done
    done
  done; done
fi

if [ "$part" = all ] || [ "$part" = gp ]; then
  for session in day_right night_right; do
    for seed in 1 2 3 4 5; do
      "$replay" --gardens-point "$data/gardens_point" --session "$session" --protocol sessions --wm-size 20 \
        --seed "$seed" --policies region --max-loads 0 --no-progress \
        --report "$out/gp_${session}_n20_s${seed}_uncapped.json" > /dev/null
    done
    read -r k1 k2 < <(raised "$out"/gp_${session}_n20_s*_uncapped.json)
    echo "replay_budget_table: GardensPoint $session rtabmap-raised $k1 + $k2" >&2
    for seed in 1 2 3 4 5; do
      "$replay" --gardens-point "$data/gardens_point" --session "$session" --protocol sessions --wm-size 20 \
        --seed "$seed" --policies "$controls" --max-loads 4 --region-order "$order" --control-seed "$seed" \
        --raised-retrieved "$k1" --raised-local-retrieved "$k2" --no-progress \
        --report "$out/gp_${session}_n20_s${seed}_b4.json" > /dev/null
    done
  done
fi
python3 "$here/budget_summary.py" "$out"
