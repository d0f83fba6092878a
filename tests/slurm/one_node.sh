#!/usr/bin/env bash
# A real one-node Slurm on 127.0.0.1 for the tests: munged with a generated
# key, slurmctld and slurmd from a generated slurm.conf, everything (state,
# spool, logs, sockets) below one folder.
#
#   tests/slurm/one_node.sh start DIR [PID]  prints the SLURM_CONF to export; exit 77
#       (skip) with the reason where Slurm cannot start. With PID, a watchdog
#       stops the daemons once that process is gone (a test killed by its
#       timeout leaves nothing running).
#   tests/slurm/one_node.sh stop DIR         stops what start started (always safe)
set -euo pipefail
cmd="${1:?start|stop}"
dir="${2:?folder}"
watch="${3:-}"
skip() { echo "slurm: skipped: $*" >&2; exit 77; }

stop() {
  for p in slurmd slurmctld munged; do
    if [ -f "$dir/$p.pid" ]; then
      pid=$(cat "$dir/$p.pid" 2>/dev/null || true)
      if [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null; then
        kill "$pid" 2>/dev/null || true
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        kill -9 "$pid" 2>/dev/null || true
      fi
      rm -f "$dir/$p.pid"
    fi
  done
}

if [ "$cmd" = stop ]; then stop; exit 0; fi
[ "$cmd" = start ] || { echo "usage: $0 start|stop DIR" >&2; exit 2; }
[ "$(id -u)" -eq 0 ] || skip "not root (slurmd needs root to start jobs as their user)"
for b in munged slurmctld slurmd sbatch squeue scancel sacct; do
  command -v "$b" >/dev/null 2>&1 || [ -x "/usr/sbin/$b" ] || skip "$b not installed (scripts/setup.sh slurm)"
done
PATH="$PATH:/usr/sbin"
mkdir -p "$dir"/{state,spool,munge}
chmod 700 "$dir/munge"
trap 'stop' ERR

# munge: a key of its own, its socket in the folder.
dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$dir/munge/munge.key"
munged --force --key-file="$dir/munge/munge.key" --socket="$dir/munge/socket" \
  --pid-file="$dir/munged.pid" --log-file="$dir/munged.log" --seed-file="$dir/munge/seed" \
  || skip "munged did not start ($(tail -1 "$dir/munged.log" 2>/dev/null))"

free_port() { /usr/bin/python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
cpus=$(nproc)
mem=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 512 ))
cat > "$dir/slurm.conf" <<CONF
ClusterName=jointkin
SlurmctldHost=$(hostname -s)(127.0.0.1)
SlurmctldPort=$(free_port)
SlurmdPort=$(free_port)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge/socket
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SwitchType=switch/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
ReturnToService=2
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
MinJobAge=600
SchedulerParameters=batch_sched_delay=0,sched_min_interval=0
NodeName=jknode NodeHostname=$(hostname -s) NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=jk Nodes=jknode Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$dir/slurm.conf"
slurmctld -f "$SLURM_CONF" || skip "slurmctld did not start ($(tail -1 "$dir/slurmctld.log" 2>/dev/null))"
slurmd -f "$SLURM_CONF" -N jknode || skip "slurmd did not start ($(tail -1 "$dir/slurmd.log" 2>/dev/null))"
for _ in $(seq 100); do
  if sinfo -h -N -o '%t' 2>/dev/null | grep -qE '^(idle|mix|alloc)'; then
    if [ -n "$watch" ]; then
      setsid bash -c 'while kill -0 "$1" 2>/dev/null && [ -f "$2/slurmctld.pid" ]; do sleep 1; done
                      "$3" stop "$2"' _ "$watch" "$dir" "$(realpath "$0")" \
        > /dev/null 2>&1 < /dev/null &
    fi
    echo "$SLURM_CONF"
    exit 0
  fi
  sleep 0.2
done
stop
skip "the node did not come up in 20 s ($(sinfo -h -N -o '%t %E' 2>&1 | head -1))"
