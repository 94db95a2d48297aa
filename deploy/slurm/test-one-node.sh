#!/usr/bin/env bash
# A real scheduler on this machine: installs Debian's slurm-wlm and munge if
# missing, starts munged, slurmctld and slurmd as a one-node cluster,
# submits deploy/slurm/sweep.sbatch as an array of 3 shards over a small
# projected sweep (hover_fusion, 2 levels × 4 seeds) with merge.sbatch after
# it (afterok), waits, and compares the merged CSV with the unsharded
# sweep's. Stops the daemons it started. Usage (as root):
#   deploy/slurm/test-one-node.sh path/to/tidemark
set -euo pipefail
if [ "$(id -u)" -ne 0 ]; then
  echo "test-one-node.sh starts munged, slurmctld and slurmd: run it as root" >&2
  exit 2
fi
bin="$(realpath "${1:?usage: test-one-node.sh TIDEMARK_BINARY}")"
repo="$(cd "$(dirname "$0")/../.." && pwd)"
work="$(mktemp -d /tmp/tidemark-slurm.XXXXXX)"
chmod 755 "$work"

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null
fi

host="$(hostname -s)"
cpus="$(nproc)"
mem=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 / 2 ))
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
cat > /etc/slurm/slurm.conf <<CONF
ClusterName=tidemark-test
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF

started=()
own_munged=""
cleanup() {
  for p in "${started[@]}"; do kill "$p" 2>/dev/null || true; done
  if [ -n "$own_munged" ]; then pkill -x munged || true; fi
}
trap cleanup EXIT

# munge: a key, and a daemon that answers (started here if none does).
if ! munge -n >/dev/null 2>&1; then
  [ -s /etc/munge/munge.key ] || mungekey --create --keyfile /etc/munge/munge.key
  chown munge:munge /etc/munge/munge.key && chmod 400 /etc/munge/munge.key
  mkdir -p /run/munge /var/log/munge /var/lib/munge
  chown munge:munge /run/munge /var/log/munge /var/lib/munge
  runuser -u munge -- munged --force
  own_munged=1
  for _ in $(seq 50); do munge -n >/dev/null 2>&1 && break; sleep 0.2; done
  munge -n >/dev/null
fi
slurmctld -D -i >"$work/ctld.out" 2>&1 &
started+=("$!")
slurmd -D >"$work/slurmd.out" 2>&1 &
started+=("$!")
for _ in $(seq 60); do
  sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)' && break
  sleep 1
done
sinfo

scene="$repo/scenes/hover_fusion.ron"
args="--seeds 4 --control-noise none;realistic"
# shellcheck disable=SC2086
"$bin" sweep "$scene" $args --out "$work/whole.csv" >/dev/null

cd "$work"
ids=$(SCENE="$scene" SWEEP_ARGS="$args" TIDEMARK="$bin" RESULTS="$work/results" \
  MERGED="$work/results/sweep.csv" "$repo/deploy/slurm/submit.sh" 3)
echo "submitted: array and merge jobs $ids"
merge_id="${ids##* }"
sleep 1
# Until the merge job has left the queue (done, or failed).
for _ in $(seq 180); do
  squeue -h -j "$merge_id" 2>/dev/null | grep -q . || break
  sleep 1
done
squeue || true
ls "$work/results"
if cmp "$work/whole.csv" "$work/results/sweep.csv"; then
  echo "slurm: the merged array sweep equals the unsharded sweep byte for byte"
else
  echo "slurm: the merged table differs from the unsharded one" >&2
  cat "$work"/*.out "$work/results/sweep.csv" >&2 || true
  exit 1
fi
