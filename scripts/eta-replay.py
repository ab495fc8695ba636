#!/usr/bin/env python3
"""Offline, approximate replay of the running-run ETA (crates/queue/src/run_eta.rs)
at 25/50/75 % of each finished run's wall time, from its run.log progress
lines (every 10 s) and result.json: no new runs, no timing. Each archive
(`campaign export`) is imported into a scratch database and planned from its
runs' resolved specs (as scripts/plan-vs-runs.py does), with the rates of
its own finished runs. In the fill, the particle-steps done are rebuilt from
the run's own batches (its `pour_batches` at even periods over its fill
steps, each batch N/batches, the run's fill particle-steps shared out as
the free batches' would be) and the fill's share done is the plan's
(`RunPlan::fill_share_done` of `fill_periods_done`: the drop's periods from
its steps); after the fill they are exact (the fill's count + N per step), and the
rate is the dense phases' own since the first progress line after the
fill, as the code's. Not replayed: the code's rule that a capped phase past
half its planned steps lasts as long again (its cap is not in the log).
Runs with more than one attempt are skipped.

    scripts/eta-replay.py [--correct] docs/results/equivalence/equiv-drop-free.tar.gz ...

--runs also prints each run's errors (Ψ, seed, N, wall time, the phase at
each point).

--correct applies the per-database correction of the code
(`Rates::phase_correction`, `run_eta::corrected_plan`): each dense phase's planned steps scaled by the median
actual/planned of that phase among the database's other finished runs of
the same domain, shape and fill (at least 3). CAMPAIGN names the binary
(default `campaign`).
"""
import json, math, os, re, statistics as st, subprocess, sys, tarfile, tempfile

C = os.environ.get('CAMPAIGN', 'campaign')
args = sys.argv[1:]
correct = '--correct' in args
per_run = '--runs' in args
args = [a for a in args if a not in ('--correct', '--runs')]
if not args:
    sys.exit(__doc__)
sys.dont_write_bytecode = True  # no __pycache__ in scripts/
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
campaign_file = __import__('plan-vs-runs-lib').campaign_file

line_re = re.compile(r'INFO (fill|settle|compress|equilibrate|hold|done) (\d+)% t = ([0-9.]+) s.*wall (\d+) s')
MIN_CORRECTION_RUNS = 3
DENSE_PRIOR_S = 10.0  # as run_eta.rs


def fill_rate_factor(shape, fill):
    """As plan.rs's fill_rate_factor."""
    if shape == 'star':
        return 1.1 if fill == 'drop' else 0.85
    return 1.0 if fill == 'drop' else 0.79


def present(j, b, free=float('inf')):
    return max(min(j / b, 1.0) - max(j - free, 0) / b, 0.0)


def share_done(periods, b):
    """As RunPlan::fill_share_done, every particle free."""
    last = math.ceil(b)
    x = min(max(periods, 0.0), last)
    full = math.floor(x)
    done = sum(present(j, b) for j in range(1, full + 1)) + (x - full) * present(full + 1, b)
    return done / sum(present(j, b) for j in range(1, last + 1))


def periods_done(p, fill, fraction, steps):
    """As RunPlan::fill_periods_done."""
    b = max(p['fill_batches'], 1.0)
    if fill == 'drop' and p['fill_steps'] > 0:
        return min(max(steps / (p['fill_steps'] / math.ceil(b)), 0.0), math.ceil(b))
    return min(max(fraction * b - 0.5, 0.0), math.ceil(b))


with tempfile.TemporaryDirectory() as tmp:
    env = dict(os.environ, XDG_CACHE_HOME=os.path.join(tmp, 'cache'))
    db = os.path.join(tmp, 'scratch.db')
    runs = []
    for archive in args:
        subprocess.run([C, 'import', '-q', '--db', db, archive], check=True, env=env,
                       stdout=subprocess.DEVNULL)
        with tarfile.open(archive) as t:
            whole = json.load(t.extractfile('campaign.json'))
        name = whole['campaign']['name']
        toml = os.path.join(tmp, name + '.toml')
        open(toml, 'w').write(campaign_file(name, [json.loads(r['spec_json']) for r in whole['runs']]))
        plan = json.loads(subprocess.check_output(
            [C, 'plan', '--json', '-q', toml, '--db', db, '--threads-per-run', '1'], env=env))
        rate_basis = {r['shape']: r['particle_steps_per_s'] for r in plan['rates']}
        for p in plan['runs']:
            d = os.path.join(tmp, 'runs', name, p['key'][:16])
            if not os.path.exists(d + '/result.json'):
                continue
            r = json.load(open(d + '/result.json'))
            runs.append((name, p, r, open(d + '/run.log').read(), rate_basis))

