#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Writes the decisions of the replay (every KITTI / OpenLORIS row of docs/evaluation.md, the
# online protocol, the synthetic town) and of bench-scale --quick into OUT_DIR, with every timing
# field removed, so that two builds can be compared with `diff -r`:
#   bash scripts/decisions.sh BIN_DIR OUT_DIR [DATA_DIR]
# BIN_DIR holds regionmem-replay and regionmem-bench-scale (e.g. build/examples/tools and
# build/examples/bench, or one folder with both). The SVGs are kept: they draw the WM at the
# snapshot step and the accepted closures.
set -euo pipefail
bin="$1"; out="$2"; data="${3:-$(cd "$(dirname "$0")/../.." && pwd)/shared/data}"
find_bin() { local p; for p in "$bin/$1" "$bin/tools/$1" "$bin/bench/$1"; do [ -x "$p" ] && { echo "$p"; return; }; done
             echo "decisions.sh: no $1 under $bin" >&2; exit 2; }
replay="$(find_bin regionmem-replay)"; scale="$(find_bin regionmem-bench-scale)"
mkdir -p "$out"
strip() {  # drops timing and machine fields
  python3 - "$1" <<'PY'
import json, re, sys
p = sys.argv[1]
timing = re.compile(r'(^|_)(us|ms|s|seconds|time|rss|mib|wall|cpu|machine|passes|host|date)(_|$)|_us_|seconds|peak_rss')
def clean(x):
    if isinstance(x, dict):
        return {k: clean(v) for k, v in x.items() if not timing.search(k)}
    if isinstance(x, list):
        return [clean(v) for v in x]
    return x
d = clean(json.load(open(p)))
json.dump(d, open(p, 'w'), indent=1, sort_keys=True)
PY
}
run() { local name="$1"; shift; echo "decisions: $name" >&2
        "$replay" "$@" --no-progress --report "$out/$name.json" --svg "$out/$name.svg" > /dev/null; strip "$out/$name.json"; }
run town --training-views 1 --epochs 10
for s in 00 02 05 06 07 09; do
  run kitti$s --trajectory "$data/kitti/poses/$s.txt" --format kitti --protocol paper --wm-size 50 --policies rtabmap,region,unbounded --seed 1
done
run kitti00_online --trajectory "$data/kitti/poses/00.txt" --format kitti --protocol online --wm-size 50 --policies rtabmap,region,unbounded --seed 1
for s in 2 3; do
  run market1$s --trajectory "$data/openloris/gt_market_1.txt" --format openloris --protocol sessions --sessions 1,$s --wm-size 50 --seed 1
done
echo "decisions: bench-scale --quick" >&2
"$scale" --quick --report "$out/bench_scale_quick.json" > /dev/null
strip "$out/bench_scale_quick.json"
