#include "wiresim/batch.hpp"

#include <fcntl.h>
#include <omp.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstring>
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

std::string lock_file(const std::string& output) { return output + ".lock"; }

void check_output_location(const std::string& output) {
  if (output.empty())
    throw std::runtime_error("the output path is empty: give a file name (e.g. -o results/x.h5)");
  if (output.back() == '/')
    throw std::runtime_error("output '" + output +
                             "' names a directory: give a file name in it (e.g. " + output +
                             "study.h5)");
  const fs::path p(output);
  std::error_code ec;
  const fs::file_status st = fs::status(p, ec);
  if (fs::is_directory(st))
    throw std::runtime_error("output '" + output +
                             "' is a directory: give a file name in it (e.g. " +
                             (p / "study.h5").string() + ")");
  if (fs::exists(st) && !fs::is_regular_file(st))
    throw std::runtime_error("output '" + output + "' exists and is not a regular file");
  const fs::path parent = p.parent_path().empty() ? fs::path(".") : p.parent_path();
  // The nearest ancestor that exists must be a directory (a parent that is a file).
  for (fs::path a = parent;; a = a.parent_path()) {
    const fs::file_status s = fs::status(a, ec);
    if (fs::exists(s)) {
      if (!fs::is_directory(s))
        throw std::runtime_error("cannot write output '" + output + "': '" + a.string() +
                                 "' is not a directory");
      break;
    }
    if (a.empty() || a == a.parent_path()) break;
  }
  fs::create_directories(parent, ec);
  if (ec)
    throw std::runtime_error("cannot create the directory '" + parent.string() + "' for output '" +
                             output + "': " + ec.message());
  if (::access(parent.c_str(), W_OK | X_OK) != 0)
    throw std::runtime_error("cannot write in '" + parent.string() + "' (for output '" + output +
                             "'): " + std::strerror(errno));
}

OutputLock::OutputLock(const std::string& output, bool shared)
    : path_(lock_file(output)), shared_(shared) {
  // The holder removes the file on release: a lock taken on a file that was removed (or
  // replaced) meanwhile is retried on the file now at the path (same inode).
  for (int attempt = 0; attempt < 100; ++attempt) {
    const int fd = ::open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd < 0)
      throw std::runtime_error("cannot create the lock file '" + path_ + "' for output '" + output +
                               "': " + std::strerror(errno));
    if (::flock(fd, (shared ? LOCK_SH : LOCK_EX) | LOCK_NB) != 0) {
      const int e = errno;
      char buf[32] = {};
      const ssize_t n = ::pread(fd, buf, sizeof buf - 1, 0);
      std::string holder = n > 0 ? std::string(buf, static_cast<std::size_t>(n)) : "";
      while (!holder.empty() && (holder.back() == '\n' || holder.back() == ' ')) holder.pop_back();
      ::close(fd);
      if (e == EWOULDBLOCK)
        throw std::runtime_error("output '" + output + "' is being written by another process" +
                                 (holder.empty() ? "" : " (pid " + holder + ")") + ": '" + path_ +
                                 "' is locked; nothing was touched. Wait for it to finish, or "
                                 "use another -o");
      throw std::runtime_error("cannot lock '" + path_ + "': " + std::strerror(e));
    }
    struct stat held {
    }, now{};
    if (::fstat(fd, &held) == 0 && ::stat(path_.c_str(), &now) == 0 && held.st_dev == now.st_dev &&
        held.st_ino == now.st_ino) {
      fd_ = fd;
      if (!shared_) {
        const std::string pid = std::to_string(::getpid()) + "\n";
        if (::ftruncate(fd, 0) != 0 || ::pwrite(fd, pid.data(), pid.size(), 0) < 0) {
          // the pid is only for the message of another process: not an error
        }
      }
      return;
    }
    ::close(fd);
  }
  throw std::runtime_error("cannot lock '" + path_ + "': it keeps being replaced");
}

