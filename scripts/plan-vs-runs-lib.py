"""The campaign file of an archive's runs as they were resolved, for
scripts/plan-vs-runs.py and scripts/eta-replay.py."""
import json


def toml_value(v):
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, dict):
        return '{ ' + ', '.join(f'{k} = {toml_value(x)}' for k, x in v.items()) + ' }'
    if isinstance(v, str):
        return json.dumps(v)
    return repr(v)


def campaign_file(name, specs):
    """The campaign file of the archive's runs as they were resolved (the
    campaign's own file, planned with today's defaults, can name other
    runs: equiv-drop was made while the drop held the deep bed by
    default): one domain block per spec less its seed and Ψ, every field
    given."""
    seeds = sorted({s['seed'] for s in specs})
    blocks = {}
    for s in specs:
        rest = {k: v for k, v in s.items() if k not in ('seed', 'psi', 'domain', 'shape', 'n') and v is not None}
        key = json.dumps([s['domain'], s['shape'], s['n'], rest], sort_keys=True)
        blocks.setdefault(key, (s, rest, set()))[2].add(s['psi'])
    out = [f'name = "{name}"', f'seeds = {seeds}']
    for s, rest, psis in blocks.values():
        out += ['[[domain]]', f'domain = "{s["domain"]}"', f'shape = "{s["shape"]}"',
                f'psi = [{", ".join(repr(p) for p in sorted(psis))}]', f'n = {toml_value(s["n"])}',
                f'overrides = {toml_value(rest)}']
    return '\n'.join(out) + '\n'
