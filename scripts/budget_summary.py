#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
# Markdown tables of scripts/replay_budget_table.sh's reports (OUT_DIR): events detected, correct
# closures, share of unbounded's correct closures, LTM loads per step (mean of the runs' means,
# mean of their 95th percentiles, maximum of any step) and the total loads.
#   python3 scripts/budget_summary.py OUT_DIR
import glob
import json
import os
import re
import sys
from collections import defaultdict

out = sys.argv[1]
ORDER = ['region', 'region-oldest-first', 'region (uncapped)', 'random', 'random-uncapped', 'oracle-region',
         'rtabmap', 'rtabmap-no-rehearsal', 'rtabmap-raised', 'unbounded']


def rank(name):
    return ORDER.index(name) if name in ORDER else 99


def load(pattern):
    for f in sorted(glob.glob(os.path.join(out, pattern))):
        yield f, json.load(open(f))


def label(name, budget, raised=None):
    if name == 'oracle-region':
        return 'oracle-region (ORACLE, not a result)'
    if name == 'rtabmap-raised' and raised:
        return f'rtabmap-raised ({raised[0]} + {raised[1]})'
    if name in ('random-uncapped', 'region (uncapped)'):
        return name
    if name == 'unbounded':
        return name
    return f'{name} (<= {budget})'


def row_line(key_cols, name, r, events_total, budget, raised=None, seeds_note=''):
    loads_mean = sum(r['mean']) / len(r['mean'])
    p95 = sum(r['p95']) / len(r['p95'])
    share = r['correct'] / r['unb'] if r['unb'] else float('nan')
    ev = f"{r['events']}/{events_total}" if not r.get('avg') else f"{r['events'] / r['avg']:.1f}/{events_total / r['avg']:.0f} ({min(r['ev_runs'])}-{max(r['ev_runs'])}){seeds_note}"
    corr = f"{r['correct']}" if not r.get('avg') else f"{r['correct'] / r['avg']:.1f}"
    return (f"| {' | '.join(key_cols)} | {label(name, budget, raised)} | {ev} | {corr} | {share:.2f} | "
            f"{loads_mean:.2f} / {p95:.1f} / {r['max']} | {r['total'] if not r.get('avg') else round(r['total'] / r['avg'])} |")


def new_row():
    return dict(events=0, ev_runs=[], correct=0, unb=0, mean=[], p95=[], max=0, total=0, avg=0)


def book(r, p, unb_correct):
    r['events'] += p['events_detected']
    r['ev_runs'].append(p['events_detected'])
    r['correct'] += p['correct_closures']
    r['unb'] += unb_correct
    lp = p['loads_per_step']
    r['mean'].append(lp['mean'])
    r['p95'].append(lp['p95'])
    r['max'] = max(r['max'], lp['max'])
    r['total'] += p['loads_total']


def raised_of(j):
    b = j['parameters']['budget']['rtabmap_raised']
    return b['max_retrieved'], b['max_local_retrieved']


# --- Synthetic KITTI -----------------------------------------------------------------------------
syn = defaultdict(new_row)
syn_events = defaultdict(int)
syn_raised = {}
per_seq = defaultdict(lambda: defaultdict(int))
for f, j in load('syn_k*_b4.json'):
    m = re.search(r'syn_k(\d+)_n(\d+)_s(\d+)_b4', f)
    seq, n, seed = m.group(1), int(m.group(2)), m.group(3)
    unb = j['policies']['unbounded']['correct_closures']
    syn_events[n] += j['ground_truth_events']
    syn_raised[n] = raised_of(j)
    for name, p in j['policies'].items():
        book(syn[(n, name)], p, unb)
        per_seq[(n, name)][seq] += p['events_detected']
    u = f.replace('_b4.json', '_uncapped.json')
    if os.path.exists(u):
        pu = json.load(open(u))['policies']['region']
        book(syn[(n, 'region (uncapped)')], pu, unb)
        per_seq[(n, 'region (uncapped)')][seq] += pu['events_detected']
if syn:
    print('### Synthetic KITTI (00, 02, 05, 06, 07, 09 x seeds 1-5, paper protocol), budget 4 loads per step\n')
    print('| N | policy | events detected | correct closures | share of unbounded | loads / step: mean / p95 / max | total loads |')
    print('|---|---|---|---|---|---|---|')
    for (n, name) in sorted(syn, key=lambda k: (-k[0], rank(k[1]))):
        print(row_line([str(n)], name, syn[(n, name)], syn_events[n], 4, syn_raised.get(n)))
    print('\nEvents detected per sequence (sum of 5 seeds):\n')
    seqs = ['00', '02', '05', '06', '07', '09']
    print('| N | policy | ' + ' | '.join(seqs) + ' |')
    print('|---|---|' + '---|' * len(seqs))
    for (n, name) in sorted(per_seq, key=lambda k: (-k[0], rank(k[1]))):
        print(f"| {n} | {name} | " + ' | '.join(str(per_seq[(n, name)][s]) for s in seqs) + ' |')
    print()

