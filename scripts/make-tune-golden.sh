#!/bin/sh
# Regenerates tests/data/tune/tune_golden.h5 (the tuner's golden file; Tuner.GoldenTwoIterations*).
# By hand only: the committed file was written by main's tuner before the tuner moved onto the
# field table, and the test checks that the current tuner reproduces it.
# Usage: scripts/make-tune-golden.sh [BUILD_DIR]
set -eu
root=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-"$root/build"}
cd "$root/tests/data/tune"
"$build/wiresim" tune tune.toml -j 1 -o tune_golden.h5
rm -f golden_gains.toml
