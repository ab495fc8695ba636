#!/usr/bin/env python3
"""Offline, approximate replay of the running-run ETA (src/campaign/run_eta.rs)
at 25/50/75 % of each finished run's wall time, from its run.log progress
lines (every 10 s) and result.json: no new runs, no timing. In the fill, the
particle-steps done are the integral of the particles present (fill % × N)
over the steps (trapezoid between log lines) and the fill's share done is
taken as f² (every particle free); after the fill they are exact (the fill's
count + N per step). Runs with more than one attempt are skipped.

    campaign import --db X.db docs/results/equivalence/equiv-drop-free.tar.gz
    python3 scripts/eta-replay.py equiv-drop-free scripts/equivalence/drop-free.toml X.db 1

(in the folder of X.db, whose runs/ holds the run directories; CAMPAIGN names
the binary, default `campaign`).
"""
import json, sys, subprocess, re, os, statistics as st
name, toml, db, threads = sys.argv[1:5]
C = os.environ.get('CAMPAIGN', 'campaign')
env = dict(os.environ, XDG_CACHE_HOME=os.path.abspath('no-calibration-cache'))
plan = json.loads(subprocess.check_output([C, 'plan', '--json', toml, '--db', db, '--threads-per-run', threads], env=env))
rate_basis = {r['shape']: r['particle_steps_per_s'] for r in plan['rates']}
line_re = re.compile(r'INFO (fill|settle|compress|equilibrate|hold|done) (\d+)% t = ([0-9.]+) s.*wall (\d+) s')
errs = {0.25: [], 0.5: [], 0.75: []}
for p in plan['runs']:
    d = f'runs/{name}/{p["key"][:16]}'
    if not os.path.exists(d + '/result.json'): continue
    r = json.load(open(d + '/result.json'))
    log = open(d + '/run.log').read().split('worker: attempt ')
    if len(log) > 2: continue  # one attempt only
    pts = [(m.group(1), int(m.group(2)) / 100, float(m.group(3)), float(m.group(4))) for m in line_re.finditer(log[-1])]
    dt = p['dt_s']; n = r['n_particles']; W = r['wall_time_s']
    factor = 0.85 if p['shape'] == 'star' else 0.79
    ps_ = r['phase_steps']; fill_steps = ps_['fill']
    fill_ps = r['particle_steps'] - n * (r['steps'] - fill_steps)
    starts = {'fill': 0, 'settle': fill_steps, 'compress': fill_steps + ps_['settle'],
              'equilibrate': fill_steps + ps_['settle'] + ps_['compress'], 'hold': fill_steps + ps_['settle'] + ps_['compress']}
    planned = {'fill': p['fill_steps'], 'settle': p['settle_steps'], 'compress': p['compress_steps'], 'equilibrate': p['measure_steps'], 'hold': p['measure_steps']}
    # fill particle-steps through each log line (trapezoid of present particles)
    acc = 0.0; prev = (0.0, 0.0); fill_done_at = []
    for ph, f, t, w in pts:
        if ph != 'fill': break
        s = t / dt
        acc += 0.5 * (prev[1] + f * n) * (s - prev[0]); prev = (s, f * n)
        fill_done_at.append(acc)
    for q in errs:
        target = q * W
        k = min(range(len(pts)), key=lambda i: abs(pts[i][3] - target))
        ph, f, t, w = pts[k]
        if ph == 'done' or w <= 0: continue
        step = t / dt
        if ph == 'fill':
            done = fill_done_at[k]
            share = f * f
            sc = done / (p['fill_particle_steps'] * share) if share >= 0.05 else 1
            fill_left = p['fill_particle_steps'] * (1 - share) * sc
            dense = p['n'] * (p['settle_steps'] + p['compress_steps'] + p['measure_steps'])
            left = fill_left / factor + dense
            work_done = done / factor
        else:
            into = step - starts[ph]
            rest = max(planned[ph] - into, 0)
            after = {'settle': p['compress_steps'] + p['measure_steps'], 'compress': p['measure_steps']}.get(ph, 0)
            left = n * (rest + after)
            work_done = fill_ps / factor + n * (step - fill_steps)
        rate = work_done / w if w >= 10 else rate_basis[p['shape']]
        eta = left / rate
        truth = W - w
        errs[q].append(((eta - truth) / truth, p['shape'], p['psi'], ph, f))
for q, v in errs.items():
    e = [x[0] for x in v]
    print(f'{name} at {q:.0%} of wall: {len(e)} runs, error median {st.median(e):+.0%}, min {min(e):+.0%}, max {max(e):+.0%}; phases {sorted(set(x[3] for x in v))}')
