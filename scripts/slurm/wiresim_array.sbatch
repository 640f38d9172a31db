#!/bin/bash
# One wiresim study as a Slurm job array over `--shard K/N`, plus an assembling job that
# starts when every shard has ended (docs/batch.md, "Slurm"). No MPI needed.
#
# Run it as a plain script on the login node; it submits itself twice:
#
#   scripts/slurm/wiresim_array.sbatch STUDY.toml OUT.h5 N [more `wiresim run` options]
#
#   1. an array of N tasks, task K running `wiresim run STUDY -o OUT.h5 --shard K/N --resume`
#      (its run files go into OUT.h5.d/, on a file system all nodes share);
#   2. a job depending on the whole array (afterany: a shard whose runs fail still lets it
#      start) running `wiresim run STUDY -o OUT.h5 --resume`, which runs whatever a killed
#      shard left undone and assembles OUT.h5.
#
# It prints the two job ids. Environment: WIRESIM (binary, default `wiresim` on PATH);
# WIRESIM_SBATCH_WAIT=1 makes the submission wait until the assembling job has ended
# (sbatch --wait; the test script uses it) and exit with its exit code; WIRESIM_SBATCH_ARGS,
# extra sbatch options for both jobs (e.g. "--partition=short --time=02:00:00").
#SBATCH --job-name=wiresim-shard
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --output=wiresim-shard-%A_%a.out
set -euo pipefail
if (($# < 3)); then
  echo "usage: wiresim_array.sbatch STUDY.toml OUT.h5 N [wiresim run options]" >&2
  exit 2
fi
study=$1 out=$2 n=$3
shift 3
wiresim=${WIRESIM:-wiresim}
threads=${SLURM_CPUS_PER_TASK:-1}

if [[ -n ${SLURM_ARRAY_TASK_ID:-} ]]; then  # one shard
  exec "$wiresim" run "$study" -o "$out" --shard "$SLURM_ARRAY_TASK_ID/$n" --resume -j "$threads" "$@"
fi
if [[ ${WIRESIM_ASSEMBLE:-0} == 1 ]]; then  # the assembling job
  exec "$wiresim" run "$study" -o "$out" --resume -j "$threads" "$@"
fi

# The submission (login node).
if ! [[ $n =~ ^[1-9][0-9]*$ ]]; then
  echo "wiresim_array.sbatch: N must be a positive integer, not '$n'" >&2
  exit 2
fi
read -r -a extra <<<"${WIRESIM_SBATCH_ARGS:-}"
self=$(readlink -f "$0")
array=$(sbatch --parsable "${extra[@]}" --array=0-$((n - 1)) --export=ALL,WIRESIM="$wiresim" \
  "$self" "$study" "$out" "$n" "$@")
array=${array%%;*}
wait_flag=()
[[ ${WIRESIM_SBATCH_WAIT:-0} == 1 ]] && wait_flag=(--wait)
echo "shards: job array $array (N = $n)"
set +e
sbatch --parsable "${extra[@]}" "${wait_flag[@]}" --dependency=afterany:"$array" \
  --job-name=wiresim-assemble --output=wiresim-assemble-%j.out \
  --export=ALL,WIRESIM="$wiresim",WIRESIM_ASSEMBLE=1 "$self" "$study" "$out" "$n" "$@" |
  sed 's/^/assembly: job /'
exit "${PIPESTATUS[0]}"
