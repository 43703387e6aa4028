#!/usr/bin/env bash
# A single-node Slurm on this machine, from Debian's packages, for `emo-train sweep --slurm`'s
# test: munge, slurmctld and slurmd on localhost, one partition holding this node.
#
#   scripts/slurm-local.sh up      install (apt, when missing), configure, start; waits until
#                                  the node is idle
#   scripts/slurm-local.sh down    stop the daemons
#   scripts/slurm-local.sh status  sinfo
#
# Needs root (apt-get, the daemons' folders). The config lives in /etc/slurm/slurm.conf and is
# rewritten by `up`; nothing else on the machine is touched. Process tracking is linuxproc and
# there is no cgroup plugin, so it runs in containers without systemd.
set -euo pipefail

conf=/etc/slurm/slurm.conf
state=/var/spool/slurmctld
spool=/var/spool/slurmd

install() {
  if command -v sbatch >/dev/null && command -v slurmctld >/dev/null && command -v slurmd >/dev/null \
     && command -v munged >/dev/null; then
    return
  fi
  echo "slurm-local: installing slurmctld slurmd slurm-client munge (apt)"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends slurmctld slurmd slurm-client munge >/dev/null
}

# This machine's short name, as slurmd will call itself.
node_name() { hostname -s 2>/dev/null || cut -d. -f1 /proc/sys/kernel/hostname; }

configure() {
  local node cpus mem
  node=$(node_name)
  cpus=$(nproc)
  # slurmd refuses a node that claims more memory than it has: leave some headroom.
  mem=$(( $(awk '/MemTotal/ {print int($2 / 1024)}' /proc/meminfo) * 9 / 10 ))
  mkdir -p /etc/slurm "$state" "$spool" /var/log/slurm /run/munge /var/lib/munge /var/log/munge
  cat > "$conf" <<CONF
# Written by scripts/slurm-local.sh: a one-node cluster on localhost.
ClusterName=emo-local
SlurmctldHost=$node(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$state
SlurmdSpoolDir=$spool
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
MpiDefault=none
ReturnToService=2
SchedulerType=sched/backfill
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
MinJobAge=30
KillWait=5
NodeName=$node NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=local Nodes=$node Default=YES MaxTime=INFINITE State=UP
CONF
  if [ ! -s /etc/munge/munge.key ]; then
    dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key status=none
  fi
  chown -R munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge 2>/dev/null || true
  chmod 0400 /etc/munge/munge.key
}

down() {
  for d in slurmd slurmctld; do pkill -x "$d" 2>/dev/null || true; done
  pkill -x munged 2>/dev/null || true
  sleep 1
}

up() {
  install
  configure
  down
  if id munge >/dev/null 2>&1; then
    su -s /bin/sh munge -c "munged --force" || munged --force
  else
    munged --force
  fi
  slurmctld
  slurmd
  # Wait until the node takes jobs.
  for _ in $(seq 1 60); do
    if sinfo -h -o '%t' 2>/dev/null | grep -qE '^(idle|mix|alloc)'; then
      sinfo
      return 0
    fi
    scontrol update nodename="$(node_name)" state=resume >/dev/null 2>&1 || true
    sleep 1
  done
  echo "slurm-local: the node did not become idle; the logs:" >&2
  tail -n 20 /var/log/slurm/slurmctld.log /var/log/slurm/slurmd.log >&2 || true
  sinfo >&2 || true
  return 1
}

case "${1:-}" in
  up) up ;;
  down) down ;;
  status) sinfo ;;
  *) echo "usage: $0 up|down|status" >&2; exit 2 ;;
esac