# --- KITTI 00 objects ----------------------------------------------------------------------------
obj = defaultdict(new_row)
obj_events = defaultdict(int)
obj_raised = {}
for f, j in load('obj_*_b*_c1.json'):
    m = re.search(r'obj_(\w+?)_n(\d+)_b(\d+)_c1', f)
    proto, n, b = m.group(1), int(m.group(2)), int(m.group(3))
    key = (proto, n, b)
    unb = j['policies']['unbounded']['correct_closures']
    obj_events[key] = j['ground_truth_events']
    obj_raised[key] = raised_of(j)
    for name, p in j['policies'].items():
        if name.startswith('random'):
            continue
        book(obj[key + (name,)], p, unb)
    u = os.path.join(out, f'obj_{proto}_n{n}_uncapped.json')
    if os.path.exists(u):
        book(obj[key + ('region (uncapped)',)], json.load(open(u))['policies']['region'], unb)
    for c in range(1, 6):
        fc = os.path.join(out, f'obj_{proto}_n{n}_b{b}_c{c}.json')
        if not os.path.exists(fc):
            continue
        jc = json.load(open(fc))
        for name in ('random', 'random-uncapped'):
            r = obj[key + (name,)]
            book(r, jc['policies'][name], unb)
            r['avg'] += 1
if obj:
    print("### KITTI 00 real LiDAR objects (random rows: mean of control seeds 1-5, min-max of events)\n")
    print('| protocol | N | budget | policy | events detected | correct closures | share of unbounded | loads / step: mean / p95 / max | total loads |')
    print('|---|---|---|---|---|---|---|---|---|')
    for key in sorted(obj, key=lambda k: (k[0] != 'prefix', -k[1], -k[2], rank(k[3]))):
        proto, n, b, name = key
        r = obj[key]
        ev_total = obj_events[(proto, n, b)] * (r['avg'] or 1)
        print(row_line([proto, str(n), str(b)], name, r, ev_total, b, obj_raised.get((proto, n, b))))
    print()

# --- GardensPoint --------------------------------------------------------------------------------
gp = defaultdict(lambda: dict(top=[], unb_top=[], correct=0, unb=0, mean=[], p95=[], max=0, total=0))
gp_raised = {}
for f, j in load('gp_*_b4.json'):
    m = re.search(r'gp_(\w+?)_n20_s(\d+)_b4', f)
    session = m.group(1)
    pu = j['policies']['unbounded']
    gp_raised[session] = raised_of(j)
    rows = list(j['policies'].items())
    u = f.replace('_b4.json', '_uncapped.json')
    if os.path.exists(u):
        rows.append(('region (uncapped)', json.load(open(u))['policies']['region']))
    for name, p in rows:
        r = gp[(session, name)]
        r['top'].append(p['wm_top1_true'])
        r['unb_top'].append(pu['wm_top1_true'])
        r['correct'] += p['correct_closures']
        r['unb'] += pu['correct_closures']
        lp = p['loads_per_step']
        r['mean'].append(lp['mean'])
        r['p95'].append(lp['p95'])
        r['max'] = max(r['max'], lp['max'])
        r['total'] += p['loads_total']
if gp:
    print('### GardensPoint (map day_left, N = 20, budget 4, seeds 1-5)\n')
    print('| walk | policy | best WM candidate a true match (of 200, mean) | share of unbounded | correct closures (sum) | closure share | loads / step: mean / p95 / max | total loads (sum) |')
    print('|---|---|---|---|---|---|---|---|')
    for (session, name) in sorted(gp, key=lambda k: (k[0], rank(k[1]))):
        r = gp[(session, name)]
        top = sum(r['top']) / len(r['top'])
        share = sum(r['top']) / sum(r['unb_top']) if sum(r['unb_top']) else float('nan')
        cshare = r['correct'] / r['unb'] if r['unb'] else float('nan')
        print(f"| {session} | {label(name, 4, gp_raised.get(session))} | {top:.1f} | {share:.2f} | {r['correct']} | {cshare:.2f} | "
              f"{sum(r['mean']) / len(r['mean']):.2f} / {sum(r['p95']) / len(r['p95']):.1f} / {r['max']} | {r['total']} |")
