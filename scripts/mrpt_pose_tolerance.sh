#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# The MRPT host's pose hand-back at its default tolerance (1 mm / 0.01°) against tolerance 0
# (every pose the optimiser changed goes back), docs/hosts.md "Pose hand-back": Intel
# (development) and ACES (acceptance), REPS interleaved repetitions (default 3) of region N = 50
# on both logs and of unbounded and rtabmap N = 50 on ACES, then one run each of unbounded,
# rtabmap 50, region 20 and rtabmap 20 on Intel at each tolerance. One JSON report per run in
# OUT_DIR; a Markdown summary on stdout (medians over the repetitions of the host's wall-clock
# cost_us_per_keyframe; closures compared pair by pair against the default tolerance's first run).
#   bash scripts/mrpt_pose_tolerance.sh BUILD_DIR OUT_DIR [DATA_DIR] [REPS]
set -euo pipefail
build="$1"; out="$2"; data="${3:-$(cd "$(dirname "$0")/../.." && pwd)/shared/data}"; reps="${4:-3}"
host="$build/examples/regionmem-mrpt-graphslam"; [ -x "$host" ] || host="$build/regionmem-mrpt-graphslam"
D="$data/radish"; mkdir -p "$out"
aces=(--clf "$D/aces.clf" --relations "$D/aces.relations")
one() {  # log policy capacity tolerance rep
  local log="$1" pol="$2" n="$3" tol="$4" rep="$5" cap=() t=() extra=()
  [ "$n" = - ] || cap=(--capacity "$n")
  [ "$tol" = zero ] && t=(--pose-tolerance-m 0 --pose-tolerance-deg 0)
  [ "$log" = aces ] && extra=("${aces[@]}")
  "$host" --rawlog "$D/$log.rawlog" --policy "$pol" "${cap[@]}" "${t[@]}" "${extra[@]}" \
    --out "$out/${log}_${pol}_${n}_${tol}_r${rep}.json" > /dev/null 2>&1
}
for rep in $(seq 1 "$reps"); do for tol in default zero; do
  one intel region 50 "$tol" "$rep"
  one aces region 50 "$tol" "$rep"; one aces unbounded - "$tol" "$rep"; one aces rtabmap 50 "$tol" "$rep"
done; done
for tol in default zero; do
  one intel unbounded - "$tol" 1; one intel rtabmap 50 "$tol" 1; one intel region 20 "$tol" 1; one intel rtabmap 20 "$tol" 1
done
python3 - "$out" <<'PY'
import glob, json, os, re, statistics, sys
runs = {}
for f in sorted(glob.glob(os.path.join(sys.argv[1], '*_r*.json'))):
    log, pol, n, tol, rep = re.search(r'/(intel|aces)_(\w+?)_(\d+|-)_(default|zero)_r(\d+)\.json$', f).groups()
    runs.setdefault((log, pol, n), {}).setdefault(tol, []).append(json.load(open(f)))
med = lambda xs: statistics.median(xs)
print('| log | policy | N | runs per tolerance | closures, default / 0 (every run) | same pairs as default run 1 | update_poses µs/kf, default → 0 (median) | regionmem µs/kf, default → 0 (median) | poses passed per optimisation, default / 0 (keyframes at the end) |')
print('|---|---|---|---|---|---|---|---|---|')
for (log, pol, n), by in sorted(runs.items(), key=lambda kv: (kv[0][0] != 'intel', kv[0][1], kv[0][2])):
    d, z = by.get('default', []), by.get('zero', [])
    ref = d[0]['closures']
    same = all(r['closures'] == ref for r in d + z)
    cd = ','.join(str(r['closures_accepted']) for r in d); cz = ','.join(str(r['closures_accepted']) for r in z)
    up = lambda rs: med([r['cost_us_per_keyframe']['update_poses'] for r in rs])
    rm = lambda rs: med([r['cost_us_per_keyframe']['regionmem'] for r in rs])
    pp = lambda rs: med([r['poses_passed_per_optimisation'] for r in rs])
    print(f"| {log} | {pol} | {n.replace('-', '—')} | {len(d)} / {len(z)} | {cd} / {cz} | {'yes' if same else 'NO'} | "
          f"{up(d):.1f} → {up(z):.1f} | {rm(d):.0f} → {rm(z):.0f} | {pp(d):.0f} / {pp(z):.0f} ({d[0]['keyframes']}) |")
PY
