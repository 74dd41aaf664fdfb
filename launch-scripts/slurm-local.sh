#!/bin/sh
# A private single-node Slurm cluster on this machine, for trying
# `railcosim sweep --slurm` and for tests/slurm.rs: munge and the Slurm
# daemons of Debian's packages (slurmctld, slurmd, munge), every file, port
# and socket of their own under DIR, nothing of the system's touched.
#
#   launch-scripts/slurm-local.sh start DIR   # then: export SLURM_CONF=DIR/slurm.conf
#   launch-scripts/slurm-local.sh stop DIR
#
# Needs root (slurmd runs jobs as their users). Install the daemons with
#   apt-get install -y slurmctld slurmd slurm-client munge
set -eu

cmd=${1:?usage: slurm-local.sh start|stop DIR}
dir=${2:?usage: slurm-local.sh start|stop DIR}

# Stop the daemons and wait for them to be gone (KILL after 10 s).
stop() {
    for p in slurmd slurmctld munged; do
        [ -f "$dir/$p.pid" ] || continue
        pid=$(cat "$dir/$p.pid")
        kill "$pid" 2>/dev/null || true
        i=0
        while kill -0 "$pid" 2>/dev/null; do
            i=$((i + 1))
            if [ "$i" -gt 100 ]; then
                kill -9 "$pid" 2>/dev/null || true
                break
            fi
            sleep 0.1
        done
        rm -f "$dir/$p.pid"
    done
}

case "$cmd" in
stop)
    stop
    exit 0
    ;;
start) ;;
*)
    echo "slurm-local.sh: unknown command $cmd (start or stop)" >&2
    exit 2
    ;;
esac

for b in munged slurmctld slurmd sbatch; do
    command -v "$b" >/dev/null 2>&1 || PATH="$PATH:/usr/sbin"
    command -v "$b" >/dev/null 2>&1 || {
        echo "slurm-local.sh: $b is not installed (apt-get install -y slurmctld slurmd slurm-client munge)" >&2
        exit 2
    }
done

mkdir -p "$dir/state" "$dir/spool" "$dir/munge"
chmod 700 "$dir/munge"
dir=$(cd "$dir" && pwd)

# Two free ports on loopback for the controller and the node daemon.
ports=$(python3 -c 'import socket
s=[socket.socket() for _ in range(2)]
[x.bind(("127.0.0.1",0)) for x in s]
print(" ".join(str(x.getsockname()[1]) for x in s))')
set -- $ports
ctld_port=$1
slurmd_port=$2

# munge: a key of this cluster only, its own socket.
dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 2>/dev/null
chmod 400 "$dir/munge/munge.key"
munged --force --key-file="$dir/munge/munge.key" --socket="$dir/munge/socket" \
    --pid-file="$dir/munged.pid" --log-file="$dir/munged.log" --seed-file="$dir/munge/seed"

host=$(hostname -s)
cpus=$(nproc)
mem=$(awk '/MemTotal/ {print int($2 / 1024 / 2)}' /proc/meminfo)
cat >"$dir/slurm.conf" <<EOF
ClusterName=railcosim-local
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$dir/munge/socket
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
SlurmdTimeout=60
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$dir/slurm.conf"
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF"

# Ready when the node takes work (up to 60 s).
i=0
until sinfo -h -o '%T' 2>/dev/null | grep -Eq '^(idle|mixed|allocated)'; do
    i=$((i + 1))
    if [ "$i" -gt 120 ]; then
        echo "slurm-local.sh: the node did not come up within 60 s; logs in $dir" >&2
        sinfo >&2 || true
        tail -n 20 "$dir/slurmctld.log" "$dir/slurmd.log" >&2 || true
        stop
        exit 1
    fi
    sleep 0.5
done
echo "export SLURM_CONF=$SLURM_CONF"
