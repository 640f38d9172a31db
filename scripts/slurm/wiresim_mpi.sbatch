#!/bin/bash
# One wiresim study over every task of a Slurm allocation, with the MPI executor
# (a build configured with -DWIRESIM_MPI=ON; docs/batch.md, "Slurm").
#
#   sbatch [-N NODES --ntasks-per-node=T --cpus-per-task=C] scripts/slurm/wiresim_mpi.sbatch \
#          STUDY.toml OUT.h5 [more `wiresim run` options]
#
# Each task is one MPI rank; runs are handed out to ranks as they become free, every rank
# writes its run files into OUT.h5.d/ (which must be on a file system all nodes share) and
# rank 0 assembles OUT.h5. --resume is always passed: a first submission simply starts the
# study, and resubmitting the same command after a node failure or a time limit finishes it
# without repeating completed runs.
#
# Environment: WIRESIM (the binary, default `wiresim` on PATH); WIRESIM_LAUNCH=srun (default:
# direct launch through Slurm's PMIx plugin, `srun --mpi=pmix`) or mpirun (OpenMPI's mpirun
# inside the allocation). OMP_NUM_THREADS defaults to --cpus-per-task (1 thread per rank).
#SBATCH --job-name=wiresim-mpi
#SBATCH --ntasks=2
#SBATCH --cpus-per-task=1
#SBATCH --output=wiresim-mpi-%j.out
set -euo pipefail
if (($# < 2)); then
  echo "usage: sbatch wiresim_mpi.sbatch STUDY.toml OUT.h5 [wiresim run options]" >&2
  exit 2
fi
study=$1 out=$2
shift 2
wiresim=${WIRESIM:-wiresim}
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-${SLURM_CPUS_PER_TASK:-1}}
args=(run "$study" -o "$out" --resume --progress -j "$OMP_NUM_THREADS" "$@")
case ${WIRESIM_LAUNCH:-srun} in
  srun) exec srun --mpi=pmix "$wiresim" "${args[@]}" ;;
  mpirun)
    # OpenMPI refuses root without these (a container); harmless otherwise.
    export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
    exec mpirun "$wiresim" "${args[@]}" ;;
  *) echo "WIRESIM_LAUNCH must be srun or mpirun" >&2; exit 2 ;;
esac
