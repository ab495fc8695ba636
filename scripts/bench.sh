#!/usr/bin/env bash
# Throughput of the three standard scenes (see crates/bench/examples/bench_scenes.rs) on 1
# and 2 threads: median, min and max particle-steps per second over REPEATS
# runs (default 5), and memory per particle: the peak resident set over N
# (bytes/part) and the same less the bare program's resident set
# (sim_bytes/part, what the simulation itself holds at its peak), both from
# a separate run of one repeat (freed simulations of earlier repeats stay in
# the allocator's pools and would inflate the peak), and the heap the
# simulation's arrays hold (heap/part, `Simulation::heap_bytes`: no loading
# transients, no allocator slack). After each row, the
# share of each stage of the step in one more repeat timed stage by stage
# (`dem::stage_timer`; the rates above are measured with the timers off).
#   scripts/bench.sh [REPEATS] [STEPS]     (SCENES="spheres stars" for a subset)
set -euo pipefail
cd "$(dirname "$0")/.."
repeats=${1:-5}
steps=${2:-10000}
cargo build --release --quiet -p granular-bench --example bench_scenes
bin=target/release/examples/bench_scenes
out=$(mktemp)
trap 'rm -f "$out"' EXIT
echo "# $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), $(nproc) cores"
echo "# $(uptime)"
printf "%-8s %7s %6s %14s %14s %14s %10s %14s %10s\n" scene threads N median_rate min_rate max_rate bytes/part sim_bytes/part heap/part
for scene in ${SCENES:-spheres stars crosses}; do
  "$bin" "$scene" 1 1 100 > /dev/null   # settle once (stars, crosses: the shipped states), cached
  for threads in 1 2; do
    "$bin" "$scene" "$threads" "$repeats" "$steps" > "$out"
    "$bin" "$scene" "$threads" 1 100 | grep '^# ' >> "$out"
    stages=$("$bin" "$scene" "$threads" 1 "$steps" stages | grep '^# stages' || true)
    python3 - "$scene" "$threads" "$out" <<'PY'
import sys, statistics
lines = open(sys.argv[3]).read().splitlines()
rows = [l.split() for l in lines if not l.startswith("#")]
def kib(name):
    # The last report: the one-repeat memory run.
    found = [int(l.split()[3]) for l in lines if l.startswith(f"# {name} RSS")]
    return found[-1] if found else float("nan")
rates = [float(r[5]) for r in rows]
n = int(rows[0][2])
per_particle = kib("peak") * 1024 / n
sim_per_particle = (kib("peak") - kib("bare")) * 1024 / n
heap = [l for l in lines if l.startswith("# heap bytes per particle:")]
# "# heap bytes per particle: particles 300, elements 508, ..."
heap_per_particle = sum(float(part.split()[-1]) for part in heap[-1].split(":", 1)[1].split(",")) if heap else float("nan")
print(f"{sys.argv[1]:<8} {sys.argv[2]:>7} {n:>6} {statistics.median(rates):>14.0f} {min(rates):>14.0f} {max(rates):>14.0f} {per_particle:>10.0f} {sim_per_particle:>14.0f} {heap_per_particle:>10.0f}")
PY
    echo "#   ${stages#\# }"
  done
done
echo "# $(uptime)"
