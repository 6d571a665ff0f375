#!/usr/bin/env bash
# A single-node SLURM cluster on this machine, to try profiles/slurm before a real cluster
# (docs/workflow.md, "Trying the SLURM profile on one machine"; used by .ci/run).
#
#   bash scripts/slurm-local.sh install   # Debian/Ubuntu: apt-get install slurm-wlm munge (root)
#   bash scripts/slurm-local.sh start     # write the config, start munged, slurmctld, slurmd
#   bash scripts/slurm-local.sh status    # daemons and node state; exit 0 when usable
#   bash scripts/slurm-local.sh stop      # cancel every job, stop the daemons
#
# Everything (munge key and socket, slurm.conf, spool and state directories, logs, pid files)
# lives under one state directory, SCATTERLIB_SLURM_STATE (default /tmp/scatterlib-slurm). The
# one thing outside it is a symbolic link from SLURM's default configuration path
# (/etc/slurm/slurm.conf; SCATTERLIB_SLURM_SYSCONF) to the state directory's slurm.conf, made
# by `start` and removed by `stop`, so that sinfo, sbatch, srun and every job find the cluster
# without SLURM_CONF (the SLURM executor's job step drops SLURM_CONF before its inner srun). An
# existing slurm.conf that is not that link is never touched: `start` refuses instead. The
# system's munge key is not used. The daemons run as the calling user (root in CI); nothing is
# left running after `stop`. Ports: SCATTERLIB_SLURM_PORT (slurmctld, default 6817) and the
# next one (slurmd).
set -euo pipefail

STATE=${SCATTERLIB_SLURM_STATE:-/tmp/scatterlib-slurm}
PORT=${SCATTERLIB_SLURM_PORT:-6817}
CONF=$STATE/etc/slurm.conf
SYSCONF=${SCATTERLIB_SLURM_SYSCONF:-/etc/slurm/slurm.conf}
SOCKET=$STATE/munge/munge.socket.2
PARTITION=local
NODE=localhost
DAEMONS=(slurmd slurmctld munged)   # stop order

say() { echo "slurm-local: $*" >&2; }
die() { echo "slurm-local: error: $*" >&2; exit 1; }

pid_of() {   # pid of a daemon of this state directory, if it runs
    local file=$STATE/run/$1.pid pid
    [ -s "$file" ] || return 1
    pid=$(cat "$file")
    kill -0 "$pid" 2>/dev/null || return 1
    echo "$pid"
}

have_slurm() {
    command -v munged >/dev/null && command -v slurmctld >/dev/null \
        && command -v slurmd >/dev/null && command -v sbatch >/dev/null
}

cmd_install() {
    if have_slurm; then
        say "slurm and munge already installed ($(slurmd -V))"
        return
    fi
    command -v apt-get >/dev/null || die "no apt-get: install SLURM (slurmctld, slurmd, client) and munge by hand"
    local sudo=()
    if [ "$(id -u)" -ne 0 ]; then
        command -v sudo >/dev/null || die "installing needs root (or sudo)"
        sudo=(sudo)
    fi
    say "installing slurm-wlm and munge with apt-get"
    local log=/tmp/slurm-local-apt.$$.log
    # In a container without an init system the packages start no service; where one runs,
    # they enable their system services (munge, slurmctld, slurmd), which this script never uses.
    if ! "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=300 \
            install -y -qq --no-install-recommends slurm-wlm munge >"$log" 2>&1; then
        "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=300 \
            update -qq >>"$log" 2>&1 || true
        "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=300 \
            install -y -qq --no-install-recommends slurm-wlm munge >>"$log" 2>&1 \
            || { tail -n 20 "$log" >&2; die "apt-get install slurm-wlm munge failed (log: $log)"; }
    fi
    rm -f "$log"
    have_slurm || die "slurm-wlm installed, but munged/slurmctld/slurmd/sbatch are not on PATH"
    say "installed $(slurmd -V)"
}

write_conf() {
    # The node as slurmd itself measures it (CPUs, sockets, cores, threads, memory in MB).
    local hw user host
    hw=$(slurmd -C | head -n 1 | sed 's/^NodeName=[^ ]* //')
    [ -n "$hw" ] || die "slurmd -C did not describe this machine"
    user=$(id -un)
    host=$(hostname -s)
    cat >"$CONF" <<EOF
# Written by scripts/slurm-local.sh: a single-node SLURM cluster on this machine.
ClusterName=scatterlib-local
# slurmctld checks that it runs on this host; everything talks over the loopback.
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
SlurmUser=$user
SlurmdUser=$user
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$SOCKET
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/spool
SlurmctldPidFile=$STATE/run/slurmctld.pid
SlurmdPidFile=$STATE/run/slurmd.pid
SlurmctldLogFile=$STATE/log/slurmctld.log
SlurmdLogFile=$STATE/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
MpiDefault=none
ReturnToService=2
# No cgroups (containers and CI runners often have none writable): processes are tracked
# through their parent chain, tasks are not bound to cores, memory is scheduled, not enforced.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
# No accounting database (slurmdbd): sacct then has nothing to read, so job states come from
# squeue, which shows a finished job for MinJobAge seconds (snakemake's SLURM executor needs
# at least three status-check intervals).
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MinJobAge=3600
SchedulerType=sched/backfill
# CPUs (hardware threads, where there are several per core) and memory are what jobs consume, so
# a job gets exactly its --cpus-per-task and jobs queue when the node is full.
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
NodeName=$NODE NodeAddr=127.0.0.1 $hw State=UNKNOWN
PartitionName=$PARTITION Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF
}

