#!/usr/bin/env bash
# A real one-node SLURM cluster on this machine, for tests/test_slurm.py (and by hand).
#
#   bash .ci/install-slurm.sh [start]   install (if missing), configure and start munged,
#                                       slurmctld and slurmd; wait until the node is idle
#   bash .ci/install-slurm.sh install   only apt-get install the packages (if missing); then
#                                       tests/test_slurm.py starts and stops the daemons itself
#   bash .ci/install-slurm.sh stop      stop the daemons this script started (by their pid files)
#   bash .ci/install-slurm.sh status    print sinfo, or exit 1 when no controller answers
#
# Debian 12 packages munge, slurmctld, slurmd, slurm-client (SLURM 22.05). Controller and node on
# localhost (NodeName=localhost), no slurmdbd: job status comes from squeue, so finished jobs are
# kept in slurmctld's memory for MinJobAge seconds. ProctrackType=proctrack/linuxproc and
# TaskPlugin=task/none because containers and sandboxes rarely give slurmd a usable cgroup tree.
# Needs root. Idempotent: a healthy running cluster is left alone; packages and the munge key are
# only created when missing. /etc/slurm/slurm.conf is only (re)written when absent or when it
# carries this script's marker line, so a real cluster's configuration is never overwritten.
set -euo pipefail

ACTION=${1:-start}
CONF=/etc/slurm/slurm.conf
MARKER="# managed by motonav .ci/install-slurm.sh"
STATE=/var/lib/motonav-slurm # spool, state, logs and pid files of this cluster
MUNGE_PID=$STATE/munge/munged.pid
MIN_JOB_AGE=${MOTONAV_SLURM_MIN_JOB_AGE:-3600}
WAIT_S=${MOTONAV_SLURM_WAIT_S:-90}

log() { echo "install-slurm: $*" >&2; }
die() {
	log "ERROR: $*"
	exit 1
}

