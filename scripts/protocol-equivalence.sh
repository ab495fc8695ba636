#!/usr/bin/env bash
# Protocol equivalence (docs/physics.md, "Protocol equivalence"): k and φ of
# one protocol against the paper's literal protocol (lattice, dt = 2e-6 s,
# paper settling, first reach) at the same N, domain and load, per Ψ over
# the files' seeds.
#   scripts/protocol-equivalence.sh [WORKDIR [A B]]
# A and B name campaign files scripts/equivalence/A.toml and B.toml
# (campaigns equiv-A, equiv-B); the default pair is "new literal".
# "freeze-on freeze-off" compares the default protocol with and without the
# deep bed held during the pour, on beds tall enough for it to act (about
# 20 min on 2 cores).
# CAMPAIGN_BIN=path runs that binary instead of building target/release.
# "drop-free literal" compares the default (the drop fill, every particle
# free) with the literal recipe (5 seeds at 2D Ψ = 0.754, 0.585 and 3D
# Ψ = 0.86, 0.702, 0.53, 0.419); "new literal" the pour.
# Prints one line per (domain, Ψ, seed): k [95 % CI] of both protocols and
# whether the intervals overlap; then one line per (domain, Ψ): mean φ and
# mean k ± standard error over seeds of each, and whether A passes against
# B: |Δφ| ≤ 0.01 and |Δk| ≤ 2 standard errors of the difference
# (sqrt(se_A² + se_B²)). JOBS=n (default 2) runs n one-thread runs at once.
# The literal protocol's dt = 2e-6 s dominates the cost: `campaign plan`
# of the two files (about 2 h for "drop literal" on 2 cores).
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-$(mktemp -d)}
mkdir -p "$work"
bin=${CAMPAIGN_BIN:-target/release/campaign}
if [ -z "${CAMPAIGN_BIN:-}" ]; then cargo build --release --locked; fi
a=${2:-new}
b=${3:-literal}
for p in "$a" "$b"; do
  "$bin" submit "scripts/equivalence/$p.toml" --db "$work/equivalence.db" \
    --jobs "${JOBS:-2}" --threads-per-run 1
  "$bin" report "equiv-$p" --db "$work/equivalence.db" --out "$work/report-$p" >/dev/null
done
python3 - "$work" "$a" "$b" <<'PY'
import csv, math, os, sys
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

def summary(table, point):
    rows = [r for key, r in table.items() if key[:2] == point]
    ks = [float(r["k"]) for r in rows if r["k"]]
    phis = [float(r["packing_fraction"]) for r in rows if r["packing_fraction"]]
    if not ks or not phis:
        return None
    mean = sum(ks) / len(ks)
    se = (math.sqrt(sum((x - mean) ** 2 for x in ks) / (len(ks) - 1) / len(ks))
          if len(ks) > 1 else float("nan"))
    phi = sum(phis) / len(phis)
    phi_sd = (math.sqrt(sum((x - phi) ** 2 for x in phis) / (len(phis) - 1))
              if len(phis) > 1 else float("nan"))
    return len(ks), mean, se, phi, phi_sd

print()
print(f"| domain, Ψ | {a_name}: seeds, φ ± sd, k ± se | {b_name}: seeds, φ ± sd, k ± se | Δφ | Δk / se(Δ) | passes |")
print("|---|---|---|---|---|---|")
for point in sorted({key[:2] for key in new} | {key[:2] for key in lit}):
    sa, sb = summary(new, point), summary(lit, point)
    def cell(s):
        return "—" if s is None else f"{s[0]}, {s[3]:.3f} ± {s[4]:.3f}, {s[1]:.3f} ± {s[2]:.3f}"
    if sa is None or sb is None:
        print(f"| {point[0]} {point[1]} | {cell(sa)} | {cell(sb)} | | | not measured |")
        continue
    dphi = sa[3] - sb[3]
    se = math.hypot(sa[2], sb[2])
    if not math.isfinite(se):
        print(f"| {point[0]} {point[1]} | {cell(sa)} | {cell(sb)} | {dphi:+.3f} | | needs 2 seeds of each |")
        continue
    z = (sa[1] - sb[1]) / se if se > 0 else float("nan")
    ok = abs(dphi) <= 0.01 and abs(z) <= 2.0
    print(f"| {point[0]} {point[1]} | {cell(sa)} | {cell(sb)} | {dphi:+.3f} | {z:+.2f} | {'yes' if ok else 'NO'} |")
PY
