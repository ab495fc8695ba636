#!/usr/bin/env bash
# Scene (a) (7,452 spheres, see scripts/liggghts/spheres.in) in LIGGGHTS and
# in this project, alternating, on one thread each: prints both rates in
# particle-steps per second and their ratio.
#   scripts/bench-vs-liggghts.sh [ROUNDS] [TIMED_STEPS]
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-3}
timed=${2:-10000}
settle=60000
if ! command -v liggghts >/dev/null; then
  echo "installing Debian's liggghts" >&2
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq liggghts >/dev/null
fi
cargo build --release --quiet -p granular-bench --example bench_scenes
ours=target/release/examples/bench_scenes
"$ours" spheres 1 1 100 > /dev/null   # settle once, cached
work=$(mktemp -d)
echo "# $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), 1 thread each, $timed timed steps after $settle settling steps"
for round in $(seq "$rounds"); do
  (cd "$work" && OMP_NUM_THREADS=1 liggghts -var settle $settle -var timed "$timed" -in "$OLDPWD/scripts/liggghts/spheres.in" > lig.log)
  loop=$(grep "Loop time" "$work/lig.log" | tail -1)
  lig_seconds=$(echo "$loop" | awk '{print $4}')
  atoms=$(echo "$loop" | awk '{for (i = 1; i <= NF; i++) if ($i == "with") print $(i + 1)}')
  lig_rate=$(python3 -c "print(f'{$atoms * $timed / $lig_seconds:.0f}')")
  our_rate=$("$ours" spheres 1 1 "$timed" | awk '!/^#/ {print $6}')
  ratio=$(python3 -c "print(f'{$our_rate / $lig_rate:.2f}')")
  echo "round $round: LIGGGHTS $lig_rate  ours $our_rate  ours/LIGGGHTS $ratio"
done
