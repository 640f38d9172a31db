#include "wiresim/batch.hpp"

#include <omp.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <thread>

#include "wiresim/results_file.hpp"
#include "wiresim/simulation.hpp"
#include "wiresim/work_dir.hpp"

namespace wiresim {

namespace fs = std::filesystem;

std::string work_directory(const std::string& output) { return output + ".d"; }

namespace {

// Completed runs travel from the workers to the single HDF5 writer thread through this
// bounded queue (bounded: memory stays flat however many runs the study has).
class ResultQueue {
 public:
  explicit ResultQueue(std::size_t capacity) : capacity_(capacity) {}
  void push(std::pair<int, RunResult>&& item) {
    std::unique_lock lock(mutex_);
    not_full_.wait(lock, [&] { return items_.size() < capacity_; });
    items_.push_back(std::move(item));
    not_empty_.notify_one();
  }
  std::optional<std::pair<int, RunResult>> pop() {
    std::unique_lock lock(mutex_);
    not_empty_.wait(lock, [&] { return !items_.empty() || closed_; });
    if (items_.empty()) return std::nullopt;
    auto item = std::move(items_.front());
    items_.pop_front();
    not_full_.notify_one();
    return item;
  }
  void close() {
    std::lock_guard lock(mutex_);
    closed_ = true;
    not_empty_.notify_all();
  }

