#!/usr/bin/env bash
# MPI studies against the single-process file (scripts/compare_results.py: bit for bit except
# wall time, creation time, command line):
#   test_mpi_study.sh same   WIRESIM MPIRUN STUDY  -- mpirun -np 2 gives the single-process file
#   test_mpi_study.sh resume WIRESIM MPIRUN STUDY  -- SIGKILL one rank mid-study: the job ends,
#       completed run files stay; --resume under MPI finishes the study without repeating them
#       and gives the same file.
set -uo pipefail
mode=$1 wiresim=$2 mpirun=$3 study=$4
root=$(cd "$(dirname "$0")/../.." && pwd)
compare=("/usr/bin/python3" "$root/scripts/compare_results.py")
mpi=("$mpirun" --allow-run-as-root --oversubscribe -np 2)
tmp=$(mktemp -d /tmp/wiresim-mpi.XXXXXX)
trap 'rm -rf "$tmp"' EXIT
fail() {
  echo "FAILED: $*"
  exit 1
}

"$wiresim" run "$study" -o "$tmp/ref.h5" -q -j 1 || [[ $? == 3 ]] || fail "reference run"
case $mode in
  same)
    "${mpi[@]}" "$wiresim" run "$study" -o "$tmp/mpi.h5" -q
    rc=$?
    ((rc == 0 || rc == 3)) || fail "mpirun exited $rc"
    "${compare[@]}" "$tmp/ref.h5" "$tmp/mpi.h5" || fail "the 2-rank file differs"
    ;;
  resume)
    "${mpi[@]}" "$wiresim" run "$study" -o "$tmp/mpi.h5" -q >"$tmp/first.log" 2>&1 &
    job=$!
    # Wait for a few completed run files, then kill one rank (a child of mpirun) outright.
    for _ in $(seq 600); do
      n=$(find "$tmp/mpi.h5.d" -name 'run-*.h5' 2>/dev/null | wc -l)
      ((n >= 3)) && break
      sleep 0.05
    done
    ((n >= 3)) || fail "no run files appeared"
    rank=$(pgrep -P "$job" -f "$wiresim" | tail -n 1)
    [[ -n $rank ]] || fail "no rank process found under mpirun (pid $job)"
    kill -9 "$rank"
    wait "$job"
    rc=$?
    ((rc != 0)) || fail "mpirun exited 0 although a rank was killed"
    [[ ! -f $tmp/mpi.h5 ]] || fail "a study file was assembled although a rank died"
    kept=$(find "$tmp/mpi.h5.d" -name 'run-*.h5' | wc -l)
    total=$("$wiresim" run "$study" --dry-run | grep -c '^run-')
    echo "killed rank $rank: mpirun exited $rc, $kept of $total run files kept"
    ((kept < total)) || fail "the kill came too late to test anything ($kept of $total done)"
    "${mpi[@]}" "$wiresim" run "$study" -o "$tmp/mpi.h5" --resume >"$tmp/resume.log" 2>&1
    rc=$?
    ((rc == 0 || rc == 3)) || { cat "$tmp/resume.log"; fail "the resume exited $rc"; }
    tail -n 1 "$tmp/resume.log"
    grep -q "($kept reused)" "$tmp/resume.log" || fail "the resume did not reuse the $kept kept runs"
    "${compare[@]}" "$tmp/ref.h5" "$tmp/mpi.h5" || fail "the resumed file differs"
    ;;
  *) fail "mode must be same or resume" ;;
esac
echo PASSED
