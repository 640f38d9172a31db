// Batch throughput of the study runner: runs a study with run_study() at 1 thread and at
// 2 threads into temporary outputs and prints runs, wall time, runs/s and the parallel
// efficiency (rate2 / rate1) / 2. Not Google Benchmark: one measurement per thread count,
// whole-study wall time (simulation + HDF5 run files + assembly), as a user sees it.
//
//   wiresim_study_bench [STUDY] [--runs N] [--threads T1,T2,...]
//
// STUDY defaults to studies/gait_throughput.toml in the source tree; --runs N keeps only the
// first N runs (a quick look); --threads defaults to 1,2.
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "wiresim/batch.hpp"
#include "wiresim/study.hpp"

#ifndef WIRESIM_SOURCE_DIR
#define WIRESIM_SOURCE_DIR "."
#endif

namespace fs = std::filesystem;

// CPU time of the whole process (every thread, user + system), s.
double cpu_seconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

int main(int argc, char** argv) {
  std::string path = std::string(WIRESIM_SOURCE_DIR) + "/studies/gait_throughput.toml";
  long max_runs = -1;
  std::vector<int> thread_counts = {1, 2};
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--runs" && i + 1 < argc) {
      max_runs = std::atol(argv[++i]);
    } else if (a == "--threads" && i + 1 < argc) {
      thread_counts.clear();
      std::stringstream ss(argv[++i]);
      for (std::string t; std::getline(ss, t, ',');) thread_counts.push_back(std::atoi(t.c_str()));
    } else if (a == "-h" || a == "--help") {
      std::printf("usage: %s [STUDY] [--runs N] [--threads T1,T2,...]\n", argv[0]);
      return 0;
    } else {
      path = a;
    }
  }
  try {
    wiresim::Study study = wiresim::load_study(path);
    if (max_runs > 0 && static_cast<std::size_t>(max_runs) < study.runs.size())
      study.runs.resize(static_cast<std::size_t>(max_runs));
    const fs::path tmp =
        fs::temp_directory_path() / ("wiresim_study_bench_" + std::to_string(getpid()));
    fs::create_directories(tmp);
    std::printf("study %s (%s): %zu runs\n", study.name.c_str(), path.c_str(), study.runs.size());
    // cpu/wall: the cores the process actually got (the writer thread included); well below
    // the thread count when the machine is shared.
    std::printf("%8s %8s %10s %10s %10s %9s %8s\n", "threads", "runs", "wall[s]", "runs/s",
                "cpu[s]", "cpu/wall", "failed");
    std::vector<double> rates, cpus, walls;
    std::vector<wiresim::BatchReport::WriterLoad> writer;
    for (int threads : thread_counts) {
      wiresim::BatchOptions opt;
      opt.output = (tmp / ("out_" + std::to_string(threads) + ".h5")).string();
      opt.threads = threads;
      opt.command_line = "wiresim_study_bench";
      const double c0 = cpu_seconds();
      const auto t0 = std::chrono::steady_clock::now();
      const wiresim::BatchReport rep = wiresim::run_study(study, opt);
      const double wall =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const double cpu = cpu_seconds() - c0;
      const double rate = rep.total / wall;
      rates.push_back(rate);
      cpus.push_back(cpu);
      std::printf("%8d %8d %10.2f %10.2f %10.2f %9.2f %8d\n", threads, rep.total, wall, rate, cpu,
                  cpu / wall, rep.failed);
      writer.push_back(rep.writer);
      walls.push_back(wall);
      std::fflush(stdout);
      fs::remove(opt.output);
    }
    fs::remove_all(tmp);
    // The writer thread beside the executors: its busy fraction (HDF5 work over the study's
    // wall time), its CPU, the syncer's fdatasync/rename batches, and how long the executors'
    // threads waited for room in its queue (0: the writer never held them up).
    std::printf("%8s %12s %10s %12s %10s %9s %12s %11s\n", "threads", "writer[s]", "busy[%]",
                "writer_cpu", "sync[s]", "batches", "queue_wait", "assembly");
    for (std::size_t i = 0; i < writer.size(); ++i)
      std::printf("%8d %12.3f %10.1f %12.3f %10.3f %9d %12.3f %11.3f\n", thread_counts[i],
                  writer[i].busy, 100.0 * writer[i].busy / walls[i], writer[i].cpu,
                  writer[i].sync_busy, writer[i].sync_batches, writer[i].queue_wait,
                  writer[i].assembly);
    for (std::size_t i = 1; i < rates.size(); ++i)
      std::printf("parallel efficiency at %d threads: %.1f %%  (rate%d / rate%d / %d)\n",
                  thread_counts[i],
                  100.0 * rates[i] / rates[0] / (thread_counts[i] / double(thread_counts[0])),
                  thread_counts[i], thread_counts[0], thread_counts[i] / thread_counts[0]);
    // Parallel overhead alone, whatever the load of the machine: CPU time spent on the same
    // runs at 1 thread over that at N threads (100 %: threads add no work).
    for (std::size_t i = 1; i < cpus.size(); ++i)
      std::printf("CPU-time efficiency at %d threads: %.1f %%  (cpu%d / cpu%d)\n", thread_counts[i],
                  100.0 * cpus[0] / cpus[i], thread_counts[0], thread_counts[i]);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "wiresim_study_bench: error: %s\n", e.what());
    return 2;
  }
  return 0;
}