pid_alive() { [ -s "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

node_state() { timeout 10 sinfo -h -N -n localhost -o %t 2>/dev/null | head -1 | tr -d '*~#!%$@^-' || true; }

stop_one() { # name pidfile
	local name=$1 pf=$2 pid i
	if pid_alive "$pf"; then
		pid=$(cat "$pf")
		log "stopping $name (pid $pid)"
		kill "$pid" 2>/dev/null || true
		for i in $(seq 1 50); do
			kill -0 "$pid" 2>/dev/null || break
			sleep 0.2
		done
		if kill -0 "$pid" 2>/dev/null; then
			log "$name (pid $pid) still running after 10 s: SIGKILL"
			kill -9 "$pid" 2>/dev/null || true
		fi
	fi
	rm -f "$pf"
}

do_stop() {
	stop_one slurmd "$STATE/slurmd.pid"
	stop_one slurmctld "$STATE/slurmctld.pid"
	stop_one munged "$MUNGE_PID"
}

install_packages() {
	local missing=()
	command -v munged >/dev/null || missing+=(munge)
	command -v slurmctld >/dev/null || missing+=(slurmctld)
	command -v slurmd >/dev/null || missing+=(slurmd)
	command -v sbatch >/dev/null || missing+=(slurm-client)
	if [ ${#missing[@]} -gt 0 ]; then
		command -v apt-get >/dev/null || die "missing ${missing[*]} and no apt-get to install them"
		log "apt-get install ${missing[*]}"
		export DEBIAN_FRONTEND=noninteractive
		apt-get update -qq
		# The packages' postinst scripts try to start services; without systemd that is a no-op.
		apt-get install -y -qq --no-install-recommends munge slurmctld slurmd slurm-client >/dev/null
	fi
}

write_conf() {
	if [ -e "$CONF" ] && ! grep -qF "$MARKER" "$CONF"; then
		die "$CONF exists and was not written by this script; not touching a real cluster's config"
	fi
	local cpus mem
	cpus=$(nproc)
	# Leave the OS ~10 % (at least 512 MB) of the memory; SLURM schedules --mem against the rest.
	mem=$(awk '/^MemTotal:/ {m = int($2 / 1024); r = int(m * 0.9); if (m - r < 512) r = m - 512; print r}' /proc/meminfo)
	mkdir -p /etc/slurm
	local tmp
	tmp=$(mktemp)
	cat >"$tmp" <<EOF
$MARKER
# One-node test cluster: controller and compute node on localhost, no accounting database.
ClusterName=motonav
SlurmctldHost=localhost
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SwitchType=switch/none
ReturnToService=2
SlurmdParameters=config_overrides
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/d
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
SlurmctldLogFile=$STATE/slurmctld.log
SlurmdLogFile=$STATE/slurmd.log
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
DefMemPerCPU=1000
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
# Keep finished jobs visible to squeue/scontrol (the executor's status source without slurmdbd).
MinJobAge=$MIN_JOB_AGE
SlurmctldTimeout=30
SlurmdTimeout=60
# snakemake-executor-plugin-slurm runs `scontrol show config` when any Snakemake process starts
# (plugin discovery). With this cluster stopped, as for the rest of the test suite, scontrol
# waits MessageTimeout for the controller (10 s by default: 9 s more per snakemake call);
# with 3 s it gives up after 2 s, still ample for messages on localhost.
MessageTimeout=3
InactiveLimit=0
KillWait=10
Waittime=0
NodeName=localhost CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=main Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
	if ! cmp -s "$tmp" "$CONF"; then
		install -m 0644 "$tmp" "$CONF"
		log "wrote $CONF (CPUs=$cpus RealMemory=$mem MinJobAge=$MIN_JOB_AGE)"
	fi
	rm -f "$tmp"
}

start_munge() {
	if pid_alive "$MUNGE_PID" && munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
		return
	fi
	mkdir -p /etc/munge /var/lib/munge /var/log/munge /run/munge
	if [ ! -s /etc/munge/munge.key ]; then
		log "creating /etc/munge/munge.key"
		if command -v mungekey >/dev/null; then
			mungekey --create --keyfile=/etc/munge/munge.key
		else
			dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
		fi
	fi
	chown -R munge:munge /etc/munge /var/lib/munge /var/log/munge /run/munge
	chmod 0700 /etc/munge /var/lib/munge /var/log/munge
	chmod 0755 /run/munge
	chmod 0400 /etc/munge/munge.key
	log "starting munged"
	runuser -u munge -- /usr/sbin/munged --pid-file="$MUNGE_PID"
	local i
	for i in $(seq 1 50); do
		[ -s "$MUNGE_PID" ] && break
		sleep 0.1
	done
	munge -n | unmunge >/dev/null || die "munge does not work (see /var/log/munge/munged.log)"
}

wait_idle() {
	local i st=""
	for i in $(seq 1 "$WAIT_S"); do
		st=$(node_state)
		case "$st" in
		idle | mix | alloc) return 0 ;;
		down | drain | drng | fail | unk | "") ;;
		esac
		if [ "$st" = down ] || [ "$st" = drain ]; then
			scontrol update nodename=localhost state=resume >/dev/null 2>&1 || true
		fi
		sleep 1
	done
	log "node state after ${WAIT_S}s: '${st}'"
	tail -n 20 "$STATE/slurmctld.log" "$STATE/slurmd.log" >&2 || true
	return 1
}

do_start() {
	[ "$(id -u)" = 0 ] || die "needs root (it installs packages and starts daemons)"
	if pid_alive "$STATE/slurmctld.pid" && pid_alive "$STATE/slurmd.pid"; then
		case "$(node_state)" in
		idle | mix | alloc)
			log "cluster already up"
			timeout 10 sinfo
			return 0
			;;
		esac
	fi
	install_packages
	mkdir -p "$STATE/ctld" "$STATE/d" "$STATE/munge"
	chown munge:munge "$STATE/munge"
	write_conf
	start_munge
	if ! pid_alive "$STATE/slurmctld.pid"; then
		log "starting slurmctld"
		# -c: start from a clean state (no jobs from an earlier life of this test cluster).
		/usr/sbin/slurmctld -c
	fi
	if ! pid_alive "$STATE/slurmd.pid"; then
		log "starting slurmd"
		/usr/sbin/slurmd -N localhost
	fi
	if ! wait_idle; then
		die "the node did not become idle"
	fi
	timeout 10 sinfo
}

case "$ACTION" in
start) do_start ;;
install)
	[ "$(id -u)" = 0 ] || die "needs root (apt-get install)"
	install_packages
	;;
stop) do_stop ;;
status) timeout 10 sinfo ;;
*) die "usage: $0 [start|install|stop|status]" ;;
esac
