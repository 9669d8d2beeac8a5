#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for CI (tools/slurm/ci_test.sh):
#
#   tools/slurm/ci_cluster.sh start   # install if needed, configure, start, wait for the node
#   tools/slurm/ci_cluster.sh stop    # stop the daemons this script started
#
# Needs root on Debian (or a Debian-like system) without systemd: installs Debian's
# slurm-wlm and munge with apt-get unless `sbatch` and `munged` are already there, creates
# a munge key when there is none, starts munged as the munge user (with /run/munge made
# for it), writes a minimal /etc/slurm/slurm.conf (one node of $(nproc) CPUs, partition
# `debug`, proctrack/linuxproc and task/none so no cgroups are needed, no accounting)
# and starts slurmctld and slurmd as root, daemonised. It waits (bounded) until `sinfo`
# shows the node idle, and prints the daemons' logs when it does not get there.
#
# It refuses to overwrite a slurm.conf it did not write, and starts with an empty job
# state. `stop` cancels the cluster's jobs, then ends only the daemons whose pids `start`
# recorded in $STATE/started (munged too, unless it was already running).
set -euo pipefail

STATE=${LINEMAP_SLURM_STATE:-/var/spool/linemap-slurm}
LOGS=$STATE/log
CONF=/etc/slurm/slurm.conf
MARK="# Written by linemap's tools/slurm/ci_cluster.sh"
WAIT_IDLE_S=${LINEMAP_SLURM_WAIT_S:-90}

say() { echo "ci_cluster: $*" >&2; }
die() { say "FAIL: $*"; exit 1; }

show_logs() {
  for f in "$LOGS"/slurmctld.log "$LOGS"/slurmd.log /var/log/munge/munged.log; do
    [ -f "$f" ] || continue
    echo "----- last lines of $f -----" >&2
    tail -n 40 "$f" >&2
  done
  sinfo -N -l >&2 2>&1 || true
}

install_packages() {
  if command -v sbatch >/dev/null && command -v munged >/dev/null &&
    command -v slurmctld >/dev/null && command -v slurmd >/dev/null; then
    return
  fi
  say "installing slurm-wlm and munge (apt-get)"
  export DEBIAN_FRONTEND=noninteractive
  timeout 600 apt-get update -q >"$STATE/apt.log" 2>&1 || { tail "$STATE/apt.log" >&2; die "apt-get update failed"; }
  timeout 900 apt-get install -y -q --no-install-recommends slurm-wlm munge >>"$STATE/apt.log" 2>&1 ||
    { tail -n 30 "$STATE/apt.log" >&2; die "apt-get install slurm-wlm munge failed"; }
}

start_munge() {
  if [ ! -s /etc/munge/munge.key ]; then
    say "creating a munge key"
    if command -v mungekey >/dev/null; then
      mungekey --create --keyfile=/etc/munge/munge.key
    else
      dd if=/dev/urandom of=/etc/munge/munge.key bs=1 count=1024 status=none
    fi
  fi
  chown munge:munge /etc/munge/munge.key
  chmod 0400 /etc/munge/munge.key
  install -d -o munge -g munge -m 0755 /run/munge
  install -d -o munge -g munge -m 0700 /var/lib/munge /var/log/munge
  if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    say "munged already running: using it"
    return
  fi
  runuser -u munge -- /usr/sbin/munged
  for _ in $(seq 50); do
    [ -s /run/munge/munged.pid ] && munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break
    sleep 0.2
  done
  munge -n | unmunge >/dev/null || { show_logs; die "munged does not answer"; }
  echo "munged $(cat /run/munge/munged.pid)" >>"$STATE/started"
}

