// Batch execution of a study: runs in parallel (OpenMP, dynamic schedule, one CVODE context
// per run), one writer thread for HDF5, crash-safe run files, resume, progress.
#pragma once

#include <atomic>
#include <functional>
#include <string>
#include <vector>

#include "wiresim/results.hpp"
#include "wiresim/study.hpp"

namespace wiresim {

struct BatchOptions {
  std::string output;     ///< the study file users open (e.g. results/paper.h5)
  int threads = 0;        ///< 0: OpenMP's default (all cores)
  bool resume = false;    ///< reuse completed run files in the work directory
  bool progress = false;  ///< progress lines on stderr
  std::string command_line;
  /// Shard k of n (0 <= k < n): run only the runs whose index % n == k, keep their run files
  /// in the work directory and assemble nothing. Gather every shard's OUTPUT.d/run-*.h5 into
  /// one OUTPUT.d (with its study.hash) and `--resume` assembles the study file.
  int shard_index = 0;
  int shard_count = 1;
  std::atomic<bool>* stop = nullptr;  ///< set (e.g. by SIGINT) to stop after the runs in flight
};

struct BatchReport {
  int total = 0;
  int completed = 0;  ///< finished (any status) and written, this time or before
  int reused = 0;     ///< completed before, taken from the work directory (--resume)
  int failed = 0;     ///< finished with a status other than ok
  bool interrupted = false;
  bool sharded = false;  ///< a shard: its runs are in the work directory, nothing assembled
  double wall_time = 0.0;
  std::string output;  ///< the assembled study file ("" if interrupted)
  std::string work_dir;
  std::vector<RunSummary> summaries;  ///< in run order (those completed)
};

/// The work directory kept beside the output while a study runs: OUTPUT.d/
std::string work_directory(const std::string& output);

/// Runs every run of the study not yet completed, writes each to the work directory as it
/// completes, then assembles the study file. A failed run is recorded with its reason; the
/// sweep goes on. Throws std::runtime_error for problems with the output location, or a
/// resume against a work directory of another study.
BatchReport run_study(const Study& study, const BatchOptions& options);

}  // namespace wiresim
