#!/usr/bin/env bash
# Protocol equivalence (docs/physics.md, "Paper-scale protocol"): k of the
# default protocol (pour, dt = auto, rest, equilibrium) against the paper's
# literal protocol (lattice, dt = 2e-6 s, paper settling, first reach) for
# two Ψ per shape, 3 seeds each, at the same N, domain and load.
#   scripts/protocol-equivalence.sh [WORKDIR [A B]]
# A and B name campaign files scripts/equivalence/A.toml and B.toml
# (campaigns equiv-A, equiv-B); the default pair is "new literal".
# "freeze-on freeze-off" compares the default protocol with and without the
# deep bed held during the pour, on beds tall enough for it to act (about
# 20 min on 2 cores).
# CAMPAIGN_BIN=path runs that binary instead of building target/release.
# Prints one line per (domain, Ψ, seed): k [95 % CI] of both protocols and
# whether the intervals overlap. Takes about an hour on 2 cores (the literal
# protocol's dt = 2e-6 s dominates): see `campaign plan` of the two files.
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-$(mktemp -d)}
mkdir -p "$work"
bin=${CAMPAIGN_BIN:-target/release/campaign}
if [ -z "${CAMPAIGN_BIN:-}" ]; then cargo build --release --locked; fi
a=${2:-new}
b=${3:-literal}
for p in "$a" "$b"; do
  "$bin" submit "scripts/equivalence/$p.toml" --db "$work/equivalence.db"
  "$bin" report "equiv-$p" --db "$work/equivalence.db" --out "$work/report-$p" >/dev/null
done
python3 - "$work" "$a" "$b" <<'PY'
import csv, sys, os
work, a_name, b_name = sys.argv[1:4]
def runs(name):
    out = {}
    with open(os.path.join(work, f"report-{name}", "runs.csv")) as f:
        for r in csv.DictReader(f):
            out[(r["domain"], round(float(r["psi"]), 3), r["seed"])] = r
    return out
new, lit = runs(a_name), runs(b_name)
print(f"{'domain':<6} {'psi':>6} {'seed':>4}  {'k ' + a_name + ' [95% CI]':<24} {'k ' + b_name + ' [95% CI]':<24} overlap")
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
