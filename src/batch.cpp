#include "wiresim/batch.hpp"

#include <omp.h>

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

}  // namespace

BatchPlan plan_study(const Study& study, const BatchOptions& opt) {
  if (opt.shard_count < 1 || opt.shard_index < 0 || opt.shard_index >= opt.shard_count)
    throw std::runtime_error("shard " + std::to_string(opt.shard_index) + "/" +
                             std::to_string(opt.shard_count) + " is not a shard (0 <= K < N)");
  BatchPlan plan;
  plan.work_dir = work_directory(opt.output);
  const std::string hash = make_provenance(study, opt.command_line).study_hash;

  const fs::path out_parent = fs::path(opt.output).parent_path();
  if (!out_parent.empty()) fs::create_directories(out_parent);
  // Created, or (resume) checked to belong to the same study text; safe when several shards
  // or ranks do it at once (work_dir.hpp).
  prepare_work_directory(plan.work_dir, study.text, hash, opt.resume);

  // What is already done (a run file exists only once it was closed and renamed).
  plan.done.assign(study.runs.size(), 0);
  plan.summaries.assign(study.runs.size(), std::nullopt);
  // A shard looks only at its own runs: another shard may be writing into the same work
  // directory (its .part files are not ours to remove).
  auto mine = [&](std::size_t i) {
    return static_cast<int>(i) % opt.shard_count == opt.shard_index;
  };
  for (std::size_t i = 0; i < study.runs.size(); ++i) {
    if (!mine(i)) continue;
    const std::string f = run_file(plan.work_dir, study.runs[i]);
    if (opt.resume && fs::exists(f)) {
      try {
        plan.summaries[i] = read_run_summary(f);
        plan.done[i] = 1;
        ++plan.reused;
      } catch (const std::exception&) {
        fs::remove(f);  // unreadable: run it again
      }
    }
    fs::remove(f + ".part");  // a writer killed mid-file
  }
  plan.sharded = opt.shard_count > 1;
  for (std::size_t i = 0; i < study.runs.size(); ++i)
    if (!plan.done[i] && mine(i)) plan.todo.push_back(static_cast<int>(i));
  return plan;
}

RunResult execute_run(const RunSpec& spec) {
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
  } catch (...) {  // nothing may leave an executor's thread
    r = RunResult{};
    r.summary.id = spec.id;
    r.summary.status = RunStatus::invalid;
    r.summary.message = "unknown exception";
  }
  return r;
}

void OpenMPExecutor::execute(const Study& study, const std::vector<int>& runs, RunSink& sink) {
  const int threads = threads_ > 0 ? threads_ : omp_get_max_threads();
  const int n = static_cast<int>(runs.size());
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
  for (int k = 0; k < n; ++k) {
    if (sink.stopping()) continue;
    sink.accept(runs[k], execute_run(study.runs[runs[k]]));
  }
}

namespace {

// The writer: the one thread that touches HDF5. Besides each run file it builds the study
// file run by run (OUTPUT.part), so that nothing serial is left when the last run completes.
// Executors hand it runs through accept() (a bounded queue: memory stays flat).
class StudyWriter final : public RunSink {
 public:
  StudyWriter(const Study& study, const BatchOptions& opt, BatchPlan& plan, const Provenance& prov)
      : study_(study), opt_(opt), plan_(plan), prov_(prov), queue_(8) {
    for (const auto& s : plan_.summaries)
      if (s && s->status != RunStatus::ok) ++failures_;
    thread_ = std::thread([this] { write_loop(); });
    t_start_ = std::chrono::steady_clock::now();
  }
  ~StudyWriter() override {
    if (thread_.joinable()) {  // only when unwinding: finish() was not reached
      queue_.close();
      thread_.join();
    }
  }

  void accept(int i, RunResult&& r) override {
    if (r.summary.status != RunStatus::ok) ++failures_;
    queue_.push({i, std::move(r)});
    const int f = ++finished_;
    if (opt_.progress) {
      const double el =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start_).count();
      BatchProgress p;
      p.done = f + plan_.reused;
      p.total = static_cast<int>(study_.runs.size());
      p.reused = plan_.reused;
      p.failed = failures_.load();
      p.elapsed = el;
      p.runs_per_second = f / std::max(el, 1e-9);
      p.seconds_left =
          (static_cast<int>(plan_.todo.size()) - f) / std::max(p.runs_per_second, 1e-9);
      std::lock_guard lock(progress_mutex_);
      opt_.progress(p);
    }
  }

