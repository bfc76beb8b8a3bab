#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, entirely under a scratch directory:
# a generated munge key and munged on its own socket, a generated slurm.conf
# (this host as the only node, free ports), slurmctld and slurmd. For trying
# the farm scripts (and for the test) without touching /etc.
#   local_cluster.sh start DIR   starts it; prints "export SLURM_CONF=DIR/slurm.conf"
#   local_cluster.sh stop DIR    stops everything it started under DIR
# Needs root (slurmd runs job steps as their owner) and slurm-wlm, munge.
# Exits 77 when the daemons cannot start here (missing packages, not root,
# no free port), with the reason on stderr.
set -uo pipefail
cmd=${1:-}
dir=${2:-}
[ -n "$cmd" ] && [ -n "$dir" ] || { echo "usage: $0 start|stop DIR" >&2; exit 1; }

skip() { echo "local_cluster: cannot start Slurm here: $*" >&2; exit 77; }

stop() {
  local f pid
  for f in slurmd slurmctld munged; do
    [ -f "$dir/$f.pid" ] || continue
    pid=$(cat "$dir/$f.pid" 2>/dev/null) || continue
    [ -n "$pid" ] && kill "$pid" 2>/dev/null
  done
  # Bounded wait for them to go, then no mercy.
  for _ in $(seq 50); do
    local alive=0
    for f in slurmd slurmctld munged; do
      pid=$(cat "$dir/$f.pid" 2>/dev/null) && [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null && alive=1
    done
    [ $alive = 0 ] && break
    sleep 0.1
  done
  for f in slurmd slurmctld munged; do
    pid=$(cat "$dir/$f.pid" 2>/dev/null) && [ -n "$pid" ] && kill -9 "$pid" 2>/dev/null
    rm -f "$dir/$f.pid"
  done
  return 0
}

free_port() {
  local p
  for _ in $(seq 50); do
    p=$((20000 + RANDOM % 20000))
    if ! (exec 3<>/dev/tcp/127.0.0.1/$p) 2>/dev/null; then echo $p; return 0; fi
  done
  return 1
}

start() {
  for b in munged mungekey slurmctld slurmd sbatch squeue scontrol; do
    command -v $b >/dev/null 2>&1 || [ -x /usr/sbin/$b ] || skip "$b not installed (apt-get install slurm-wlm munge)"
  done
  [ "$(id -u)" -eq 0 ] || skip "needs root (slurmd runs the tasks as their owner)"
  export PATH=$PATH:/usr/sbin
  mkdir -p "$dir"/{state,spool,log,munge} || skip "cannot create $dir"
  dir=$(cd "$dir" && pwd)
  chmod 700 "$dir/munge"
  mungekey --create --keyfile="$dir/munge/munge.key" --force 2>"$dir/log/mungekey.log" \
    || skip "mungekey failed: $(cat "$dir/log/mungekey.log")"
  chmod 600 "$dir/munge/munge.key"
  munged --force --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.sock" \
    --pid-file="$dir/munged.pid" --log-file="$dir/log/munged.log" \
    --seed-file="$dir/munge/munged.seed" 2>>"$dir/log/munged.log" \
    || skip "munged did not start: $(tail -3 "$dir/log/munged.log")"

  local host cpus mem ctld_port d_port
  host=$(hostname -s)
  cpus=$(nproc)
  mem=$(awk '/MemTotal/ {printf "%d", $2 / 1024 * 0.9}' /proc/meminfo)
  ctld_port=$(free_port) && d_port=$(free_port) || skip "no free port"
  cat >"$dir/slurm.conf" <<CONF
ClusterName=merlfit-local
SlurmctldHost=$host
SlurmctldPort=$ctld_port
SlurmdPort=$d_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$dir/munge/munge.sock
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool/%n
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
SlurmdParameters=config_overrides
ReturnToService=2
MpiDefault=none
SchedulerParameters=sched_interval=1
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
KillWait=5
MinJobAge=300
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
  export SLURM_CONF=$dir/slurm.conf
  slurmctld -f "$SLURM_CONF" -i 2>>"$dir/log/slurmctld.err" \
    || { stop; skip "slurmctld did not start: $(tail -3 "$dir/log/slurmctld.log" 2>/dev/null)"; }
  slurmd -f "$SLURM_CONF" 2>>"$dir/log/slurmd.err" \
    || { stop; skip "slurmd did not start: $(tail -3 "$dir/log/slurmd.log" 2>/dev/null)"; }
  # Bounded wait for the node to become usable.
  local state=""
  for _ in $(seq 100); do
    state=$(sinfo -h -N -o %t 2>/dev/null | head -1)
    case "$state" in idle|mix|alloc) echo "export SLURM_CONF=$SLURM_CONF"; return 0 ;; esac
    sleep 0.2
  done
  stop
  skip "the node did not come up (state '${state}'): $(tail -3 "$dir/log/slurmd.log" 2>/dev/null)"
}

case "$cmd" in
  start) start ;;
  stop) stop ;;
  *) echo "usage: $0 start|stop DIR" >&2; exit 1 ;;
esac