OutputLock::~OutputLock() {
  if (fd_ < 0) return;
  // Removed while still held (a waiter then retries on a new file); a shard removes it only
  // when no other shard holds it any more (the upgrade to exclusive succeeds).
  if (!shared_ || ::flock(fd_, LOCK_EX | LOCK_NB) == 0) ::unlink(path_.c_str());
  ::close(fd_);
}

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
  plan.sharded = opt.shard_count > 1;
  // Nothing is touched before the location is checked and the lock is held (issue 10,
  // defect 1: a second process truncated the first one's OUTPUT.part before it failed).
  check_output_location(opt.output);
  plan.lock = std::make_shared<OutputLock>(opt.output, plan.sharded);
  plan.work_dir = work_directory(opt.output);
  const std::string hash = make_provenance(study, opt.command_line).study_hash;

  // A cleanup killed midway leaves OUTPUT.d.removing (the work directory is renamed before it
  // is removed, after the study file was committed): it holds nothing to reuse.
  std::error_code ec;
  if (!plan.sharded) fs::remove_all(plan.work_dir + ".removing", ec);

  // An existing output: refused unless --force; on --resume, the same study's complete file
  // means there is nothing to do (a cleanup killed after the rename leaves the work directory
  // too: it is removed, its runs are not run again).
  if (!plan.sharded && fs::exists(fs::symlink_status(opt.output, ec))) {
    if (opt.resume) {
      std::string old_hash;
      try {
        old_hash = read_study_file(opt.output).provenance.study_hash;
      } catch (const std::exception&) {
        old_hash.clear();
      }
      if (!old_hash.empty() && old_hash == hash) {
        plan.finished = true;
        fs::remove_all(plan.work_dir, ec);
        plan.done.assign(study.runs.size(), 1);
        plan.summaries.assign(study.runs.size(), std::nullopt);
        return plan;
      }
      if (!opt.force)
        throw std::runtime_error("output '" + opt.output +
                                 "' exists and is not a finished file of this study: refusing to "
                                 "replace it; pass --force to replace it, or use another -o");
    } else if (!opt.force) {
      throw std::runtime_error("output '" + opt.output +
                               "' exists: refusing to replace it; pass --force to replace it, "
                               "--resume if it is this study's finished file, or use another -o");
    }
  }

  // The work directory: created, or (resume) checked to belong to the same study text; safe
  // when several shards or ranks do it at once (work_dir.hpp). The output's parent directory
  // was created by check_output_location.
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
      } catch (const RunFormatError& e) {
        // An older (or newer) build's work directory: its runs cannot join this build's in
        // one study file, and re-running them all would silently discard them (docs/batch.md).
        throw std::runtime_error(plan.work_dir + " was written in results format '" + e.found() +
                                 "' (" + fs::path(f).filename().string() +
                                 "); this build writes '" + run_file_format() +
                                 "' and cannot resume it: finish it with the build that wrote "
                                 "it, or remove it to start again");
      } catch (const std::exception&) {
        fs::remove(f);  // unreadable: run it again
      }
    }
    fs::remove(f + ".part");  // a writer killed mid-file
  }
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
    // an invalid run: its figures are NaN, none was measured (docs/results-format.md)
    r.summary = invalid_run_summary(spec.id, e.what());
  } catch (...) {  // nothing may leave an executor's thread
    r = RunResult{};
    r.summary = invalid_run_summary(spec.id, "unknown exception");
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
  if (plan.finished) {
    rep.already_finished = true;
    rep.completed = rep.total;
    rep.reused = rep.total;
    rep.output = opt.output;
    rep.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
    return rep;
  }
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
    // Renamed first, then removed: a kill during the removal leaves OUTPUT.d.removing (removed
    // by the next plan), never a work directory whose runs a --resume would run again.
    const std::string removing = rep.work_dir + ".removing";
    fs::remove_all(removing);
    fs::rename(rep.work_dir, removing);
    fs::remove_all(removing);
    rep.output = opt.output;
  }
  writer.assembler().reset();  // unfinished (interrupted, failed): its .part is removed
  rep.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return rep;
}

}  // namespace wiresim
