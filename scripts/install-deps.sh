#!/usr/bin/env bash
# Installs the Debian packages wiresim needs, only those that are missing.
# Safe to run repeatedly; a no-op when everything is present.
set -euo pipefail

packages=(
  cmake g++ make pkg-config ccache
  libsundials-dev      # CVODE / CVODES
  libeigen3-dev        # Eigen 3.4
  libceres-dev         # Ceres 2.1 (gain tuning)
  libhdf5-dev hdf5-tools
  libtomlplusplus-dev  # toml++
  libcli11-dev         # CLI11
  libgtest-dev libbenchmark-dev
  python3-h5py python3-numpy python3-matplotlib python3-pandas  # scripts/, docs examples (Debian's /usr/bin/python3)
  openmpi-bin libopenmpi-dev  # the MPI executor (-DWIRESIM_MPI=ON, on in CI; docs/batch.md)
  # A one-node Slurm for scripts/slurm/test_local_slurm.sh (large: without them the test
  # reports itself skipped, never passed). WIRESIM_NO_SLURM=1 leaves them out.
)
if [[ ${WIRESIM_NO_SLURM:-0} != 1 ]]; then
  packages+=(slurm-wlm munge)
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if ((${#missing[@]} > 0)); then
  echo "install-deps: installing ${missing[*]}" >&2
  sudo_cmd=()
  if [[ $(id -u) -ne 0 ]]; then sudo_cmd=(sudo); fi
  export DEBIAN_FRONTEND=noninteractive
  "${sudo_cmd[@]}" apt-get update -qq
  "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# SUNDIALS' dense LU source from Debian's source package, compiled with optimisation (Debian's
# build of the library has none): best effort, the same results either way.
bash "$(dirname "$0")/fetch-sundials-source.sh"