link_conf() {
    # SLURM's default configuration path -> this state directory's slurm.conf.
    if [ -L "$SYSCONF" ] && [ "$(readlink "$SYSCONF")" = "$CONF" ]; then
        return
    fi
    if [ -e "$SYSCONF" ] || [ -L "$SYSCONF" ]; then
        die "$SYSCONF exists and is not this script's link to $CONF; not touching a real SLURM configuration (remove it, or set SCATTERLIB_SLURM_SYSCONF to SLURM's configuration path if it differs)"
    fi
    mkdir -p "$(dirname "$SYSCONF")"
    ln -s "$CONF" "$SYSCONF"
}

node_state() {
    SLURM_CONF=$CONF sinfo --noheader --nodes "$NODE" --format %t 2>/dev/null | head -n 1
}

cmd_start() {
    have_slurm || die "SLURM is not installed (run: bash scripts/slurm-local.sh install)"
    if pid_of slurmctld >/dev/null && pid_of slurmd >/dev/null && pid_of munged >/dev/null; then
        say "already running (state in $STATE)"
        return
    fi
    cmd_stop >/dev/null 2>&1 || true   # half-started leftovers
    mkdir -p "$STATE"/{etc,munge,ctld,spool,run,log}
    # munged requires its socket directory to be reachable by every user (and not writable).
    chmod 755 "$STATE" "$STATE/munge"
    # munge: a key of this cluster's own (made at the first start), its own socket, log, pid and
    # seed files; the system's /etc/munge is not used.
    if [ ! -s "$STATE/etc/munge.key" ]; then
        (umask 077; head -c 1024 /dev/urandom >"$STATE/etc/munge.key")
    fi
    chmod 400 "$STATE/etc/munge.key"
    write_conf
    link_conf
    munged --key-file="$STATE/etc/munge.key" --socket="$SOCKET" \
        --pid-file="$STATE/run/munged.pid" --log-file="$STATE/log/munged.log" \
        --seed-file="$STATE/munge/munged.seed" \
        || die "munged did not start (log: $STATE/log/munged.log)"
    # -c: clear the saved state (jobs of an earlier start); -N: the node name of slurm.conf.
    slurmctld -c -f "$CONF" || die "slurmctld did not start (log: $STATE/log/slurmctld.log)"
    slurmd -N "$NODE" -f "$CONF" || die "slurmd did not start (log: $STATE/log/slurmd.log)"
    local state="" i
    for i in $(seq 1 60); do
        state=$(node_state)
        case $state in
            idle|mix|alloc) break ;;
        esac
        sleep 1
    done
    case $state in
        idle|mix|alloc) ;;
        *)
            tail -n 20 "$STATE/log/slurmctld.log" "$STATE/log/slurmd.log" >&2 || true
            die "node $NODE not idle after 60 s (state '${state:-none}'; logs in $STATE/log)"
            ;;
    esac
    say "running: node $NODE $state, partition $PARTITION ($(grep '^NodeName' "$CONF" | cut -d' ' -f3-))"
}

cmd_stop() {
    if pid_of slurmctld >/dev/null; then
        # Cancel every job first, so no job step outlives its slurmd.
        SLURM_CONF=$CONF scancel --quiet --full --user "$(id -un)" 2>/dev/null || true
        local i
        for i in $(seq 1 20); do
            [ -z "$(SLURM_CONF=$CONF squeue --noheader --states=RUNNING,COMPLETING,PENDING --format %i 2>/dev/null)" ] && break
            sleep 1
        done
    fi
    local d pid left=()
    for d in "${DAEMONS[@]}"; do
        pid=$(pid_of "$d") || continue
        kill -TERM "$pid" 2>/dev/null || true
        for _ in $(seq 1 50); do
            kill -0 "$pid" 2>/dev/null || break
            sleep 0.2
        done
        if kill -0 "$pid" 2>/dev/null; then
            kill -KILL "$pid" 2>/dev/null || true
            left+=("$d")
        fi
        rm -f "$STATE/run/$d.pid"
    done
    [ ${#left[@]} -eq 0 ] || say "killed ${left[*]} (did not stop within 10 s)"
    if [ -L "$SYSCONF" ] && [ "$(readlink "$SYSCONF")" = "$CONF" ]; then
        rm -f "$SYSCONF"
    fi
    say "stopped (state in $STATE)"
}

cmd_status() {
    local d pid ok=0
    for d in munged slurmctld slurmd; do
        if pid=$(pid_of "$d"); then
            echo "$d: running (pid $pid)"
        else
            echo "$d: not running"
            ok=1
        fi
    done
    [ $ok -eq 0 ] || return 1
    SLURM_CONF=$CONF sinfo --nodes "$NODE" || return 1
    case $(node_state) in
        idle|mix|alloc) return 0 ;;
        *) return 1 ;;
    esac
}

case ${1:-} in
    install) cmd_install ;;
    start) cmd_start ;;
    stop) cmd_stop ;;
    status) cmd_status ;;
    *)
        echo "usage: bash scripts/slurm-local.sh install|start|stop|status" >&2
        exit 2
        ;;
esac