write_conf() {
  if [ -f "$CONF" ] && ! grep -qF "$MARK" "$CONF"; then
    die "$CONF exists and was not written by this script: not overwriting it"
  fi
  local host cpus mem_mb
  host=$(hostname -s)
  cpus=$(nproc)
  # Below what slurmd measures (MemTotal), so the node is not drained for low memory.
  if command -v free >/dev/null; then
    mem_mb=$(free -m | awk '/^Mem:/ { print int($2 * 0.9) }')
  else
    mem_mb=$(awk '/^MemTotal:/ { print int($2 / 1024 * 0.9) }' /proc/meminfo)
  fi
  mkdir -p /etc/slurm "$STATE/ctld" "$STATE/d" "$LOGS"
  cat >"$CONF" <<EOF
$MARK: a one-node test cluster.
ClusterName=linemap-ci
SlurmctldHost=$host(127.0.0.1)
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
MpiDefault=none
SwitchType=switch/none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
ReturnToService=2
SlurmdTimeout=60
KillWait=5
MinJobAge=600
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/d
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
SlurmctldLogFile=$LOGS/slurmctld.log
SlurmdLogFile=$LOGS/slurmd.log
EOF
}

wait_idle() {
  local host state
  host=$(hostname -s)
  for _ in $(seq "$WAIT_IDLE_S"); do
    state=$(sinfo -h -N -n "$host" -o %T 2>/dev/null || true)
    case "$state" in
      idle*) say "node $host idle ($(nproc) CPUs)"; return ;;
      down* | drain*) scontrol update nodename="$host" state=resume 2>/dev/null || true ;;
    esac
    sleep 1
  done
  show_logs
  die "node $host not idle after ${WAIT_IDLE_S} s (state: ${state:-none})"
}

start() {
  [ "$(id -u)" = 0 ] || die "needs root"
  mkdir -p "$STATE"
  if [ -s "$STATE/started" ]; then
    say "daemons of an earlier start are recorded in $STATE/started: stopping them first"
    stop
  fi
  : >"$STATE/started"
  install_packages
  start_munge
  write_conf
  # A scratch cluster: no jobs of an earlier run come back.
  rm -rf "${STATE:?}/ctld" "${STATE:?}/d"
  mkdir -p "$STATE/ctld" "$STATE/d"
  /usr/sbin/slurmctld
  for _ in $(seq 50); do [ -s "$STATE/slurmctld.pid" ] && break; sleep 0.2; done
  [ -s "$STATE/slurmctld.pid" ] || { show_logs; die "slurmctld did not start"; }
  echo "slurmctld $(cat "$STATE/slurmctld.pid")" >>"$STATE/started"
  /usr/sbin/slurmd
  for _ in $(seq 50); do [ -s "$STATE/slurmd.pid" ] && break; sleep 0.2; done
  [ -s "$STATE/slurmd.pid" ] || { show_logs; die "slurmd did not start"; }
  echo "slurmd $(cat "$STATE/slurmd.pid")" >>"$STATE/started"
  wait_idle
}

stop() {
  [ -f "$STATE/started" ] || return 0
  # The cluster is this script's: its jobs go first, so no job script outlives slurmd.
  if grep -q '^slurmctld ' "$STATE/started"; then
    squeue -h -o %i 2>/dev/null | xargs -r scancel 2>/dev/null || true
    for _ in $(seq 40); do
      [ -z "$(squeue -h -o %i 2>/dev/null)" ] && break
      sleep 0.25
    done
  fi
  # Newest first: slurmd, slurmctld, then munged.
  tac "$STATE/started" | while read -r name pid; do
    [ -n "${pid:-}" ] || continue
    if kill -0 "$pid" 2>/dev/null && grep -q "$name" "/proc/$pid/comm" 2>/dev/null; then
      kill "$pid" 2>/dev/null || true
      for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
      if kill -0 "$pid" 2>/dev/null; then kill -9 "$pid" 2>/dev/null || true; fi
      say "stopped $name ($pid)"
    fi
  done
  rm -f "$STATE/started"
}

case "${1:-}" in
  start) start ;;
  stop) stop ;;
  *) echo "usage: $0 start|stop" >&2; exit 2 ;;
esac
