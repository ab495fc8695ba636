#!/usr/bin/env python3
"""The plan's predicted particle-steps (and N, phase steps) against those
of archived runs: each archive (`campaign export`) is imported into a
scratch database, its campaign file is planned with `campaign plan --json`,
and every finished run's result.json is set beside its planned row.

    scripts/plan-vs-runs.py docs/results/equivalence/equiv-*.tar.gz
    scripts/plan-vs-runs.py --markdown ARCHIVE...   (the table of docs/performance.md)
    scripts/plan-vs-runs.py --json ARCHIVE...       (one object per run)

CAMPAIGN names the binary (default `campaign`). No runs are made; the
scratch directory is removed afterwards. The plan is made with the
campaign's own threads per run and without calibration cache (the rates
do not enter the particle-steps).
"""
import json, os, statistics as st, subprocess, sys, tarfile, tempfile

C = os.environ.get('CAMPAIGN', 'campaign')
args = sys.argv[1:]
fmt = 'text'
if args and args[0] in ('--markdown', '--json'):
    fmt = args.pop(0)[2:]
if not args:
    sys.exit(__doc__)

sys.dont_write_bytecode = True  # no __pycache__ in scripts/
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
campaign_file = __import__('plan-vs-runs-lib').campaign_file

PHASES = [('fill', 'fill_steps'), ('settle', 'settle_steps'),
          ('compress', 'compress_steps'), ('measure', 'measure_steps')]
rows = []
with tempfile.TemporaryDirectory() as tmp:
    env = dict(os.environ, XDG_CACHE_HOME=os.path.join(tmp, 'cache'))
    db = os.path.join(tmp, 'scratch.db')
    for archive in args:
        subprocess.run([C, 'import', '-q', '--db', db, archive], check=True, env=env, stdout=subprocess.DEVNULL)
        with tarfile.open(archive) as t:
            whole = json.load(t.extractfile('campaign.json'))
        camp, runs = whole['campaign'], [json.loads(r['spec_json']) for r in whole['runs']]
        toml = os.path.join(tmp, camp['name'] + '.toml')
        open(toml, 'w').write(campaign_file(camp['name'], runs))
        plan = json.loads(subprocess.check_output(
            [C, 'plan', '--json', '-q', toml, '--db', db], env=env))
        for p in plan['runs']:
            f = os.path.join(tmp, 'runs', camp['name'], p['key'][:16], 'result.json')
            if not os.path.exists(f):
                continue
            r = json.load(open(f))
            ps = r['phase_steps']
            n = r['n_particles']
            fill_ps = r['particle_steps'] - n * (r['steps'] - ps['fill'])
            rows.append({
                'campaign': camp['name'], 'domain': p['domain'], 'shape': p['shape'],
                'fill_kind': r['spec']['fill'], 'psi': p['psi'], 'seed': p['seed'],
                'n_auto': r['spec']['n'] == 'auto',
                # the rest rule never fired: settling ran to the paper's time
                'never_at_rest': r['spec']['settle'] == 'rest' and not r['settled_early'],
                'n': [p['n'], n],
                'fill_particle_steps': [p['fill_particle_steps'], fill_ps],
                **{ph: [p[k], ps[ph]] for ph, k in PHASES},
                'particle_steps': [p['particle_steps'], r['particle_steps']],
                'error': p['particle_steps'] / r['particle_steps'] - 1,
                'plan': p,
            })

if fmt == 'json':
    print(json.dumps(rows, indent=1))
    sys.exit()

def e(v):
    return f'{v[0] / v[1] - 1:+.0%}' if v[1] else ('=' if v[0] == 0 else 'n/a')

if fmt == 'markdown':
    print('| campaign | run | N plan/run | fill | settle | compress | measure | particle-steps plan | run | error |')
    print('|---|---|---|---|---|---|---|---|---|---|')
    for r in rows:
        print(f"| {r['campaign']} | {r['domain']} {r['shape']} Ψ={r['psi']} s{r['seed']}{' (never at rest)' if r['never_at_rest'] else ''} | {r['n'][0]}/{r['n'][1]} "
              f"| {e(r['fill_particle_steps'])} | {e(r['settle'])} | {e(r['compress'])} | {e(r['measure'])} "
              f"| {r['particle_steps'][0] / 1e6:.1f} M | {r['particle_steps'][1] / 1e6:.1f} M | {r['error']:+.0%} |")
else:
    for r in rows:
        print(f"{r['campaign']:18} {r['domain']} {r['shape']:5} psi={r['psi']:<5} seed {r['seed']}  N {r['n'][0]}/{r['n'][1]}"
              f"  fill-ps {e(r['fill_particle_steps']):>5} settle {e(r['settle']):>5} compress {e(r['compress']):>5}"
              f" measure {e(r['measure']):>6}  particle-steps {r['particle_steps'][0] / 1e6:7.1f} M / {r['particle_steps'][1] / 1e6:7.1f} M {r['error']:+.0%}")
# Summary per campaign, domain and shape: the errors' median and largest |error|.
groups = {}
for r in rows:
    groups.setdefault((r['campaign'], r['fill_kind'], r['domain'], r['shape']), []).append((r['error'], r['never_at_rest']))
print()
print('| campaign | fill | domain, shape | runs | median error | median abs(error) | largest abs(error) | largest, runs that came to rest |' if fmt == 'markdown'
      else 'summary (campaign, fill, domain, shape: runs, median error, median and largest |error|, largest of the runs that came to rest)')
if fmt == 'markdown':
    print('|---|---|---|---|---|---|---|---|')
for (c, fill, d, s), v in groups.items():
    e = [x for x, _ in v]
    big = max(e, key=abs)
    rested = [x for x, never in v if not never]
    big_rested = f'{max(rested, key=abs):+.0%}' if rested else 'n/a'
    never = len(v) - len(rested)
    if fmt == 'markdown':
        print(f'| {c} | {fill} | {d} {s} | {len(v)} | {st.median(e):+.0%} | {st.median(map(abs, e)):.0%} | {big:+.0%} | {big_rested} ({never} never at rest) |')
    else:
        print(f'{c:18} {fill:8} {d} {s:5}: {len(v):2} runs, median {st.median(e):+.0%}, median |e| {st.median(map(abs, e)):.0%}, '
              f'largest {big:+.0%}; came to rest: largest {big_rested} ({never} never at rest)')
autos = [r for r in rows if r['n_auto']]
print(f"\nn = \"auto\": {len(autos)} runs" + ''.join(
    f"\n  {r['campaign']} {r['domain']} {r['shape']} psi={r['psi']} seed {r['seed']}: N plan {r['n'][0]}, run {r['n'][1]} ({r['n'][0] / r['n'][1] - 1:+.0%})" for r in autos))
