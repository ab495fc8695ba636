#!/usr/bin/env bash
# The smoke campaign through a real Slurm: installs Debian's slurmctld,
# slurmd and munge if absent, starts a one-node cluster on this machine
# (configuration in a scratch folder, nothing in /etc is overwritten but
# /etc/slurm/slurm.conf when none exists), starts a scratch PostgreSQL
# (scripts/pg-test-server.sh), submits the smoke campaign with
# `campaign slurm`, and follows `campaign status` until every run is done.
# Then (unless --quick) a run longer than its allocation: one 3D packing
# under a two-minute time limit, taken over job after job — Slurm's USR1
# warning makes the worker checkpoint it and hand it back, and the next job
# resumes it from the checkpoint until it is done.
#   scripts/slurm-local-test.sh [--quick] [WORKERS]   (default 2; needs root)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
quick=0
if [ "${1:-}" = --quick ]; then quick=1; shift; fi
workers=${1:-2}
[ "$(id -u)" = 0 ] || { echo "run as root: it installs packages and starts daemons" >&2; exit 2; }

echo "== packages"
if ! command -v slurmctld > /dev/null || ! command -v slurmd > /dev/null || ! command -v munged > /dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq slurmctld slurmd slurm-client munge
fi
slurmctld -V

work=$(mktemp -d /tmp/slurm-local-test.XXXX)
chmod 755 "$work"
echo "== scratch folder $work"

echo "== munge"
if ! pgrep -x munged > /dev/null; then
  [ -s /etc/munge/munge.key ] || mungekey --create --force
  mkdir -p /run/munge && chown munge:munge /run/munge
  runuser -u munge -- munged --force
fi
munge -n | unmunge | grep -q 'STATUS: *Success'

echo "== one-node Slurm cluster"
node=$(hostname -s)
conf=/etc/slurm/slurm.conf
if [ -e "$conf" ] && ! grep -q "written by slurm-local-test" "$conf"; then
  echo "$conf exists and is not ours: refusing to touch a real cluster's configuration" >&2
  exit 2
fi
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
cat > "$conf" <<CONF
# written by slurm-local-test.sh: a one-node cluster for testing
ClusterName=local
SlurmctldHost=$node
SlurmUser=root
AuthType=auth/munge
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
KillWait=30
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
$(slurmd -C | head -1)
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
pkill -x slurmctld || true
pkill -x slurmd || true
sleep 1
slurmctld -c -i
slurmd
for _ in $(seq 60); do
  sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed)' && break
  sleep 1
done
sinfo

echo "== PostgreSQL"
pgurl=$(scripts/pg-test-server.sh start "$work/pg" 54331)
cleanup() {
  "$root/scripts/pg-test-server.sh" stop "$work/pg" > /dev/null 2>&1 || true
  pkill -x slurmd || true
  pkill -x slurmctld || true
}
trap cleanup EXIT
db=${pgurl%/*}/slurm_smoke
"$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -1)/psql" "$pgurl" -qc "CREATE DATABASE slurm_smoke"

echo "== build"
cargo build --release --quiet
bin=$root/target/release/campaign

echo "== submit the smoke campaign and its Slurm job array"
cd "$work"
"$bin" submit --detach "$root/campaigns/smoke.toml" --db "$db"
job=$("$bin" slurm smoke --db "$db" --workers "$workers" --time 00:10:00 --checkpoint-dir "$work/runs")
echo "Slurm job $job"
squeue

echo "== follow"
start=$(date +%s)
while :; do
  status=$("$bin" status smoke --db "$db" --json)
  done_runs=$(python3 -c 'import json,sys; c=json.loads(sys.argv[1])["campaigns"][0]; print(c["done"], c["total"], c["failed"])' "$status")
  read -r d t f <<< "$done_runs"
  echo "$(( $(date +%s) - start )) s: $d/$t done, $f failed"
  [ "$d" = "$t" ] && break
  [ "$f" != 0 ] && { "$bin" status smoke --db "$db"; exit 1; }
  [ $(( $(date +%s) - start )) -gt 900 ] && { echo "timed out" >&2; squeue; exit 1; }
  sleep 5
done

echo "== final status"
"$bin" status smoke --db "$db"
python3 - "$("$bin" status smoke --db "$db" --json)" "$job" <<'PY'
import json, sys
c = json.loads(sys.argv[1])["campaigns"][0]
job = sys.argv[2]
assert c["done"] == c["total"] == 8, c
assert [j["job_id"] for j in c["slurm_jobs"]] == [job], c["slurm_jobs"]
places = sorted({(r["host"], r["slurm_job"]) for r in c["runs"]})
assert all(s and s.startswith(job + "_") for _, s in places), places
print("runs per (node, array task):", {f"{h} {s}": sum(1 for r in c["runs"] if (r["host"], r["slurm_job"]) == (h, s)) for h, s in places})
PY
echo "== worker logs"
tail -n 3 "$work"/runs/slurm/*.out
echo "slurm-local-test: smoke campaign done through Slurm job $job"
[ "$quick" = 1 ] && exit 0

echo "== a run longer than its allocation (time limit 00:02:00 per job)"
cat > "$work/long.toml" <<'TOML'
name = "long"
description = "one 3D packing that takes longer than a two-minute allocation"
seeds = 1
max_attempts = 2
threads_per_run = 2
[defaults]
n = 450
settle = "paper"
[[domain]]
domain = "3d"
psi = [0.702]
TOML
"$bin" submit --detach "$work/long.toml" --db "$db"
start=$(date +%s)
for round in $(seq 12); do
  job=$("$bin" slurm long --db "$db" --workers 1 --time 00:02:00 --checkpoint-dir "$work/runs")
  echo "round $round: Slurm job $job"
  while squeue -h -j "$job" 2>/dev/null | grep -q .; do sleep 5; done
  state=$("$bin" status long --db "$db" --json | python3 -c 'import json,sys; r=json.load(sys.stdin)["campaigns"][0]["runs"][0]; print(r["state"], r["phase"], round(r["fraction"] or 0, 3))')
  echo "$(( $(date +%s) - start )) s: after job $job the run is: $state"
  tail -n 2 "$work/runs/slurm/campaign-long-${job}_0.out"
  case "$state" in done*) break ;; esac
done
"$bin" status long --db "$db"
PGOPTIONS="-c client_min_messages=warning" "$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -1)/psql" "$db" \
  -c "SELECT a.number, a.outcome, w.slurm_job, a.host, (a.ended_at - a.started_at) / 1000 AS seconds
      FROM attempts a JOIN workers w ON w.id = a.worker_id JOIN runs r ON r.id = a.run_id
      JOIN campaigns c ON c.id = r.campaign_id WHERE c.name = 'long' ORDER BY a.id"
"$bin" status long --db "$db" --json | python3 -c '
import json, sys
c = json.load(sys.stdin)["campaigns"][0]
assert c["done"] == 1, c
assert len(c["slurm_jobs"]) >= 2, "the run was expected to need more than one allocation"
jobs = len(c["slurm_jobs"])
print(f"slurm-local-test: the long run finished after {jobs} Slurm jobs")
'
