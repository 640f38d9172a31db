// A study over MPI ranks (include/wiresim/mpi.hpp, docs/batch.md "MPI").
#include <omp.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>
#include <stdexcept>

#include "wiresim/batch.hpp"
#include "wiresim/mpi.hpp"
#include "wiresim/results_file.hpp"
#include "wiresim/schedule.hpp"
#include "wiresim/work_dir.hpp"

namespace wiresim::mpi {

namespace fs = std::filesystem;

namespace {

std::string run_file(const std::string& dir, const RunSpec& spec) {
  return dir + "/" + spec.id + ".h5";
}

}  // namespace

BatchReport run_study_mpi(const Study& study, const BatchOptions& opt, const Session& session) {
  const auto wall0 = std::chrono::steady_clock::now();
  if (opt.shard_count != 1)
    throw std::runtime_error(
        "--shard does not combine with MPI: the ranks share the study's runs dynamically");
  const bool root = session.rank() == 0;
  BatchReport rep;
  rep.total = static_cast<int>(study.runs.size());
  rep.work_dir = work_directory(opt.output);
  const Provenance prov = make_provenance(study, opt.command_line);

  // Rank 0 plans (plan_study: the work directory, what --resume reuses, every .part removed
  // before any rank runs) and orders the rest, most expensive first.
  std::string error;
  std::vector<int> order;
  int reused_failed = 0;
  std::shared_ptr<OutputLock> output_lock;  // rank 0 holds the output's lock to the end
  std::vector<int> finished{0};             // --resume on a finished study: nothing to do
  if (root) {
    try {
      const BatchPlan plan = plan_study(study, opt);
      output_lock = plan.lock;
      finished[0] = plan.finished ? 1 : 0;
      rep.reused = plan.reused;
      for (const auto& s : plan.summaries)
        if (s && s->status != RunStatus::ok) ++reused_failed;
      order = order_by_predicted_cost(study, plan.todo);
    } catch (const std::exception& e) {
      error = e.what();
    }
  }
  error = session.broadcast(error);
  if (!error.empty()) throw std::runtime_error(error);
  finished = session.broadcast(finished);
  if (finished[0] != 0) {  // as run_study: every rank reports the finished file, untouched
    rep.already_finished = true;
    rep.completed = rep.total;
    rep.reused = rep.total;
    rep.output = opt.output;
    rep.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
    return rep;
  }
  order = session.broadcast(order);

  // Progress: rank 0 alone, from the completions the requests report.
  const auto t_start = std::chrono::steady_clock::now();
  const int n_todo = static_cast<int>(order.size());
  WorkQueue::Progress progress;
  if (root && opt.progress)
    progress = [&](int completed, int failed) {
      BatchProgress p;
      p.done = completed + rep.reused;
      p.total = rep.total;
      p.reused = rep.reused;
      p.failed = failed + reused_failed;
      p.elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
      p.runs_per_second = completed / std::max(p.elapsed, 1e-9);
      p.seconds_left = (n_todo - completed) / std::max(p.runs_per_second, 1e-9);
      opt.progress(p);
    };

  // Every rank: take runs until none is left, write each run file as it completes.
  {
    WorkQueue queue(session, order, progress);
    std::mutex writer;  // HDF5 is not thread-safe: one run file at a time per rank
    std::ofstream manifest(rep.work_dir + "/manifest.txt", std::ios::app);
    const int threads = opt.threads > 0 ? opt.threads : omp_get_max_threads();
#pragma omp parallel num_threads(threads)
    {
      int i = queue.next();
      while (i >= 0) {
        const RunSpec& spec = study.runs[i];
        const RunResult r = execute_run(spec);
        try {
          std::lock_guard lock(writer);
          write_run_file(run_file(rep.work_dir, spec), spec, r, prov);
          manifest << spec.id << " " << to_string(r.summary.status) << "\n";
          manifest.flush();
        } catch (const std::exception& e) {
          // The other ranks wait for work from rank 0: end the job (resume finishes it).
          std::fprintf(stderr, "wiresim: error (rank %d): %s\n", session.rank(), e.what());
          session.abort(2);
        }
        i = queue.next(i, r.summary.status != RunStatus::ok);
      }
    }
    queue.close();
  }
  session.barrier();

  // Rank 0 assembles from the run files, in run order, as a single process resuming would.
  std::vector<int> totals(3, 0);  // completed, failed, assembled
  error.clear();
  if (root) {
    try {
      std::vector<std::optional<RunSummary>> summaries(study.runs.size());
      for (std::size_t i = 0; i < study.runs.size(); ++i) {
        const std::string f = run_file(rep.work_dir, study.runs[i]);
        if (fs::exists(f)) summaries[i] = read_run_summary(f);
      }
      for (auto& s : summaries)
        if (s) {
          ++totals[0];
          totals[1] += s->status != RunStatus::ok ? 1 : 0;
          rep.summaries.push_back(std::move(*s));
        }
      if (totals[0] == rep.total) {
        StudyFileAssembler assembler(opt.output, prov);
        for (const auto& spec : study.runs) assembler.add_run(run_file(rep.work_dir, spec));
        assembler.finish(study);
        remove_work_directory(rep.work_dir);
        totals[2] = 1;
      }
    } catch (const std::exception& e) {
      error = e.what();
    }
  }
  error = session.broadcast(error);
  if (!error.empty()) throw std::runtime_error(error);
  totals = session.broadcast(totals);
  rep.completed = totals[0];
  rep.failed = totals[1];
  rep.interrupted = totals[2] == 0;
  if (!rep.interrupted) rep.output = opt.output;
  rep.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return rep;
}

}  // namespace wiresim::mpi
