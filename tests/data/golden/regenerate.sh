#!/usr/bin/env bash
# Regenerates the golden result files of tests/test_golden.cpp, BY HAND ONLY (never from a test):
#   bash tests/data/golden/regenerate.sh [path/to/wiresim]
# The ideal-plant studies (every shipped one except the 1000-run gait_throughput) and, on the
# elastic plant, rig and paper_elastic (the other rig studies are long sweeps), at full length (the sampled runs
# could be shortened to a 1 s horizon, but the loader requires horizon >= reference.duration,
# and the full studies take about 30 s of CPU in all). Each study runs from the source root with
# a relative path, as the test does, so that the recorded study_path is the same.
# Regenerate only for a deliberate change of results, and say why in the commit message.
set -euo pipefail
root="$(cd "$(dirname "$0")/../../.." && pwd)"
bin="${1:-$root/build/wiresim}"
cd "$root"
for s in paper paper_adaptive paper_robust gait_sweep verdict tune_base tune_check tune_validation \
  rig paper_elastic; do
  rm -f "tests/data/golden/$s.h5"
  rc=0
  "$bin" run "studies/$s.toml" -o "tests/data/golden/$s.h5" -q -j 2 || rc=$?
  # exit 3: some runs failed and are recorded (paper_elastic's runs end as they should)
  if [ "$rc" -ne 0 ] && { [ "$rc" -ne 3 ] || [ "$s" != paper_elastic ]; }; then exit "$rc"; fi
done
# The pinned copy (tests/data/golden/bdf/NAME.toml: studies/NAME.toml with solver.method = "bdf";
# GoldenFiles.SampledBdfPathUnchanged), run from the source root the same way.
for s in tune_check; do
  rm -f "tests/data/golden/bdf/$s.h5"
  "$bin" run "tests/data/golden/bdf/$s.toml" -o "tests/data/golden/bdf/$s.h5" -q -j 2
done
ls -l tests/data/golden/*.h5 tests/data/golden/bdf/*.h5
