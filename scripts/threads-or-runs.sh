#!/usr/bin/env bash
# One run alone on two threads, then the same run twice at once on one
# thread each: wall times, rates and final_state_hash of all three
# (docs/performance.md, "Two threads or two runs").
#
#   scripts/threads-or-runs.sh OUT_DIR RUN_ARGS...
#   e.g. scripts/threads-or-runs.sh /tmp/tr --domain 2d --psi 0.473 --seed 1
#
# Uses target/release/campaign (build it first: cargo build --release).
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 OUT_DIR RUN_ARGS... (e.g. $0 /tmp/tr --domain 2d --psi 0.473 --seed 1)" >&2
  exit 2
fi
root=$(cd "$(dirname "$0")/.." && pwd)
bin="$root/target/release/campaign"
[ -x "$bin" ] || { echo "$bin is missing: run cargo build --release first" >&2; exit 2; }
out=$1; shift
mkdir -p "$out"
rm -rf "$out/two-threads" "$out/one-thread-a" "$out/one-thread-b"
now() { date +%s.%N; }
start=$(now)
"$bin" run "$@" --out "$out/two-threads" --threads 2 -q
alone=$(python3 -c "print(round($(now) - $start, 1))")
start=$(now)
"$bin" run "$@" --out "$out/one-thread-a" --threads 1 -q &
a=$!
"$bin" run "$@" --out "$out/one-thread-b" --threads 1 -q &
b=$!
wait $a
wait $b
both=$(python3 -c "print(round($(now) - $start, 1))")
python3 - "$out" "$alone" "$both" <<'PY'
import json, sys
out, alone, both = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
for name in ["two-threads", "one-thread-a", "one-thread-b"]:
    r = json.load(open(f"{out}/{name}/result.json"))
    print(f"{name:13s} N {r['n_particles']:6d} threads {r['threads']} wall {r['wall_time_s']:8.1f} s "
          f"rate {r['particle_steps_per_s'] / 1e6:6.3f} M/s hash {r['final_state_hash'][:16]}")
print(f"1 run on 2 threads {alone} s; 2 runs at once on 1 thread each {both} s; "
      f"runs per hour with 2 x 1 thread over 1 x 2 threads: {2 * alone / both:.2f}x; "
      f"two threads over one beside another run: {both / alone:.2f}x")
PY
