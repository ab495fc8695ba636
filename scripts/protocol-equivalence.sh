#!/usr/bin/env bash
# Protocol equivalence (docs/physics.md, "Paper-scale protocol"): k of the
# default protocol (pour, dt = auto, rest, equilibrium) against the paper's
# literal protocol (lattice, dt = 2e-6 s, paper settling, first reach) for
# two Ψ per shape, 3 seeds each, at the same N, domain and load.
#   scripts/protocol-equivalence.sh [WORKDIR]
# Prints one line per (domain, Ψ, seed): k [95 % CI] of both protocols and
# whether the intervals overlap. Takes about an hour on 2 cores (the literal
# protocol's dt = 2e-6 s dominates): see `campaign plan` of the two files.
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-$(mktemp -d)}
mkdir -p "$work"
bin=target/release/campaign
cargo build --release --locked
for p in new literal; do
  "$bin" submit "scripts/equivalence/$p.toml" --db "$work/equivalence.db"
done
"$bin" report equiv-new --db "$work/equivalence.db" --out "$work/report-new" >/dev/null
"$bin" report equiv-literal --db "$work/equivalence.db" --out "$work/report-literal" >/dev/null
python3 - "$work" <<'PY'
import csv, sys, os
work = sys.argv[1]
def runs(name):
    out = {}
    with open(os.path.join(work, f"report-{name}", "runs.csv")) as f:
        for r in csv.DictReader(f):
            out[(r["domain"], round(float(r["psi"]), 3), r["seed"])] = r
    return out
new, lit = runs("new"), runs("literal")
print(f"{'domain':<6} {'psi':>6} {'seed':>4}  {'k new [95% CI]':<24} {'k literal [95% CI]':<24} overlap")
for key in sorted(new):
    a, b = new[key], lit.get(key)
    if b is None:
        continue
    def k(r):
        return f"{float(r['k']):.3f} [{float(r['k_ci95_lo']):.3f}, {float(r['k_ci95_hi']):.3f}]" if r["k"] else "undefined"
    ok = bool(a["k"] and b["k"]) and not (
        float(a["k_ci95_hi"]) < float(b["k_ci95_lo"]) or float(b["k_ci95_hi"]) < float(a["k_ci95_lo"]))
    print(f"{key[0]:<6} {key[1]:>6} {key[2]:>4}  {k(a):<24} {k(b):<24} {'yes' if ok else 'NO'}")
PY
