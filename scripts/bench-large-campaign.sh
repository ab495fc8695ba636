#!/usr/bin/env bash
# Times the campaign commands on a 10,000-run campaign (20 Ψ × 500 seeds of
# a tiny 2D run), on SQLite and, given a server, on PostgreSQL:
#   scripts/bench-large-campaign.sh [POSTGRES_ADMIN_URL]
# e.g. scripts/bench-large-campaign.sh "$(scripts/pg-test-server.sh start /tmp/pg)"
# `plan` and `submit --detach` of the fresh campaign, then, once every run
# has a (fake) result, `status`, `results` and `report`. The results are
# made up by crates/queue/examples/fake_results.rs through the store's own API (claim
# and finish): nothing is simulated. A database named large_bench_PID is
# created on the server and dropped afterwards. Set CAMPAIGN_BIN to time
# another build of the binary (the fake results always come from this one).
set -euo pipefail
cd "$(dirname "$0")/.."
admin=${1:-}
cargo build --release --quiet --bin campaign --example fake_results
bin=${CAMPAIGN_BIN:-$PWD/target/release/campaign}
fake=$PWD/target/release/examples/fake_results
work=$(mktemp -d /tmp/bench-large-XXXXXX)
trap 'rm -rf "$work"' EXIT
python3 - "$work/large.toml" <<'PY'
import sys
psi = ", ".join(f"{0.96 - 0.013 * i:.3f}" for i in range(20))
open(sys.argv[1], "w").write(f"""name = "large"
seeds = 500
threads_per_run = 1
[defaults]
n = 10
[[domain]]
domain = "2d"
psi = [{psi}]
""")
PY

# Seconds a command takes (its output discarded; a failure stops the script).
timed() {
  local start end
  start=$(date +%s.%N)
  "$@" >/dev/null 2>"$work/stderr" || { cat "$work/stderr" >&2; exit 1; }
  end=$(date +%s.%N)
  awk -v s="$start" -v e="$end" 'BEGIN { printf "%.2f", e - s }'
}

bench() {
  local db=$1 label=$2
  printf '%-10s plan %6s s' "$label" "$(timed "$bin" plan "$work/large.toml")"
  printf '   submit --detach %6s s' "$(timed "$bin" submit --detach "$work/large.toml" --db "$db")"
  "$fake" "$db" large 2>/dev/null
  printf '   status %6s s' "$(timed "$bin" status --db "$db")"
  printf '   results %6s s' "$(timed "$bin" results large --db "$db")"
  printf '   report %6s s\n' "$(timed "$bin" report large --db "$db" --out "$work/report-$label")"
}

echo "10,000 runs (20 Ψ × 500 seeds); $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"
bench "$work/c.db" sqlite
if [ -n "$admin" ]; then
  name=large_bench_$$
  psql -q "$admin" -c "CREATE DATABASE $name"
  url=$(python3 -c 'import sys, urllib.parse as u; p = u.urlparse(sys.argv[1]); print(p._replace(path="/" + sys.argv[2]).geturl())' "$admin" "$name")
  bench "$url" postgres
  psql -q "$admin" -c "DROP DATABASE $name WITH (FORCE)"
fi
