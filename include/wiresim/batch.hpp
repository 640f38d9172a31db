// Batch execution of a study, in three parts (docs/architecture.md, "Studies, field table,
// executors"):
//   planning  (plan_study)   the work directory, what --resume reuses, this shard's runs;
//   execution (Executor)     simulates the planned runs and hands each result to a RunSink;
//                            OpenMPExecutor today (one CVODE context per run, dynamic schedule),
//                            an MPI executor later, against the same interface;
//   writing   (the RunSink run_study passes in)  one writer thread that alone touches HDF5:
//                            crash-safe run files, the study file assembled run by run.
// Progress goes to a callback; the library prints nothing.
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "wiresim/results.hpp"
#include "wiresim/study.hpp"

namespace wiresim {

/// How far a study has got, reported after each completed run.
struct BatchProgress {
  int done = 0;                  ///< runs completed, this time or before (reused)
  int total = 0;                 ///< runs in the study
  int reused = 0;                ///< taken from the work directory (--resume)
  int failed = 0;                ///< completed with a status other than ok
  double elapsed = 0.0;          ///< s since execution started
  double runs_per_second = 0.0;  ///< of the runs executed this time
  double seconds_left = 0.0;     ///< estimate for this shard's remaining runs
};

/// Called after each completed run, one call at a time (possibly from an executor's thread).
using ProgressCallback = std::function<void(const BatchProgress&)>;

struct BatchOptions {
  std::string output;         ///< the study file users open (e.g. results/paper.h5)
  int threads = 0;            ///< OpenMPExecutor threads; 0: OpenMP's default (all cores)
  bool resume = false;        ///< reuse completed run files in the work directory
  bool force = false;         ///< replace an existing output file (refused without it)
  ProgressCallback progress;  ///< null: no progress reports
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
  bool already_finished = false;  ///< --resume found the output complete: nothing was run
  bool sharded = false;  ///< a shard: its runs are in the work directory, nothing assembled
  double wall_time = 0.0;
  /// Where the writing went (s), to tell whether the writer kept up with the executors.
  struct WriterLoad {
    double busy = 0.0;        ///< writer thread: wall time spent writing runs (HDF5)
    double cpu = 0.0;         ///< writer thread: its CPU time over the whole study
    double sync_busy = 0.0;   ///< syncer thread: wall time in fdatasync, rename, directory sync
    int sync_batches = 0;     ///< commit_run_files calls (one per batch of run files)
    double queue_wait = 0.0;  ///< executors' threads blocked on the full queue, summed
    double assembly = 0.0;    ///< the study file's summary and commit after the last run
  } writer;
  std::string output;  ///< the assembled study file ("" if interrupted)
  std::string work_dir;
  std::vector<RunSummary> summaries;  ///< in run order (those completed)
};

/// The work directory kept beside the output while a study runs: OUTPUT.d/
std::string work_directory(const std::string& output);

/// The lock file beside the output: OUTPUT.lock. Whoever holds flock(LOCK_EX) on it owns
/// OUTPUT, OUTPUT.part and OUTPUT.d/ (a shard holds LOCK_SH: shards share a work directory).
std::string lock_file(const std::string& output);

/// The output location checked before anything is run or written (issue 10, defect 3):
/// not "", not a directory ("." or "/" or a name ending in '/'), a parent that is a directory
/// (created if missing). Throws std::runtime_error naming the path.
void check_output_location(const std::string& output);

/// Exclusive (or shared) ownership of an output: flock on lock_file(output), taken before any
/// other file is touched. Throws std::runtime_error (naming the lock file and the holder's pid)
/// when another process holds it. The exclusive holder removes the lock file on release.
class OutputLock {
 public:
  explicit OutputLock(const std::string& output, bool shared = false);
  ~OutputLock();
  OutputLock(const OutputLock&) = delete;
  OutputLock& operator=(const OutputLock&) = delete;

 private:
  std::string path_;
  int fd_ = -1;
  bool shared_ = false;
};

/// What a study still has to do: the result of planning.
struct BatchPlan {
  std::string work_dir;
  std::vector<int> todo;   ///< indices of the runs to execute (this shard's, not yet done)
  std::vector<char> done;  ///< per run: its run file exists and was read back
  std::vector<std::optional<RunSummary>> summaries;  ///< per run: read back (done) runs
  int reused = 0;
  bool sharded = false;
  /// --resume on a study whose output already exists, complete, for this same study text:
  /// nothing to do (todo is empty, nothing was touched but leftovers of a cleanup).
  bool finished = false;
  std::shared_ptr<OutputLock> lock;  ///< held until the plan (and the run) is done
};

/// Prepares the work directory (created, or checked to belong to this study on --resume),
/// reads back the completed runs and lists the runs to execute. Touches no HDF5 except reading
/// the run files already there. Throws std::runtime_error as run_study does.
BatchPlan plan_study(const Study& study, const BatchOptions& options);

/// Where an executor hands completed runs: the writer. accept() may be called from several
/// threads at once and may block (the queue to the writer is bounded).
class RunSink {
 public:
  virtual ~RunSink() = default;
  virtual void accept(int run_index, RunResult&& result) = 0;
  /// True once the executor should start no new run (stop requested, or the writer failed).
  virtual bool stopping() const = 0;
};

/// Executes runs of a study: calls execute_run (or equivalent) for each index and hands the
/// result to the sink. An executor must not touch HDF5 and must not let exceptions escape
/// from a run (execute_run turns them into invalid runs).
class Executor {
 public:
  virtual ~Executor() = default;
  virtual void execute(const Study& study, const std::vector<int>& runs, RunSink& sink) = 0;
};

/// The shared-memory executor: an OpenMP loop, dynamic schedule, one run per iteration.
class OpenMPExecutor final : public Executor {
 public:
  explicit OpenMPExecutor(int threads = 0) : threads_(threads) {}
  void execute(const Study& study, const std::vector<int>& runs, RunSink& sink) override;

 private:
  int threads_;
};

/// One run: simulate(spec.scenario), any exception recorded as an invalid run.
RunResult execute_run(const RunSpec& spec);

/// Plans, executes (OpenMPExecutor with options.threads) and writes the study: every run not
/// yet completed is written to the work directory as it completes, then the study file is
/// assembled. A failed run is recorded with its reason; the sweep goes on. Throws
/// std::runtime_error for problems with the output location, or a resume against a work
/// directory of another study.
BatchReport run_study(const Study& study, const BatchOptions& options);

/// The same with another executor (e.g. MPI).
BatchReport run_study(const Study& study, const BatchOptions& options, Executor& executor);

}  // namespace wiresim
