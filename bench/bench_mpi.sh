#!/usr/bin/env bash
# MPI throughput and assembly cost (docs/batch.md, "MPI" and "Scaling on paper").
#
#   bench/bench_mpi.sh [WIRESIM] [STUDY]     (default build/wiresim, studies/gait_throughput.toml)
#
# Prints, for the study: wall time and runs/s at 1 rank x 1 thread, 2 ranks x 1 thread and
# 1 rank x 2 threads (MPI executor), and 2 threads and 1 thread without MPI; the parallel
# efficiency at 1 and 2 ranks against one process without MPI (rate0), and the scaling
# rate(2 ranks) / (2 rate(1 rank)); then the assembly alone (a --resume that finds every run
# file done) as seconds per 1000 runs, and the sizes of the run files and of the study file.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
wiresim=$(readlink -f "${1:-$root/build/wiresim}")
study=$(readlink -f "${2:-$root/studies/gait_throughput.toml}")
mpi=(mpirun --allow-run-as-root --oversubscribe)
tmp=$(mktemp -d /tmp/wiresim-bench-mpi.XXXXXX)
trap 'rm -rf "$tmp"' EXIT
runs=$("$wiresim" run "$study" --dry-run | grep -c '^run-')
now() { date +%s.%N; }
measure() {  # label, command...
  local label=$1
  shift
  rm -rf "$tmp/o.h5" "$tmp/o.h5.d"
  local t0 t1
  t0=$(now)
  "$@" -o "$tmp/o.h5" -q >/dev/null || [[ $? == 3 ]]
  t1=$(now)
  awk -v l="$label" -v a="$t0" -v b="$t1" -v n="$runs" \
    'BEGIN { printf "%-28s %6d %9.2f %9.2f\n", l, n, b - a, n / (b - a) }' | tee -a "$tmp/table"
}
echo "study $study: $runs runs; $(nproc) cores"
printf "%-28s %6s %9s %9s\n" "configuration" "runs" "wall[s]" "runs/s"
measure "mpi 1 rank x 1 thread" "${mpi[@]}" -np 1 "$wiresim" run "$study" -j 1
measure "mpi 2 ranks x 1 thread" "${mpi[@]}" -np 2 "$wiresim" run "$study" -j 1
measure "mpi 1 rank x 2 threads" "${mpi[@]}" -np 1 "$wiresim" run "$study" -j 2
measure "no mpi, 2 threads" "$wiresim" run "$study" -j 2
measure "no mpi, 1 thread" "$wiresim" run "$study" -j 1
# Efficiency against one process without MPI (rate0): at 1 rank it is the MPI executor's own
# overhead (scheduling through rank 0's queue, run files then assembly), at 2 ranks that and
# the scaling; the last line is the scaling alone (against 1 rank under MPI).
awk 'NR == 1 { r1 = $NF } NR == 2 { r2 = $NF } NR == 5 { r0 = $NF }
     END {
       printf "parallel efficiency at 1 rank:  %.1f %%  (rate1 / rate0)\n", 100 * r1 / r0
       printf "parallel efficiency at 2 ranks: %.1f %%  (rate2 / rate0 / 2)\n", 100 * r2 / r0 / 2
       printf "scaling 1 -> 2 ranks:           %.1f %%  (rate2 / rate1 / 2)\n", 100 * r2 / r1 / 2
     }' "$tmp/table"

# Assembly alone: every run file present (two shards), then a --resume that only assembles.
rm -rf "$tmp/o.h5" "$tmp/o.h5.d"
"$wiresim" run "$study" -o "$tmp/o.h5" --shard 0/2 -q -j 1 >/dev/null || [[ $? == 3 ]]
"$wiresim" run "$study" -o "$tmp/o.h5" --shard 1/2 --resume -q -j 1 >/dev/null || [[ $? == 3 ]]
run_bytes=$(du -cb "$tmp"/o.h5.d/run-*.h5 | tail -n 1 | cut -f 1)
t0=$(now)
"$wiresim" run "$study" -o "$tmp/o.h5" --resume -q >/dev/null || [[ $? == 3 ]]
t1=$(now)
study_bytes=$(stat -c %s "$tmp/o.h5")
awk -v a="$t0" -v b="$t1" -v n="$runs" -v rb="$run_bytes" -v sb="$study_bytes" 'BEGIN {
  printf "assembly of %d run files: %.2f s = %.2f s per 1000 runs\n", n, b - a, 1000 * (b - a) / n
  printf "run files: %.1f kB per run; study file: %.1f MB (%.1f kB per run)\n",
         rb / n / 1000, sb / 1e6, sb / n / 1000 }'
