#!/usr/bin/env bash
# A one-node Slurm cluster in a scratch folder, for the sweep test (tests/test_sweep.cpp) and
# bench/sweep.sh: munged on its own socket (slurm.conf's AuthInfo; AccountingStoragePass names
# it for the connections to slurmdbd, which otherwise go to munge's default socket), MariaDB on
# its own port and socket with slurmdbd over it (so that sacct works), slurmctld and slurmd on
# their own ports, proctrack/linuxproc, no cgroups. Every daemon runs as root from Debian 12's packages (munge, slurm-wlm, slurmdbd,
# mariadb-server).
#
#   tests/slurm_cluster.sh start DIR PORT   start the daemons (ports PORT .. PORT+3); prints
#                                           the line `export SLURM_CONF=DIR/slurm.conf` and
#                                           exits 0 when the node is idle, else says why on
#                                           stderr, stops what it started and exits 1
#   tests/slurm_cluster.sh stop DIR         stop every daemon it started in DIR (by its pid file)
#
# Without MariaDB or slurmdbd the cluster starts without accounting (sacct then fails; the
# jobcomp file DIR/jobcomp.txt still lists every finished job).
set -uo pipefail

say() { echo "slurm_cluster: $*" >&2; }

stop() {
  local dir=$1
  # The reverse order of start; each daemon by the pid it wrote.
  for name in slurmd slurmctld slurmdbd mariadb munged; do
    local f="$dir/$name.pid"
    [ -f "$f" ] || continue
    local pid
    pid=$(cat "$f" 2>/dev/null)
    if [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null; then
      kill "$pid" 2>/dev/null
      for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
      kill -0 "$pid" 2>/dev/null && kill -9 "$pid" 2>/dev/null
    fi
    rm -f "$f"
  done
}

# Wait up to $2 tenths of a second (wall clock) for the command $1 to succeed.
wait_for() {
  local cmd=$1 deadline=$(( $(date +%s%N) / 100000000 + $2 ))
  while [ $(( $(date +%s%N) / 100000000 )) -lt $deadline ]; do
    timeout 5 sh -c "$cmd" >/dev/null 2>&1 && return 0
    sleep 0.1
  done
  return 1
}

start() {
  local dir=$1 port=$2
  mkdir -p "$dir"/{state,spool,log}
  dir=$(cd "$dir" && pwd)
  for exe in munged slurmctld slurmd sbatch; do
    command -v "$exe" >/dev/null || { say "$exe is not installed (apt-get install munge slurm-wlm)"; return 1; }
  done
  [ "$(id -u)" = 0 ] || { say "the daemons run as root here; this is uid $(id -u)"; return 1; }
  [ -r /etc/munge/munge.key ] || { say "no /etc/munge/munge.key (munge's package makes it)"; return 1; }

  munged --force --socket="$dir/munge.socket" --pid-file="$dir/munged.pid" \
    --log-file="$dir/log/munged.log" --seed-file="$dir/munge.seed" 2>"$dir/log/munged.err" ||
    { say "munged did not start: $(tail -1 "$dir/log/munged.err")"; return 1; }
  wait_for "munge -S '$dir/munge.socket' -n | unmunge -S '$dir/munge.socket'" 50 || { say "munge does not answer"; return 1; }

  local host cpus mem accounting=0
  host=$(hostname -s)
  cpus=$(nproc)
  mem=$(( $(free -m | awk '/^Mem:/ {print $2}') * 9 / 10 ))

  # MariaDB and slurmdbd, when installed: the accounting sacct reads.
  if command -v mariadbd >/dev/null && command -v mariadb-install-db >/dev/null &&
     command -v slurmdbd >/dev/null; then
    if [ -d "$dir/db/mysql" ] ||
       mariadb-install-db --no-defaults --datadir="$dir/db" --user=root \
         --auth-root-authentication-method=normal --skip-test-db >"$dir/log/mariadb-install.log" 2>&1; then
      (mariadbd --no-defaults --datadir="$dir/db" --socket="$dir/mariadb.socket" \
         --port=$((port + 3)) --bind-address=127.0.0.1 --user=root --pid-file="$dir/mariadb.pid" \
         --log-error="$dir/log/mariadb.log" --skip-name-resolve --innodb-buffer-pool-size=32M \
         </dev/null >/dev/null 2>&1 &)
      if wait_for "mariadb --no-defaults -S '$dir/mariadb.socket' -u root -e 'select 1'" 300; then
        mariadb --no-defaults -S "$dir/mariadb.socket" -u root -e \
          "CREATE USER IF NOT EXISTS 'slurm'@'127.0.0.1'; GRANT ALL ON *.* TO 'slurm'@'127.0.0.1';"
        cat > "$dir/slurmdbd.conf" <<EOF
AuthType=auth/munge
AuthInfo=socket=$dir/munge.socket
DbdHost=localhost
DbdAddr=127.0.0.1
DbdPort=$((port + 2))
SlurmUser=root
PidFile=$dir/slurmdbd.pid
LogFile=$dir/log/slurmdbd.log
StorageType=accounting_storage/mysql
StorageHost=127.0.0.1
StoragePort=$((port + 3))
StorageUser=slurm
StorageLoc=slurm_acct_db
EOF
        chmod 600 "$dir/slurmdbd.conf"
        accounting=1
      else
        say "MariaDB did not start (see $dir/log/mariadb.log): no accounting"
      fi
    else
      say "mariadb-install-db failed (see $dir/log/mariadb-install.log): no accounting"
    fi
  fi

  {
    echo "ClusterName=femotest"
    echo "SlurmctldHost=$host"
    echo "SlurmUser=root"
    echo "SlurmdUser=root"
    echo "AuthType=auth/munge"
    echo "AuthInfo=socket=$dir/munge.socket"
    echo "SlurmctldPort=$port"
    echo "SlurmdPort=$((port + 1))"
    echo "StateSaveLocation=$dir/state"
    echo "SlurmdSpoolDir=$dir/spool"
    echo "SlurmctldPidFile=$dir/slurmctld.pid"
    echo "SlurmdPidFile=$dir/slurmd.pid"
    echo "SlurmctldLogFile=$dir/log/slurmctld.log"
    echo "SlurmdLogFile=$dir/log/slurmd.log"
    echo "ProctrackType=proctrack/linuxproc"
    echo "TaskPlugin=task/none"
    echo "JobAcctGatherType=jobacct_gather/none"
    echo "JobCompType=jobcomp/filetxt"
    echo "JobCompLoc=$dir/jobcomp.txt"
    echo "SelectType=select/cons_tres"
    echo "SelectTypeParameters=CR_Core_Memory"
    echo "ReturnToService=2"
    echo "MinJobAge=600"
    echo "SchedulerParameters=sched_min_interval=100000"
    echo "MpiDefault=none"
    if [ $accounting = 1 ]; then
      echo "AccountingStorageType=accounting_storage/slurmdbd"
      echo "AccountingStorageHost=127.0.0.1"
      echo "AccountingStoragePort=$((port + 2))"
      echo "AccountingStoragePass=$dir/munge.socket"
    else
      echo "AccountingStorageType=accounting_storage/none"
    fi
    echo "NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN"
    echo "PartitionName=femo Nodes=$host Default=YES MaxTime=INFINITE State=UP"
  } > "$dir/slurm.conf"
  export SLURM_CONF="$dir/slurm.conf"

  if [ $accounting = 1 ]; then
    slurmdbd 2>"$dir/log/slurmdbd.err"
    if wait_for "sacctmgr -n list cluster" 200; then
      sacctmgr -i add cluster femotest >/dev/null 2>&1
    else
      say "slurmdbd does not answer (see $dir/log/slurmdbd.log)"
      return 1
    fi
  fi
  slurmctld -f "$dir/slurm.conf" 2>"$dir/log/slurmctld.err" ||
    { say "slurmctld did not start: $(tail -1 "$dir/log/slurmctld.err")"; return 1; }
  slurmd -f "$dir/slurm.conf" 2>"$dir/log/slurmd.err" ||
    { say "slurmd did not start: $(tail -1 "$dir/log/slurmd.err")"; return 1; }
  wait_for "sinfo -h -o %T | grep -qx idle" 300 ||
    { say "the node did not come up idle (see $dir/log/slurmctld.log, slurmd.log)"; return 1; }
  echo "export SLURM_CONF=$dir/slurm.conf"
  [ $accounting = 1 ] && echo "# accounting: slurmdbd" || echo "# accounting: none"
  return 0
}

case "${1:-}" in
  start)
    [ $# -eq 3 ] || { echo "usage: $0 start DIR PORT" >&2; exit 2; }
    if ! start "$2" "$3"; then stop "$2"; exit 1; fi ;;
  stop)
    [ $# -eq 2 ] || { echo "usage: $0 stop DIR" >&2; exit 2; }
    stop "$2" ;;
  *) echo "usage: $0 start DIR PORT | stop DIR" >&2; exit 2 ;;
esac
