#!/usr/bin/env bash
# Regenerates the golden result files of tests/test_golden.cpp, BY HAND ONLY (never from a test):
#   bash tests/data/golden/regenerate.sh [path/to/wiresim]
# Every shipped study except the 1000-run gait_throughput, at full length (the sampled runs
# could be shortened to a 1 s horizon, but the loader requires horizon >= reference.duration,
# and the full studies take about 30 s of CPU in all). Each study runs from the source root with
# a relative path, as the test does, so that the recorded study_path is the same.
# Regenerate only for a deliberate change of results, and say why in the commit message.
set -euo pipefail
root="$(cd "$(dirname "$0")/../../.." && pwd)"
bin="${1:-$root/build/wiresim}"
cd "$root"
for s in paper paper_adaptive paper_robust gait_sweep verdict tune_base tune_check tune_validation; do
  rm -f "tests/data/golden/$s.h5"
  "$bin" run "studies/$s.toml" -o "tests/data/golden/$s.h5" -q -j 2
done
# The pinned copy (tests/data/golden/bdf/NAME.toml: studies/NAME.toml with solver.method = "bdf";
# GoldenFiles.SampledBdfPathUnchanged), run from the source root the same way.
for s in tune_check; do
  rm -f "tests/data/golden/bdf/$s.h5"
  "$bin" run "tests/data/golden/bdf/$s.toml" -o "tests/data/golden/bdf/$s.h5" -q -j 2
done
ls -l tests/data/golden/*.h5 tests/data/golden/bdf/*.h5
