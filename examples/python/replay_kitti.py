#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Replay a KITTI trajectory with the three memory policies from Python and print the table
regionmem-replay prints (the harness runs in C++: eval/replay.hpp, synthetic appearance).

    python3 replay_kitti.py KITTI_POSES_FILE --json OUT.json [--wm-size 50] [--predictor default|mlp] [--epochs E (mlp)] [--seed S]
"""
import argparse
import json
import sys

import regionmem as rm


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("poses")
    ap.add_argument("--json", required=True)
    ap.add_argument("--wm-size", type=int, default=50)
    ap.add_argument("--epochs", type=int, default=None)
    ap.add_argument("--training-views", type=int, default=4)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--policies", default="rtabmap,region,unbounded")
    ap.add_argument("--predictor", default=rm.replay_predictors[0], choices=rm.replay_predictors)
    a = ap.parse_args(argv)

    traj = rm.read_trajectory(a.poses, "kitti", node_rate_hz=1.0)
    last = {}

    def progress(stage, done, total):
        if last.get(stage) != done * 20 // max(total, 1):
            last[stage] = done * 20 // max(total, 1)
            print(f"\r{stage:<10} {done}/{total}", end="" if done < total else "\n", file=sys.stderr)

    r = rm.replay(traj, policies=a.policies.split(","), wm_size=a.wm_size, epochs=a.epochs,
                  training_views=a.training_views, seed=a.seed, predictor=a.predictor, progress=progress)
    events = r["ground_truth_events"]
    print(f"{r['trajectory']}: {r['nodes']} nodes, {events} ground-truth events, WM = {r['wm_size']}, protocol paper")
    print(f"{'policy':<10} {'detected':>9} {'wm_hit':>9} {'correct':>8} {'share':>7} {'false':>6} {'>15m':>8} "
          f"{'retr/s':>6} {'top1':>6} {'mean_wm':>8} {'compared':>11} {'us_p50':>9}")
    for name in a.policies.split(","):
        p = r["policies"][name]
        share = "-" if p["closure_share_of_unbounded"] is None else f"{p['closure_share_of_unbounded']:.3f}"
        top1 = "-" if p["predictor_top1"] is None else f"{p['predictor_top1']:.2f}"
        print(f"{name:<10} {p['events_detected']:>5}/{events:<3} {p['wm_hit_events']:>5}/{events:<3} "
              f"{p['correct_closures']:>8} {share:>7} {p['false_accepts']:>6} {p['false_accepts_beyond_15m']:>8} "
              f"{p['retrieved_per_step']:>6.2f} {top1:>6} {p['mean_wm_size']:>8.1f} {p['candidates_compared']:>11} "
              f"{p['us_per_step_p50']:>9.1f}")
    print(f"regions {r['regions']}, training {r['training_samples']} samples in {r['training_seconds']:.2f} s, "
          f"predictor {r['predictor']} ({r['model_samples']} samples kept), top-1 {r['predictor_top1']:.2f}")
    with open(a.json, "w") as f:
        json.dump(r, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
