#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""The Markdown tables of scripts/host_budget_table.sh OUT_DIR (docs/hosts.md, "Equal retrieval cost").

Per log (Intel, ACES) and row: closures, recall against unbounded memory's closures, ACES's
translational relations error, loads per step (mean / p95 / max, total), milliseconds of LTM loads
per keyframe (mean / p95 / max) and of writes (mean), peak RSS with the LTM on disk and in RAM, and
whether the on-disk run has the same closures (and relations errors) as the in-RAM run. The random
rows are summarised over their seeds (mean, min-max), then the issue's goals are checked.
"""
import glob
import json
import os
import re
import sys


def load(path):
    with open(path) as f:
        return json.load(f)


def same_as_ram(d, r):
    return d['closures'] == r['closures'] and d.get('relations') == r.get('relations')


def row(d, r):
    rec = d.get('reference')
    lt = d['ltm_on_disk']
    lps = d['loads_per_step']
    return {
        'closures': d['closures_accepted'],
        'recalled': rec['recalled'] if rec else None,
        'reference': rec['reference_closures'] if rec else None,
        'trans': d['relations']['trans_mean_m'] if 'relations' in d else None,
        'loads': (lps['mean'], lps['p95'], lps['max']),
        'total': d['loads_total'],
        'load_ms': (lt['load_ms_per_keyframe']['mean'], lt['load_ms_per_keyframe']['p95'],
                    lt['load_ms_per_keyframe']['max']),
        'write_ms': lt['write_ms_per_keyframe']['mean'],
        'rss': d['peak_rss_mib'], 'rss_ram': r['peak_rss_mib'],
        'same': same_as_ram(d, r),
        'raised': d['budget']['rtabmap_raised'],
    }


def fmt_recall(x):
    if x['recalled'] is None:
        return '—'
    return f"{x['recalled']}/{x['reference']} = {100.0 * x['recalled'] / x['reference']:.1f} %"


def main(out):
    runs = {}
    for f in sorted(glob.glob(os.path.join(out, '*.json'))):
        if f.endswith('.ram.json'):
            continue
        name = os.path.basename(f)[:-5]
        runs[name] = row(load(f), load(f[:-5] + '.ram.json'))
    goals = []
    for log, title in (('intel', 'Intel Research Lab'), ('aces', 'ACES building')):
        unb = runs.get(f'{log}_unbounded')
        if unb is None:
            continue
        print(f'\n#### {title}, N = 50\n')
        print('| row | max loads | closures | recall vs unbounded | trans. err. (m) | loads / step mean / p95 / max | '
              'loads total | load ms / keyframe mean / p95 / max | write ms / keyframe | peak RSS disk / RAM (MiB) | '
              'same as in RAM |')
        print('|---|---|---|---|---|---|---|---|---|---|---|')

        def line(label, budget, x):
            t = '—' if x['trans'] is None else f"{x['trans']:.3f}"
            lo = x['loads']
            ms = x['load_ms']
            print(f"| {label} | {budget} | {x['closures']} | {fmt_recall(x)} | {t} | {lo[0]:.2f} / {lo[1]:.0f} / {lo[2]:.0f} | "
                  f"{x['total']} | {ms[0]:.3f} / {ms[1]:.3f} / {ms[2]:.3f} | {x['write_ms']:.3f} | "
                  f"{x['rss']:.1f} / {x['rss_ram']:.1f} | {'yes' if x['same'] else '**no**'} |")

        line('unbounded', '—', unb)
        for b, label in (('4', '4'), ('0', 'uncapped')):
            for name in ('region', 'region-oldest-first', 'rtabmap'):
                x = runs.get(f'{log}_{name}_b{b}')
                if x:
                    line(name, label, x)
            rnd = [v for k, v in sorted(runs.items()) if re.fullmatch(f'{log}_random_b{b}_s\\d+', k)]
            if rnd:
                n = len(rnd)
                rec = [v['recalled'] for v in rnd]
                tr = [v['trans'] for v in rnd if v['trans'] is not None]
                lo = [v['loads'][0] for v in rnd]
                ms = [v['load_ms'][0] for v in rnd]
                t = '—' if not tr else f'{sum(tr) / n:.3f} ({min(tr):.3f}–{max(tr):.3f})'
                print(f"| random (seeds 1–{n}: mean (min–max)) | {label} | {sum(v['closures'] for v in rnd) / n:.1f} | "
                      f"{sum(rec) / n:.1f}/{rnd[0]['reference']} ({min(rec)}–{max(rec)}) | {t} | {sum(lo) / n:.2f} / "
                      f"{max(v['loads'][1] for v in rnd):.0f} / {max(v['loads'][2] for v in rnd):.0f} | "
                      f"{sum(v['total'] for v in rnd) / n:.0f} | {sum(ms) / n:.3f} / {max(v['load_ms'][1] for v in rnd):.3f} / "
                      f"{max(v['load_ms'][2] for v in rnd):.3f} | {sum(v['write_ms'] for v in rnd) / n:.3f} | "
                      f"{max(v['rss'] for v in rnd):.1f} / {max(v['rss_ram'] for v in rnd):.1f} | "
                      f"{'yes' if all(v['same'] for v in rnd) else '**no**'} |")
        x = runs.get(f'{log}_rtabmap-raised')
        if x:
            r = x['raised']
            line(f"rtabmap-raised ({r['max_retrieved']} + {r['max_local_retrieved']})", 'its counts', x)
        reg = runs.get(f'{log}_region_b4')
        if reg and reg['recalled'] is not None:
            share = reg['recalled'] / reg['reference']
            need = 0.95 if log == 'aces' else 0.90
            goals.append(f"- {title}: region at most 4 loads per step recalls {reg['recalled']}/{reg['reference']} = "
                         f"{100 * share:.1f} % of unbounded's closures (goal >= {100 * need:.0f} %): "
                         f"{'met' if share >= need else f'missed by {100 * (need - share):.1f} points'}; "
                         f"max {reg['loads'][2]:.0f} loads in a step.")
            if log == 'aces':
                rel = reg['trans'] / unb['trans'] - 1
                goals.append(f"- ACES translational error: region {reg['trans']:.3f} m vs unbounded {unb['trans']:.3f} m "
                             f"({100 * rel:+.1f} %, goal within +10 %): {'met' if rel <= 0.10 else 'missed'}.")
    print('\nGoals (at most 4 loads per step, N = 50):\n')
    print('\n'.join(goals))


if __name__ == '__main__':
    main(sys.argv[1])