  bool stopping() const override { return (opt_.stop && opt_.stop->load()) || failed_.load(); }

  /// Drains the queue and joins the thread; throws the first writing error.
  void finish() {
    queue_.close();
    thread_.join();
    if (!error_.empty()) throw std::runtime_error(error_);
  }

  int failures() const { return failures_.load(); }
  std::unique_ptr<StudyFileAssembler>& assembler() { return assembler_; }

 private:
  void write_loop() {
    std::ofstream manifest(plan_.work_dir + "/manifest.txt", std::ios::app);
    try {
      if (!plan_.sharded) {
        assembler_ = std::make_unique<StudyFileAssembler>(opt_.output, prov_);
        for (std::size_t i = 0; i < study_.runs.size(); ++i)
          if (plan_.done[i]) assembler_->add_run(run_file(plan_.work_dir, study_.runs[i]));
      }
    } catch (const std::exception& e) {
      error_ = e.what();
      failed_.store(true);
    }
    while (auto item = queue_.pop()) {
      const int i = item->first;
      const RunSpec& spec = study_.runs[i];
      if (failed_.load()) continue;
      try {
        write_run_file(run_file(plan_.work_dir, spec), spec, item->second, prov_);
        if (assembler_) assembler_->add_run(run_file(plan_.work_dir, spec));
        manifest << spec.id << " " << to_string(item->second.summary.status) << "\n";
        manifest.flush();
        plan_.summaries[i] = std::move(item->second.summary);
        plan_.done[i] = 1;
      } catch (const std::exception& e) {
        if (error_.empty()) error_ = e.what();
        failed_.store(true);
      }
    }
    if (!manifest && error_.empty()) {
      error_ = "cannot write " + plan_.work_dir + "/manifest.txt";
      failed_.store(true);
    }
  }

  const Study& study_;
  const BatchOptions& opt_;
  BatchPlan& plan_;
  const Provenance& prov_;
  ResultQueue queue_;
  std::thread thread_;
  std::unique_ptr<StudyFileAssembler> assembler_;
  std::string error_;                // written by the writer thread, read after join
  std::atomic<bool> failed_{false};  // executors stop taking runs once it is set
  std::atomic<int> finished_{0}, failures_{0};
  std::mutex progress_mutex_;
  std::chrono::steady_clock::time_point t_start_;
};

}  // namespace

BatchReport run_study(const Study& study, const BatchOptions& opt) {
  OpenMPExecutor executor(opt.threads);
  return run_study(study, opt, executor);
}

BatchReport run_study(const Study& study, const BatchOptions& opt, Executor& executor) {
  const auto wall0 = std::chrono::steady_clock::now();
  BatchPlan plan = plan_study(study, opt);  // planning
  BatchReport rep;
  rep.total = static_cast<int>(study.runs.size());
  rep.work_dir = plan.work_dir;
  rep.reused = plan.reused;
  rep.sharded = plan.sharded;
  const Provenance prov = make_provenance(study, opt.command_line);

  StudyWriter writer(study, opt, plan, prov);  // writing
  executor.execute(study, plan.todo, writer);  // execution
  writer.finish();

  for (std::size_t i = 0; i < study.runs.size(); ++i)
    if (plan.summaries[i]) {
      rep.summaries.push_back(*plan.summaries[i]);
      ++rep.completed;
    }
  rep.failed = writer.failures();
  if (rep.sharded) {
    int mine = 0, mine_done = 0;
    for (std::size_t i = 0; i < study.runs.size(); ++i)
      if (static_cast<int>(i) % opt.shard_count == opt.shard_index) {
        ++mine;
        mine_done += plan.summaries[i] ? 1 : 0;
      }
    rep.interrupted = mine_done < mine;
  } else {
    rep.interrupted = rep.completed < rep.total;
  }
  if (!rep.interrupted && !rep.sharded) {
    writer.assembler()->finish(study);
    fs::remove_all(rep.work_dir);
    rep.output = opt.output;
  }
  writer.assembler().reset();  // unfinished (interrupted, failed): its .part is removed
  rep.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return rep;
}

}  // namespace wiresim
