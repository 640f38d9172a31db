#include "wiresim/batch.hpp"

#include <fcntl.h>
#include <omp.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdint>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <ctime>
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
  /// Returns the time (s) the caller waited for room: the writer was behind.
  double push(std::pair<int, RunResult>&& item) {
    std::unique_lock lock(mutex_);
    double waited = 0.0;
    if (items_.size() >= capacity_) {
      const auto t0 = std::chrono::steady_clock::now();
      not_full_.wait(lock, [&] { return items_.size() < capacity_; });
      waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    }
    items_.push_back(std::move(item));
    not_empty_.notify_one();
    return waited;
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

double thread_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// The run files the writer left as NAME.part travel to the syncer, which makes them durable
// and renames them in batches (commit_run_files: one journal commit per batch instead of two
// fsyncs per run on the writer's path), appending each run's manifest line after its rename,
// and starts the study file's writeback every 8 MB it grows.
class Syncer {
 public:
  struct Item {
    std::string path, id, status;
  };
  /// `study_part`: the study file being assembled, whose writeback starts every 8 MB it grows.
  Syncer(const std::string& work_dir, const std::string& study_part)
      : manifest_path_(work_dir + "/manifest.txt"),
        manifest_(manifest_path_, std::ios::app),
        study_part_(study_part) {
    thread_ = std::thread([this] { loop(); });
  }
  ~Syncer() { close(); }
  void push(Item&& item) {
    std::lock_guard lock(mutex_);
    items_.push_back(std::move(item));
    ready_.notify_one();
  }
  /// Commits everything pushed and joins the thread.
  void close() {
    {
      std::lock_guard lock(mutex_);
      closed_ = true;
      ready_.notify_all();
    }
    if (thread_.joinable()) thread_.join();
  }
  /// After close(): the first error ("" if none), the busy wall time, the batches.
  const std::string& error() const { return error_; }
  double busy() const { return busy_; }
  int batches() const { return batches_; }
  /// Set once a batch failed: the writer stops taking runs.
  bool failed() const { return failed_.load(); }

 private:
  void loop() {
    for (;;) {
      std::vector<Item> batch;
      {
        std::unique_lock lock(mutex_);
        ready_.wait(lock, [&] { return !items_.empty() || closed_; });
        if (items_.empty()) return;
        batch.swap(items_);
      }
      const auto t0 = std::chrono::steady_clock::now();
      if (error_.empty()) {
        try {
          std::vector<std::string> paths;
          for (const auto& item : batch) paths.push_back(item.path);
          // Each run's manifest line follows its own rename, so that a kill leaves at most one
          // renamed run unlisted (not a whole batch).
          commit_run_files(paths, [&](std::size_t i) {
            manifest_ << batch[i].id << " " << batch[i].status << "\n";
            manifest_.flush();
            if (!manifest_) throw std::runtime_error("cannot write " + manifest_path_);
          });
          // Every 8 MB the study file has grown, its pages start towards the disk, not all at
          // its final fsync (about 0.1 s of a 1000-run gait sweep's end, when the other cores
          // idle). Not after every batch: HDF5 rewrites some pages (the runs group's index),
          // and writing them back each time costs more than it saves.
          struct stat st {};
          if (::stat(study_part_.c_str(), &st) == 0 &&
              static_cast<std::uint64_t>(st.st_size) >= written_back_ + (8u << 20)) {
            start_writeback(study_part_);
            written_back_ = static_cast<std::uint64_t>(st.st_size);
          }
        } catch (const std::exception& e) {
          error_ = e.what();
          failed_.store(true);
        }
      }
      busy_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      ++batches_;
    }
  }

  std::string manifest_path_;
  std::ofstream manifest_;
  std::string study_part_;
  std::uint64_t written_back_ = 0;  ///< the study file's size at the last start_writeback
  std::mutex mutex_;
  std::condition_variable ready_;
  std::vector<Item> items_;
  bool closed_ = false;
  std::thread thread_;
  std::string error_;
  std::atomic<bool> failed_{false};
  double busy_ = 0.0;
  int batches_ = 0;
};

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
// Executors hand it runs through accept() (a bounded queue: memory stays flat). Run files
// reach their final names through the syncer (above); a shard, which assembles nothing, writes
// and renames each run file itself (write_run_file).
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
    const double waited = queue_.push({i, std::move(r)});
    if (waited > 0) {
      std::lock_guard lock(progress_mutex_);
      queue_wait_ += waited;
    }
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

  /// Drains the queue, joins the thread (every run file is then renamed into place); throws
  /// the first writing error.
  void finish() {
    queue_.close();
    thread_.join();
    if (!error_.empty()) throw std::runtime_error(error_);
  }

  int failures() const { return failures_.load(); }
  std::unique_ptr<StudyFileAssembler>& assembler() { return assembler_; }
  /// After finish(): how busy the writer and the syncer were.
  BatchReport::WriterLoad load() const {
    BatchReport::WriterLoad w;
    w.busy = busy_;
    w.cpu = cpu_;
    w.sync_busy = sync_busy_;
    w.sync_batches = sync_batches_;
    w.queue_wait = queue_wait_;
    return w;
  }

 private:
  void write_loop() {
    const double cpu0 = thread_cpu_seconds();
    // Shards write and rename each run file themselves (no assembler).
    std::optional<Syncer> syncer;
    std::ofstream manifest;
    if (plan_.sharded)
      manifest.open(plan_.work_dir + "/manifest.txt", std::ios::app);
    else
      syncer.emplace(plan_.work_dir, opt_.output + ".part");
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
      if (syncer && syncer->failed()) {
        failed_.store(true);
        continue;
      }
      const auto t0 = std::chrono::steady_clock::now();
      const std::string path = run_file(plan_.work_dir, spec);
      const std::string status = to_string(item->second.summary.status);
      bool written = false;
      try {
        if (syncer) {
          assembler_->write_run(path, spec, item->second, written);
        } else {
          write_run_file(path, spec, item->second, prov_);
          manifest << spec.id << " " << status << "\n";
          manifest.flush();
        }
        plan_.summaries[i] = std::move(item->second.summary);
        plan_.done[i] = 1;
      } catch (const std::exception& e) {
        if (error_.empty()) error_ = e.what();
        failed_.store(true);
      }
      // Complete even when its copy into the study file failed (a full disk): kept for --resume.
      if (syncer && written) syncer->push({path, spec.id, status});
      busy_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    }
    if (syncer) {
      syncer->close();
      sync_busy_ = syncer->busy();
      sync_batches_ = syncer->batches();
      if (!syncer->error().empty() && error_.empty()) {
        error_ = syncer->error();
        failed_.store(true);
      }
    } else if (!manifest && error_.empty()) {
      error_ = "cannot write " + plan_.work_dir + "/manifest.txt";
      failed_.store(true);
    }
    cpu_ = thread_cpu_seconds() - cpu0;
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
  // Written by the writer thread, read after join (queue_wait_ under progress_mutex_).
  double busy_ = 0.0, cpu_ = 0.0, sync_busy_ = 0.0, queue_wait_ = 0.0;
  int sync_batches_ = 0;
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
  rep.writer = writer.load();
  if (!rep.interrupted && !rep.sharded) {
    const auto t_assembly = std::chrono::steady_clock::now();
    writer.assembler()->finish(study);
    // Renamed first, then removed: a kill during the removal leaves OUTPUT.d.removing (removed
    // by the next plan), never a work directory whose runs a --resume would run again.
    const std::string removing = rep.work_dir + ".removing";
    fs::remove_all(removing);
    fs::rename(rep.work_dir, removing);
    remove_work_directory(removing);
    rep.output = opt.output;
    rep.writer.assembly =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t_assembly).count();
  }
  writer.assembler().reset();  // unfinished (interrupted, failed): its .part is removed
  rep.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return rep;
}

}  // namespace wiresim
