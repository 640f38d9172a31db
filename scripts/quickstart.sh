#!/usr/bin/env bash
# README's first command: install what is missing, build wiresim, run the embedded default
# study (the paper's scenario under both controllers): prints the summary, writes HDF5.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j"$(nproc)" --target wiresim
build/wiresim check
# --force: rerunning the quickstart replaces its own results/paper.h5 (other outputs are
# protected: an existing file is refused without --force).
build/wiresim run -o results/paper.h5 --force "$@"
