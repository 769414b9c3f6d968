#!/usr/bin/env bash
# A single-node Slurm cluster for tests and trials: munged + slurmctld + slurmd, all configured under one
# directory (default /tmp/subsoil-slurm, or $SUBSOIL_SLURM_DIR), on this machine's CPUs, one partition `local`.
#   scripts/slurm/local-cluster.sh start   # prints `export SLURM_CONF=…`: eval "$(… start)" to use sbatch
#   scripts/slurm/local-cluster.sh stop
#   scripts/slurm/local-cluster.sh env     # the export line again
# Needs Debian's slurm-wlm and munge (apt-get install -y slurm-wlm munge); runs as root or as a user (the
# daemons then run as that user). Nothing outside the directory is touched.
set -euo pipefail
dir=${SUBSOIL_SLURM_DIR:-/tmp/subsoil-slurm}
conf=$dir/slurm.conf
cmd=${1:-}

need() { command -v "$1" >/dev/null || { echo "$1 not found: apt-get install -y slurm-wlm munge" >&2; exit 2; }; }

stop() {
  for p in slurmd slurmctld munged; do
    pid=$(cat "$dir/$p.pid" 2>/dev/null || true)
    if [ -n "$pid" ]; then
      kill "$pid" 2>/dev/null || true
      for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    fi
    rm -f "$dir/$p.pid"
  done
}

case "$cmd" in
  start)
    need munged; need slurmctld; need slurmd; need sbatch
    stop
    user=$(id -un); host=$(hostname -s); cpus=$(nproc)
    # Ports from the directory's name, so two clusters in two directories do not collide.
    base=$(( 20000 + $(printf '%s' "$dir" | cksum | cut -d' ' -f1) % 20000 ))
    mkdir -p "$dir/munge" "$dir/state" "$dir/spool" "$dir/log"
    chmod 700 "$dir/munge"
    [ -f "$dir/munge/munge.key" ] || { dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 2>/dev/null; chmod 600 "$dir/munge/munge.key"; }
    munged --force --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.socket" \
      --pid-file="$dir/munged.pid" --log-file="$dir/log/munged.log" --seed-file="$dir/munge/munge.seed"
    cat > "$conf" <<CONF
ClusterName=subsoil-local
SlurmctldHost=$host
SlurmUser=$user
SlurmdUser=$user
SlurmctldPort=$base
SlurmdPort=$((base + 1))
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$dir/munge/munge.socket
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SlurmctldTimeout=30
SlurmdTimeout=30
MinJobAge=3600
KillWait=5
NodeName=$host CPUs=$cpus State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
    export SLURM_CONF=$conf
    slurmctld -f "$conf"
    slurmd -f "$conf"
    for _ in $(seq 100); do
      if sinfo -h -o '%T' 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
        echo "export SLURM_CONF=$conf"; exit 0
      fi
      sleep 0.2
    done
    echo "the local cluster did not come up; logs in $dir/log" >&2; sinfo >&2 || true; exit 1
    ;;
  stop) stop ;;
  env) echo "export SLURM_CONF=$conf" ;;
  *) echo "usage: $0 start|stop|env" >&2; exit 2 ;;
esac
