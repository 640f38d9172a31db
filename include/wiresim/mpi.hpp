// MPI for studies over many processes (a build with -DWIRESIM_MPI=ON; docs/batch.md, "MPI").
// The header does not include <mpi.h>: only src/mpi.cpp sees MPI.
//
// Threads: MPI is initialised at MPI_THREAD_SERIALIZED. Every MPI call of a rank is made under
// one mutex or from one thread at a time; waits poll MPI_Test with short sleeps, so a waiting
// rank (or rank 0's scheduling thread) does not spin a core that a worker needs.
#pragma once

#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "wiresim/batch.hpp"
#include "wiresim/study.hpp"

namespace wiresim::mpi {

/// True when an MPI launcher started this process (mpirun/mpiexec: OMPI_COMM_WORLD_SIZE or
/// PMI_SIZE; srun --mpi=pmix: PMIX_RANK). Only then does the CLI initialise MPI.
bool launched_by_mpi();

/// MPI_Init_thread / MPI_Finalize, and the few collectives a study needs (all polling).
class Session {
 public:
  Session(int& argc, char**& argv);
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  int rank() const { return rank_; }
  int size() const { return size_; }
  void barrier() const;
  /// Rank `root`'s value on every rank.
  std::string broadcast(std::string value, int root = 0) const;
  std::vector<int> broadcast(std::vector<int> value, int root = 0) const;
  /// Ends every rank of the job (MPI_Abort), e.g. when one rank's writer fails.
  [[noreturn]] void abort(int code) const;
  /// Serialises this rank's MPI calls (MPI_THREAD_SERIALIZED).
  std::mutex& lock() const { return mutex_; }

 private:
  int rank_ = 0;
  int size_ = 1;
  mutable std::mutex mutex_;
};

/// Dynamic scheduling: rank 0 hands out the indices of `order` (most expensive first, see
/// schedule.hpp), one at a time, to whichever thread of whichever rank asks next. A request
/// also reports the run the thread just finished, so rank 0 alone knows the progress.
class WorkQueue {
 public:
  /// Called on rank 0 after each reported completion: (runs completed, of them failed).
  using Progress = std::function<void(int completed, int failed)>;

  /// Collective. `order` is used on rank 0 only. On rank 0 with more than one rank a thread
  /// serves the other ranks' requests until every rank has closed its queue.
  WorkQueue(const Session& session, std::vector<int> order, Progress progress = {});
  ~WorkQueue();
  WorkQueue(const WorkQueue&) = delete;
  WorkQueue& operator=(const WorkQueue&) = delete;

  /// Thread-safe. Reports `finished` (-1: nothing) and returns the next index, -1 when none is
  /// left; every index of `order` is returned exactly once over all ranks and threads.
  int next(int finished = -1, bool failed = false);
  /// After this rank's last next(): tells rank 0 (other ranks), or waits for every other rank
  /// and stops the serving thread (rank 0). Called by the destructor if not before.
  void close();

 private:
  int take(int finished, bool failed);  // rank 0, under mutex_
  void serve();                         // rank 0's serving thread

  const Session& session_;
  std::vector<int> order_;
  Progress progress_;
  std::mutex mutex_;
  std::size_t position_ = 0;
  int completed_ = 0, failed_ = 0;
  std::thread server_;
  bool closed_ = false;
};

/// run_study() over every rank of the session (`mpirun -np N wiresim run STUDY`, `srun`):
/// - rank 0 prepares the work directory (resume: reads the completed run files, removes
///   unreadable ones and every .part) and broadcasts the runs to do, most expensive first;
/// - every thread of every rank takes the next run from rank 0's WorkQueue as it becomes free,
///   simulates it and writes its run file into OUTPUT.d/ (one HDF5 writer at a time per rank);
/// - rank 0 prints the progress, and when every run is done assembles the study file from the
///   run files in run order, exactly as a single process resuming them would, and removes the
///   work directory.
/// A rank that dies ends the job (MPI aborts every rank); completed run files stay, and
/// `--resume` (under MPI or not) finishes the study. --shard does not combine with MPI.
/// Collective: every rank calls it and gets rank 0's totals (completed, failed, output).
BatchReport run_study_mpi(const Study& study, const BatchOptions& options, const Session& session);

}  // namespace wiresim::mpi