 private:
  std::size_t capacity_;
  std::mutex mutex_;
  std::condition_variable not_full_, not_empty_;
  std::deque<std::pair<int, RunResult>> items_;
  bool closed_ = false;
};

std::string run_file(const std::string& dir, const RunSpec& spec) {
  return dir + "/" + spec.id + ".h5";
}

std::string format_duration(double s) {
  char buf[32];
  if (s < 60)
    std::snprintf(buf, sizeof buf, "%.0fs", s);
  else if (s < 3600)
    std::snprintf(buf, sizeof buf, "%dm%02ds", static_cast<int>(s / 60), static_cast<int>(s) % 60);
  else
    std::snprintf(buf, sizeof buf, "%dh%02dm", static_cast<int>(s / 3600),
                  static_cast<int>(s / 60) % 60);
  return buf;
}

}  // namespace

BatchReport run_study(const Study& study, const BatchOptions& opt) {
  const auto wall0 = std::chrono::steady_clock::now();
  if (opt.shard_count < 1 || opt.shard_index < 0 || opt.shard_index >= opt.shard_count)
    throw std::runtime_error("shard " + std::to_string(opt.shard_index) + "/" +
                             std::to_string(opt.shard_count) + " is not a shard (0 <= K < N)");
  BatchReport rep;
  rep.total = static_cast<int>(study.runs.size());
  rep.work_dir = work_directory(opt.output);
  const Provenance prov = make_provenance(study, opt.command_line);

  // The work directory: created, or (resume) checked to belong to the same study text.
  const fs::path out_parent = fs::path(opt.output).parent_path();
  if (!out_parent.empty()) fs::create_directories(out_parent);
  // Created, or (resume) checked to belong to the same study text; safe when several shards
  // or ranks do it at once (work_dir.hpp).
  prepare_work_directory(rep.work_dir, study.text, prov.study_hash, opt.resume);

  // What is already done (a run file exists only once it was closed and renamed).
  std::vector<char> done(study.runs.size(), 0);
  std::vector<std::optional<RunSummary>> summaries(study.runs.size());
  // A shard looks only at its own runs: another shard may be writing into the same work
  // directory (its .part files are not ours to remove).
  auto mine = [&](std::size_t i) {
    return static_cast<int>(i) % opt.shard_count == opt.shard_index;
  };
  for (std::size_t i = 0; i < study.runs.size(); ++i) {
    if (!mine(i)) continue;
    const std::string f = run_file(rep.work_dir, study.runs[i]);
    if (opt.resume && fs::exists(f)) {
      try {
        summaries[i] = read_run_summary(f);
        done[i] = 1;
        ++rep.reused;
      } catch (const std::exception&) {
        fs::remove(f);  // unreadable: run it again
      }
    }
    fs::remove(f + ".part");  // a writer killed mid-file
  }
  rep.sharded = opt.shard_count > 1;
  std::vector<int> todo;
  for (std::size_t i = 0; i < study.runs.size(); ++i)
    if (!done[i] && mine(i)) todo.push_back(static_cast<int>(i));

  ResultQueue queue(8);
  std::atomic<int> finished{0}, failures{0};
  for (const auto& s : summaries)
    if (s && s->status != RunStatus::ok) ++failures;
  std::string writer_error;                // written by the writer thread, read after join
  std::atomic<bool> writer_failed{false};  // the workers stop taking runs once it is set
  const bool tty = isatty(STDERR_FILENO);

  // The one thread that touches HDF5. Besides each run file it builds the study file run by
  // run (OUTPUT.part), so that nothing serial is left to do when the last run completes.
  std::unique_ptr<StudyFileAssembler> assembler;
  std::thread writer([&] {
    std::ofstream manifest(rep.work_dir + "/manifest.txt", std::ios::app);
    try {
      if (!rep.sharded) {
        assembler = std::make_unique<StudyFileAssembler>(opt.output, prov);
        for (std::size_t i = 0; i < study.runs.size(); ++i)
          if (done[i]) assembler->add_run(run_file(rep.work_dir, study.runs[i]));
      }
    } catch (const std::exception& e) {
      writer_error = e.what();
      writer_failed.store(true);
    }
    while (auto item = queue.pop()) {
      const int i = item->first;
      const RunSpec& spec = study.runs[i];
      if (writer_failed.load()) continue;
      try {
        write_run_file(run_file(rep.work_dir, spec), spec, item->second, prov);
        if (assembler) assembler->add_run(run_file(rep.work_dir, spec));
        manifest << spec.id << " " << to_string(item->second.summary.status) << "\n";
        manifest.flush();
        summaries[i] = std::move(item->second.summary);
        done[i] = 1;
      } catch (const std::exception& e) {
        if (writer_error.empty()) writer_error = e.what();
        writer_failed.store(true);
      }
    }
    if (!manifest && writer_error.empty()) {
      writer_error = "cannot write " + rep.work_dir + "/manifest.txt";
      writer_failed.store(true);
    }
  });

  const int threads = opt.threads > 0 ? opt.threads : omp_get_max_threads();
  const auto t_start = std::chrono::steady_clock::now();
  std::mutex progress_mutex;
  const int n_todo = static_cast<int>(todo.size());
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
  for (int k = 0; k < n_todo; ++k) {
    if ((opt.stop && opt.stop->load()) || writer_failed.load()) continue;
    const RunSpec& spec = study.runs[todo[k]];
    RunResult r;
    try {
      // A Monte Carlo draw the loader refused: recorded with its reason, never redrawn.
      if (!spec.invalid.empty()) throw std::invalid_argument(spec.invalid);
      RunOptions ro;
      ro.id = spec.id;
      r = simulate(spec.scenario, ro);
    } catch (const std::exception& e) {
      r = RunResult{};
      r.summary.id = spec.id;
      r.summary.status = RunStatus::invalid;
      r.summary.message = e.what();
    } catch (...) {  // nothing may leave the OpenMP region
      r = RunResult{};
      r.summary.id = spec.id;
      r.summary.status = RunStatus::invalid;
      r.summary.message = "unknown exception";
    }
    if (r.summary.status != RunStatus::ok) ++failures;
    queue.push({todo[k], std::move(r)});
    const int f = ++finished;
    if (opt.progress) {
      const double el =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
      const double rate = f / std::max(el, 1e-9);
      const double left = (n_todo - f) / std::max(rate, 1e-9);
      std::lock_guard lock(progress_mutex);
      std::fprintf(stderr,
                   "%s[wiresim] %d/%d runs done (%d reused), %d failed, %.1f runs/s, %s left%s",
                   tty ? "\r" : "", f + rep.reused, rep.total, rep.reused, failures.load(), rate,
                   format_duration(left).c_str(), tty ? "   " : "\n");
    }
  }
  if (opt.progress && tty) std::fprintf(stderr, "\n");
  queue.close();
  writer.join();
  if (!writer_error.empty()) throw std::runtime_error(writer_error);

  for (std::size_t i = 0; i < study.runs.size(); ++i)
    if (summaries[i]) {
      rep.summaries.push_back(*summaries[i]);
      ++rep.completed;
    }
  rep.failed = failures.load();
  if (rep.sharded) {
    int mine = 0, mine_done = 0;
    for (std::size_t i = 0; i < study.runs.size(); ++i)
      if (static_cast<int>(i) % opt.shard_count == opt.shard_index) {
        ++mine;
        mine_done += summaries[i] ? 1 : 0;
      }
    rep.interrupted = mine_done < mine;
  } else {
    rep.interrupted = rep.completed < rep.total;
  }
  if (!rep.interrupted && !rep.sharded) {
    assembler->finish(study);
    fs::remove_all(rep.work_dir);
    rep.output = opt.output;
  }
  assembler.reset();  // unfinished (interrupted, failed): its .part is removed
  rep.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return rep;
}

}  // namespace wiresim
