#!/usr/bin/env bash
# Tests the Slurm job scripts on a one-node Slurm cluster started here, in a temporary
# directory, by this script: munged, slurmctld and slurmd (Debian's munge and slurm-wlm), with
# a generated slurm.conf for this host on private ports. Nothing under /etc is touched, and the
# three daemons are stopped (by their pids) when the script ends.
#
#   scripts/slurm/test_local_slurm.sh [WIRESIM_BINARY]
#
# 1. wiresim_array.sbatch: tests/data/six_runs.toml as a job array of 2 shards plus the assembling job;
#    the assembled file must equal the single-process file (scripts/compare_results.py).
# 2. wiresim_mpi.sbatch: the same study as one 2-task MPI job (srun --mpi=pmix, then mpirun
#    inside the allocation), when the binary was built with -DWIRESIM_MPI=ON; same comparison.
#
# Exit 0: passed; 1: failed; 77: SKIPPED (printed with the reason): the Slurm or munge
# packages are missing, the script is not root (slurmd must be), or the daemons cannot be
# started in this sandbox. CTest maps 77 to "skipped" (SKIP_RETURN_CODE), never to "passed".
set -uo pipefail

here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
wiresim=$(readlink -f "${1:-$root/build/wiresim}")
python=/usr/bin/python3

skip() {
  echo "SKIPPED: $*"
  exit 77
}
fail() {
  echo "FAILED: $*"
  exit 1
}

[[ -x $wiresim ]] || fail "no wiresim binary at $wiresim"
for c in munged mungekey slurmctld slurmd sbatch srun sinfo scontrol; do
  command -v "$c" >/dev/null 2>&1 || [[ -x /usr/sbin/$c ]] ||
    skip "'$c' is not installed (Debian packages munge and slurm-wlm)"
done
[[ $(id -u) -eq 0 ]] || skip "slurmd needs root to launch jobs; this script runs as $(id -un)"
$python -c "import h5py" 2>/dev/null || skip "$python has no h5py (python3-h5py) for the comparison"
export PATH=$PATH:/usr/sbin

tmp=$(mktemp -d /tmp/wiresim-slurm.XXXXXX)
pids=()
cleanup() {
  for f in "$tmp/state/slurmd.pid" "$tmp/state/slurmctld.pid" "$tmp/munge/munged.pid"; do
    [[ -s $f ]] && kill "$(cat "$f")" 2>/dev/null
  done
  sleep 1
  [[ ${WIRESIM_SLURM_KEEP:-0} == 1 ]] && echo "kept $tmp" || rm -rf "$tmp"
}
trap cleanup EXIT
mkdir -p "$tmp"/{munge,state,spool,log,work}
chmod 700 "$tmp/munge"
cd "$tmp" || exit 1

# --- munge -------------------------------------------------------------------------------------
mungekey -c -k "$tmp/munge/munge.key" >/dev/null 2>&1 ||
  dd if=/dev/urandom of="$tmp/munge/munge.key" bs=1024 count=1 status=none
chmod 600 "$tmp/munge/munge.key"
munged --force --key-file="$tmp/munge/munge.key" --socket="$tmp/munge/munge.sock" \
  --pid-file="$tmp/munge/munged.pid" --log-file="$tmp/log/munged.log" \
  --seed-file="$tmp/munge/seed" >/dev/null 2>&1 ||
  skip "munged did not start: $(tail -n 3 "$tmp/log/munged.log" 2>/dev/null)"
for _ in $(seq 50); do [[ -S $tmp/munge/munge.sock ]] && break; sleep 0.1; done
munge -S "$tmp/munge/munge.sock" -n | unmunge -S "$tmp/munge/munge.sock" >/dev/null 2>&1 ||
  skip "munge cannot encode and decode a credential here"

# --- slurm.conf for this host ------------------------------------------------------------------
host=$(hostname -s)
port=$((20000 + ($$ % 10000) * 2))
cat >"$tmp/slurm.conf" <<EOF
ClusterName=wiresim-test
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$tmp/munge/munge.sock
CredType=cred/munge
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmctldPidFile=$tmp/state/slurmctld.pid
SlurmdPidFile=$tmp/state/slurmd.pid
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldLogFile=$tmp/log/slurmctld.log
SlurmdLogFile=$tmp/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
ReturnToService=2
NodeName=$host NodeAddr=127.0.0.1 CPUs=$(nproc) State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP OverSubscribe=YES
EOF
export SLURM_CONF=$tmp/slurm.conf
slurmctld -f "$SLURM_CONF" -i >/dev/null 2>&1 ||
  skip "slurmctld did not start: $(tail -n 3 "$tmp/log/slurmctld.log" 2>/dev/null)"
slurmd -f "$SLURM_CONF" >/dev/null 2>&1 ||
  skip "slurmd did not start: $(tail -n 3 "$tmp/log/slurmd.log" 2>/dev/null)"
ready=0
for _ in $(seq 60); do
  [[ $(sinfo -h -o %T 2>/dev/null) == idle* ]] && { ready=1; break; }
  sleep 0.5
done
((ready)) || skip "the node did not become idle in 30 s: $(tail -n 3 "$tmp/log/slurmctld.log")"
echo "one-node Slurm up: $(sinfo -h -o '%P %D %T %N') (ports $port, $((port + 1)))"

# --- the study and its single-process reference -------------------------------------------------
# the distributed-execution tests' one study (also tests/test_shard.cpp's)
cp "$root/tests/data/six_runs.toml" "$tmp/work/study.toml" || fail "no tests/data/six_runs.toml"
cd "$tmp/work" || exit 1
"$wiresim" run study.toml -o ref.h5 -q -j 1 || fail "the single-process reference run failed"

# --- 1. the job array and its assembling job --------------------------------------------------
echo "== wiresim_array.sbatch: 2 shards + assembly"
WIRESIM=$wiresim WIRESIM_SBATCH_WAIT=1 "$root/scripts/slurm/wiresim_array.sbatch" study.toml \
  array.h5 2
rc=$?
for f in wiresim-shard-*.out wiresim-assemble-*.out; do
  [[ -f $f ]] && sed "s/^/  $f: /" "$f"
done
((rc == 0)) || fail "the assembling job exited $rc"
[[ -f array.h5 && ! -d array.h5.d ]] || fail "array.h5 was not assembled (or its work dir is left)"
$python "$root/scripts/compare_results.py" ref.h5 array.h5 || fail "the job array's file differs"

# --- 2. the MPI job ----------------------------------------------------------------------------
if ! ldd "$wiresim" | grep libmpi >/dev/null; then
  echo "== wiresim_mpi.sbatch NOT tested: $wiresim was built without -DWIRESIM_MPI=ON"
  echo "PASSED (job array only)"
  exit 0
fi
for launch in srun mpirun; do
  echo "== wiresim_mpi.sbatch: 2 ranks ($launch)"
  WIRESIM=$wiresim WIRESIM_LAUNCH=$launch sbatch --wait -n 2 --output="mpi-$launch-%j.out" \
    "$root/scripts/slurm/wiresim_mpi.sbatch" study.toml "mpi-$launch.h5" >/dev/null
  rc=$?
  sed "s/^/  mpi-$launch: /" mpi-"$launch"-*.out
  ((rc == 0)) || fail "the MPI job ($launch) exited $rc"
  $python "$root/scripts/compare_results.py" ref.h5 "mpi-$launch.h5" ||
    fail "the MPI job's file ($launch) differs"
done
echo "PASSED"