# Actual over planned steps of each dense phase, by (domain, shape, fill).
PH = {'settle': 'settle_steps', 'compress': 'compress_steps', 'measure': 'measure_steps'}
ratios = {}
for name, p, r, _, _ in runs:
    k = (p['domain'], p['shape'], r['spec']['fill'])
    for ph, key in PH.items():
        if p[key] > 0:
            ratios.setdefault(k, {}).setdefault(ph, []).append((p['key'], r['phase_steps'][ph] / p[key]))


def correction(p, fill, ph):
    """The median actual/planned of phase `ph` among the other runs of the
    same shape and fill (the replayed run is not yet finished)."""
    if not correct:
        return 1.0
    v = [x for key, x in ratios.get((p['domain'], p['shape'], fill), {}).get(ph, []) if key != p['key']]
    return st.median(v) if len(v) >= MIN_CORRECTION_RUNS else 1.0


errs = {}
for name, p, r, text, rate_basis in runs:
    log = text.split('worker: attempt ')
    if len(log) > 2:
        continue  # one attempt only
    pts = [(m.group(1), int(m.group(2)) / 100, float(m.group(3)), float(m.group(4))) for m in line_re.finditer(log[-1])]
    dt = p['dt_s']; n = r['n_particles']; W = r['wall_time_s']; fill = r['spec']['fill']
    factor = fill_rate_factor(p['shape'], fill)
    ps_ = r['phase_steps']; fill_steps = ps_['fill']
    fill_ps = r['particle_steps'] - n * (r['steps'] - fill_steps)
    starts = {'fill': 0, 'settle': fill_steps, 'compress': fill_steps + ps_['settle'],
              'equilibrate': fill_steps + ps_['settle'] + ps_['compress'], 'hold': fill_steps + ps_['settle'] + ps_['compress']}
    cs = {ph: correction(p, fill, ph) for ph in PH}
    planned = {'fill': p['fill_steps'], 'settle': p['settle_steps'] * cs['settle'],
               'compress': p['compress_steps'] * cs['compress'], 'equilibrate': p['measure_steps'] * cs['measure'],
               'hold': p['measure_steps'] * cs['measure']}
    # The run's own fill: its batches at even periods, its particle-steps.
    run_b = max(r.get('pour_batches') or 1, 1)
    run_period = fill_steps / run_b if fill_steps else 1.0
    whole = sum(present(j, run_b) for j in range(1, run_b + 1))

    def fill_done(step):
        x = min(step / run_period, run_b)
        full = math.floor(x)
        c = sum(present(j, run_b) for j in range(1, full + 1)) + (x - full) * present(full + 1, run_b)
        return fill_ps * c / whole
    for q in (0.25, 0.5, 0.75):
        target = q * W
        k = min(range(len(pts)), key=lambda i: abs(pts[i][3] - target))
        ph, f, t, w = pts[k]
        if ph == 'done' or w <= 0:
            continue
        step = t / dt
        if ph == 'fill':
            done = fill_done(step)
            share = share_done(periods_done(p, fill, f, step), p['fill_batches'])
            sc = done / (p['fill_particle_steps'] * share) if share >= 0.05 else 1
            fill_left = p['fill_particle_steps'] * (1 - share) * sc
            dense = p['n'] * (planned['settle'] + planned['compress'] + planned['equilibrate'])
            left = fill_left / factor + dense
            work_done = done / factor
        else:
            into = step - starts[ph]
            rest = max(planned[ph] - into, 0)
            after = {'settle': planned['compress'] + planned['equilibrate'], 'compress': planned['equilibrate']}.get(ph, 0)
            left = n * (rest + after)
            work_done = fill_ps / factor + n * (step - fill_steps)
        own = work_done / w if w >= 10 else None
        rate = own or rate_basis[p['shape']]
        if ph != 'fill':
            # As run_eta.rs: after the fill, the dense phases' own rate in
            # this attempt, leaning on the average so far for its first
            # DENSE_PRIOR_S seconds.
            first = next((x for x in pts if x[0] != 'fill'), pts[k])
            span = w - first[3]
            if span > 0:
                dense = n * (step - first[2] / dt) / span
                if own is not None:
                    rate = (dense * span + own * DENSE_PRIOR_S) / (span + DENSE_PRIOR_S)
                elif span >= 10:
                    rate = dense
        truth = W - w
        errs.setdefault((name, q), []).append(((left / rate - truth) / truth, ph))
        if per_run:
            print(f'{name} {p["domain"]} psi={r["psi"]:.3f} seed={r["seed"]} N={n} wall={W:.0f} s: '
                  f'at {q:.0%} ({ph} {f:.0%}) ETA {left / rate:.0f} s, truth {truth:.0f} s, '
                  f'error {(left / rate - truth) / truth:+.0%}')
for (name, q), v in errs.items():
    e = [x[0] for x in v]
    print(f'{name} at {q:.0%} of wall: {len(e)} runs, error median {st.median(e):+.0%}, '
          f'min {min(e):+.0%}, max {max(e):+.0%}; phases {sorted(set(x[1] for x in v))}')
