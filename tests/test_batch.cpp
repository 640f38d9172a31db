// The batch runner (src/batch.cpp) and the CLI's run path: determinism across thread counts,
// kill-and-resume, SIGINT, failed runs inside a sweep, --dry-run, progress lines.
//
// Small studies with 2 s horizons are written to a temporary directory; the CLI tests run the
// real `wiresim` executable (WIRESIM_BINARY) as a child process.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <hdf5.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "cli_run.hpp"
#include "wiresim/batch.hpp"
#include "wiresim/results_file.hpp"
#include "wiresim/study.hpp"
#include "scratch_dir.hpp"

extern char** environ;

namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

// A fresh, empty directory NAME for one test's files, in wiresim_test_batch_PID (which
// test_temp_cleanup.cpp removes at the end of the program).
fs::path fresh_dir(const std::string& name) {
  return wiresim::testing::scratch_dir("wiresim_test_batch", name);
}

std::string read_text(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// A small study on the paper geometry under gait loads, 2 s horizon, 50 Hz output, with the
// given [[sweep]] text appended.
fs::path write_study(const fs::path& dir, const std::string& name, const std::string& sweeps,
                     const std::string& extra = "") {
  std::ostringstream t;
  t << "[study]\nname = \"" << name << "\"\n\n"
    << "[geometry]\nfile = \"" << WIRESIM_SOURCE_DIR << "/data/paper_rails.toml\"\n\n"
    << "[reference]\nstart = [0.5, 1.0, 1.0, 0.0, 0.0, 0.0]\n"
    << "goal = [1.0, 1.5, 1.0, 0.02, 0.05, 0.1]\nduration = 2.0\n\n"
    << "[loads]\nmodel = \"gait\"\nbody_weight = 800.0\ncadence = 1.8\nlevel = 0.5\n\n"
    << "[controller.robust_bounds]\nsource = \"envelope\"\n\n"
    << "[solver]\nhorizon = 2.0\n"
    << extra << "\n"
    << "[output]\ninterval = 0.02\n"
    << "channels = [\"q\", \"q_d\", \"e\", \"s\", \"p_hat\", \"u\", \"tension\", \"trolley\", "
       "\"length\", \"sigma\", \"k\", \"cond_B\"]  # every channel\n\n"
    << sweeps;
  const fs::path p = dir / (name + ".toml");
  std::ofstream(p) << t.str();
  return p;
}

const char* kControllers =
    "[[sweep]]\nkeys = [\"controller.kind\", \"controller.sgn\"]\n"
    "values = [[\"adaptive\", \"filippov\"], [\"robust\", \"filippov\"], "
    "[\"robust\", \"boundary_layer\"], [\"robust\", \"sampled\"]]\n";

// ---------------------------------------------------------------------------------------------
// Child processes.

struct Child {
  pid_t pid = -1;
};

Child spawn(const std::vector<std::string>& args, const fs::path& out, const fs::path& err) {
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&fa, 2, err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  Child c;
  const int rc = posix_spawn(&c.pid, argv[0], &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) throw std::runtime_error(std::string("posix_spawn: ") + std::strerror(rc));
  return c;
}

// Exit status, or 128 + signal for a child killed by a signal.
int wait_child(Child c) {
  int st = 0;
  while (waitpid(c.pid, &st, 0) < 0 && errno == EINTR) {
  }
  if (WIFEXITED(st)) return WEXITSTATUS(st);
  if (WIFSIGNALED(st)) return 128 + WTERMSIG(st);
  return -1;
}

bool child_running(Child c) {
  int st = 0;
  return waitpid(c.pid, &st, WNOHANG) == 0;
}

int run_cli(const std::vector<std::string>& args, const fs::path& out, const fs::path& err) {
  std::vector<std::string> full = {WIRESIM_BINARY};
  full.insert(full.end(), args.begin(), args.end());
  return wait_child(spawn(full, out, err));
}

std::vector<fs::path> completed_run_files(const fs::path& work_dir) {
  std::vector<fs::path> files;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(work_dir, ec))
    if (e.path().extension() == ".h5") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  return files;
}

// Polls until the work directory holds at least n completed run files (or the child ends).
std::size_t wait_for_run_files(Child c, const fs::path& work_dir, std::size_t n) {
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - t0 < 60s) {
    const std::size_t k = completed_run_files(work_dir).size();
    if (k >= n) return k;
    if (!child_running(c)) return k;
    std::this_thread::sleep_for(5ms);
  }
  return completed_run_files(work_dir).size();
}

// ---------------------------------------------------------------------------------------------
// An HDF5 file as a flat map: "path@attribute" and "path" (datasets; compound datasets per
// member, "path#member") to their type, shape and raw bytes. Two maps are equal when the files
// hold the same objects with bit-identical values. Keys named in `skip` (attribute or compound
// member names) are left out.

using Dump = std::map<std::string, std::string>;

struct DumpContext {
  Dump* dump;
  std::set<std::string> skip;
  std::string prefix;
  bool ok = true;
};

std::string shape_of(hid_t space) {
  const int rank = H5Sget_simple_extent_ndims(space);
  std::vector<hsize_t> dims(static_cast<std::size_t>(std::max(rank, 0)));
  if (rank > 0) H5Sget_simple_extent_dims(space, dims.data(), nullptr);
  std::string s = "(";
  for (auto d : dims) s += std::to_string(d) + ",";
  return s + ")";
}

// Reads `n` elements of file type `ftype` through `read(mem_type, buffer)`, as bytes.
template <class Read>
std::string read_bytes(hid_t ftype, hssize_t n, Read read) {
  std::string out;
  if (H5Tget_class(ftype) == H5T_STRING && H5Tis_variable_str(ftype) > 0) {
    hid_t mt = H5Tcopy(H5T_C_S1);
    H5Tset_size(mt, H5T_VARIABLE);
    H5Tset_cset(mt, H5Tget_cset(ftype));
    std::vector<char*> p(static_cast<std::size_t>(n), nullptr);
    if (read(mt, p.data()) < 0) out = "<unreadable>";
    for (char* s : p) {
      out += s ? std::string(s) : std::string("<null>");
      out.push_back('\0');
      if (s) H5free_memory(s);
    }
    H5Tclose(mt);
    return out;
  }
  hid_t mt = H5Tget_native_type(ftype, H5T_DIR_ASCEND);
  std::string buf(H5Tget_size(mt) * static_cast<std::size_t>(n), '\0');
  if (read(mt, buf.data()) < 0) buf = "<unreadable>";
  H5Tclose(mt);
  return buf;
}

herr_t dump_attribute(hid_t loc, const char* name, const H5A_info_t*, void* data) {
  auto* ctx = static_cast<DumpContext*>(data);
  if (ctx->skip.count(name)) return 0;
  hid_t a = H5Aopen(loc, name, H5P_DEFAULT);
  hid_t t = H5Aget_type(a);
  hid_t s = H5Aget_space(a);
  const hssize_t n = H5Sget_simple_extent_npoints(s);
  (*ctx->dump)[ctx->prefix + "@" + name] =
      shape_of(s) + std::to_string(H5Tget_class(t)) + ":" +
      read_bytes(t, n, [&](hid_t mt, void* buf) { return H5Aread(a, mt, buf); });
  H5Sclose(s);
  H5Tclose(t);
  H5Aclose(a);
  return 0;
}

void dump_attributes(hid_t obj, const std::string& path, DumpContext* ctx) {
  ctx->prefix = path;
  hsize_t idx = 0;
  H5Aiterate2(obj, H5_INDEX_NAME, H5_ITER_INC, &idx, dump_attribute, ctx);
}

void dump_dataset(hid_t d, const std::string& path, DumpContext* ctx) {
  hid_t t = H5Dget_type(d);
  hid_t s = H5Dget_space(d);
  const hssize_t n = H5Sget_simple_extent_npoints(s);
  const std::string shape = shape_of(s);
  if (H5Tget_class(t) == H5T_COMPOUND) {
    const int members = H5Tget_nmembers(t);
    for (int m = 0; m < members; ++m) {
      char* mname = H5Tget_member_name(t, static_cast<unsigned>(m));
      const std::string member = mname;
      H5free_memory(mname);
      if (ctx->skip.count(member)) continue;
      hid_t mt = H5Tget_member_type(t, static_cast<unsigned>(m));
      (*ctx->dump)[path + "#" + member] =
          shape + read_bytes(mt, n, [&](hid_t native, void* buf) {
            hid_t one = H5Tcreate(H5T_COMPOUND, H5Tget_size(native));
            H5Tinsert(one, member.c_str(), 0, native);
            const herr_t rc = H5Dread(d, one, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf);
            H5Tclose(one);
            return rc;
          });
      H5Tclose(mt);
    }
  } else {
    (*ctx->dump)[path] =
        shape + std::to_string(H5Tget_class(t)) + ":" + read_bytes(t, n, [&](hid_t mt, void* buf) {
          return H5Dread(d, mt, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf);
        });
  }
  H5Sclose(s);
  H5Tclose(t);
}

herr_t dump_link(hid_t group, const char* name, const H5L_info_t*, void* data) {
  auto* ctx = static_cast<DumpContext*>(data);
  hid_t o = H5Oopen(group, name, H5P_DEFAULT);
  if (o < 0) {
    ctx->ok = false;
    return 0;
  }
  const std::string path = std::string("/") + name;
  if (H5Iget_type(o) == H5I_DATASET) dump_dataset(o, path, ctx);
  (*ctx->dump)[path + "/"] = std::to_string(H5Iget_type(o));
  dump_attributes(o, path, ctx);
  H5Oclose(o);
  return 0;
}

Dump dump_file(const fs::path& file, std::set<std::string> skip) {
  Dump dump;
  DumpContext ctx{&dump, std::move(skip), "", true};
  hid_t f = H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) throw std::runtime_error("cannot open " + file.string());
  dump_attributes(f, "", &ctx);
  H5Lvisit(f, H5_INDEX_NAME, H5_ITER_INC, dump_link, &ctx);
  H5Fclose(f);
  if (!ctx.ok) throw std::runtime_error("unreadable object in " + file.string());
  return dump;
}

const std::set<std::string> kTimingKeys = {"wall_time", "created", "command_line"};

// Compares two dumps; on a difference, names the first few keys that differ.
::testing::AssertionResult same_dump(const Dump& a, const Dump& b) {
  std::vector<std::string> diffs;
  for (const auto& [k, v] : a) {
    auto it = b.find(k);
    if (it == b.end())
      diffs.push_back("only in the first: " + k);
    else if (it->second != v)
      diffs.push_back("differs: " + k);
  }
  for (const auto& [k, v] : b)
    if (!a.count(k)) diffs.push_back("only in the second: " + k);
  if (diffs.empty()) return ::testing::AssertionSuccess();
  auto r = ::testing::AssertionFailure();
  r << diffs.size() << " differences:";
  for (std::size_t i = 0; i < std::min<std::size_t>(diffs.size(), 10); ++i) r << "\n  " << diffs[i];
  return r;
}

// The attribute `name` of a run group, as raw dump text (for status/message checks).
std::string run_attr_string(const Dump& d, const std::string& id, const std::string& name) {
  auto it = d.find("/runs/" + id + "@" + name);
  if (it == d.end()) return "<missing>";
  std::string v = it->second.substr(it->second.find(':') + 1);
  while (!v.empty() && v.back() == '\0') v.pop_back();
  return v;
}

}  // namespace

// ---------------------------------------------------------------------------------------------

TEST(Batch, OneAndTwoThreadsGiveBitIdenticalFiles) {
  const fs::path dir = fresh_dir("determinism");
  const fs::path study_path =
      write_study(dir, "det",
                  "[[sweep]]\nkey = \"loads.body_weight\"\nvalues = [500.0, 1100.0]\n\n" +
                      std::string(kControllers));
  const wiresim::Study study = wiresim::load_study(study_path.string());
  ASSERT_EQ(study.runs.size(), 8u);

  wiresim::BatchOptions o1, o2;
  o1.output = (dir / "t1.h5").string();
  o1.threads = 1;
  o2.output = (dir / "t2.h5").string();
  o2.threads = 2;
  o2.command_line = "a different command line";
  const auto r1 = wiresim::run_study(study, o1);
  const auto r2 = wiresim::run_study(study, o2);
  ASSERT_EQ(r1.completed, 8);
  ASSERT_EQ(r2.completed, 8);
  EXPECT_FALSE(fs::exists(r1.work_dir)) << "the work directory is removed once assembled";

  const Dump d1 = dump_file(o1.output, kTimingKeys);
  const Dump d2 = dump_file(o2.output, kTimingKeys);
  // The comparison sees the data: every run's series and the summary table's columns.
  for (const auto& spec : study.runs) {
    ASSERT_TRUE(d1.count("/runs/" + spec.id + "/series/q")) << spec.id;
    ASSERT_TRUE(d1.count("/runs/" + spec.id + "/series/tension")) << spec.id;
  }
  ASSERT_TRUE(d1.count("/summary#rms_position"));
  ASSERT_FALSE(d1.count("/summary#wall_time"));
  EXPECT_NE(d1.at("/runs/run-00000/series/q"), d1.at("/runs/run-00001/series/q"));
  EXPECT_TRUE(same_dump(d1, d2));
  // ... and would see a difference in wall time (the comparison can fail).
  EXPECT_FALSE(same_dump(dump_file(o1.output, {"created", "command_line"}),
                         dump_file(o2.output, {"created", "command_line"})));
}

TEST(Batch, KilledStudyResumesToTheSameFileWithoutRepeatingRuns) {
  const fs::path dir = fresh_dir("kill");
  const fs::path study_path =
      write_study(dir, "kill",
                  "[[sweep]]\nkey = \"loads.body_weight\"\nrange = [400.0, 1000.0, 25]\n\n"
                  "[[sweep]]\nkeys = [\"controller.kind\", \"controller.sgn\"]\n"
                  "values = [[\"adaptive\", \"filippov\"], [\"robust\", \"filippov\"], "
                  "[\"robust\", \"boundary_layer\"]]\n");
  const wiresim::Study study = wiresim::load_study(study_path.string());
  // 75 runs: enough to be still running when the third run file appears (24 of these runs
  // took 0.15 s at -j 1 after issue 11's eighth session, against the 5 ms poll).
  ASSERT_EQ(study.runs.size(), 75u);

  // The reference: an uninterrupted run.
  wiresim::BatchOptions ref;
  ref.output = (dir / "ref.h5").string();
  ref.threads = 2;
  ASSERT_EQ(wiresim::run_study(study, ref).completed, 75);

  // Kill the CLI once a few runs are on disk.
  const fs::path out = dir / "out.h5";
  const fs::path work = wiresim::work_directory(out.string());
  Child c = spawn({WIRESIM_BINARY, "run", study_path.string(), "-o", out.string(), "-j", "1", "-q"},
                  dir / "kill.out", dir / "kill.err");
  const std::size_t seen = wait_for_run_files(c, work, 3);
  const bool was_running = child_running(c);
  kill(c.pid, SIGKILL);
  const int killed_status = wait_child(c);
  ASSERT_TRUE(was_running) << "the study finished before it could be killed; stderr:\n"
                           << read_text(dir / "kill.err");
  ASSERT_EQ(killed_status, 128 + SIGKILL);
  ASSERT_GE(seen, 3u);
  ASSERT_FALSE(fs::exists(out)) << "no study file from a killed study";

  // Every completed run file is readable; remember their summaries (wall time included).
  const auto files = completed_run_files(work);
  ASSERT_GE(files.size(), 3u);
  ASSERT_LT(files.size(), study.runs.size());
  std::map<std::string, wiresim::RunSummary> before;
  for (const auto& f : files) {
    wiresim::RunSummary s;
    ASSERT_NO_THROW(s = wiresim::read_run_summary(f.string())) << f;
    EXPECT_EQ(s.id + ".h5", f.filename().string());
    before[s.id] = s;
  }
  // The manifest lists each completed run once (a kill between rename and manifest line may
  // leave the last one out).
  {
    std::ifstream m(work / "manifest.txt");
    std::map<std::string, int> count;
    for (std::string id, status; m >> id >> status;) ++count[id];
    EXPECT_GE(count.size() + 1, files.size());
    for (const auto& [id, n] : count) {
      EXPECT_EQ(n, 1) << id;
      EXPECT_TRUE(before.count(id)) << id << " listed but no run file";
    }
  }
  EXPECT_TRUE(fs::exists(work / "study.hash"));

  // Without --resume the CLI refuses to touch the work directory (bad input: 2).
  EXPECT_EQ(run_cli({"run", study_path.string(), "-o", out.string(), "-q"}, dir / "no.out",
                    dir / "no.err"),
            2);
  EXPECT_NE(read_text(dir / "no.err").find("--resume"), std::string::npos);

  // Resume to completion.
  ASSERT_EQ(run_cli({"run", study_path.string(), "-o", out.string(), "-j", "2", "-q", "--resume"},
                    dir / "resume.out", dir / "resume.err"),
            0)
      << read_text(dir / "resume.err");
  ASSERT_TRUE(fs::exists(out));
  EXPECT_FALSE(fs::exists(work));
  EXPECT_NE(read_text(dir / "resume.out")
                .find(std::to_string(study.runs.size()) + " runs (" + std::to_string(files.size()) +
                      " reused)"),
            std::string::npos)
      << read_text(dir / "resume.out");

  // Same runs, same data as the uninterrupted study (timing aside).
  EXPECT_TRUE(same_dump(dump_file(ref.output, kTimingKeys), dump_file(out, kTimingKeys)));

  // The reused runs were not run again: their wall time is the one in the killed run's files.
  const Dump with_times = dump_file(out, {"created", "command_line"});
  for (const auto& [id, s] : before) {
    const std::string& raw = with_times.at("/runs/" + id + "@wall_time");
    double w = 0;
    std::memcpy(&w, raw.data() + raw.size() - sizeof w, sizeof w);
    EXPECT_EQ(w, s.wall_time) << id;
  }
}

TEST(Batch, SigintStopsAfterRunsInFlightAndLeavesAResumableWorkDir) {
  const fs::path dir = fresh_dir("sigint");
  const fs::path study_path =
      write_study(dir, "sigint",
                  "[[sweep]]\nkey = \"loads.body_weight\"\nrange = [400.0, 1000.0, 30]\n\n"
                  "[[sweep]]\nkeys = [\"controller.kind\", \"controller.sgn\"]\n"
                  "values = [[\"adaptive\", \"filippov\"], [\"robust\", \"boundary_layer\"]]\n");
  const fs::path out = dir / "out.h5";
  const fs::path work = wiresim::work_directory(out.string());
  Child c = spawn({WIRESIM_BINARY, "run", study_path.string(), "-o", out.string(), "-j", "1", "-q"},
                  dir / "int.out", dir / "int.err");
  wait_for_run_files(c, work, 2);
  const bool was_running = child_running(c);
  kill(c.pid, SIGINT);
  const int status = wait_child(c);
  ASSERT_TRUE(was_running) << "the study finished before SIGINT";
  ASSERT_EQ(status, 130) << read_text(dir / "int.err");
  EXPECT_NE(read_text(dir / "int.err").find("--resume"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
  const auto files = completed_run_files(work);
  EXPECT_GE(files.size(), 2u);
  EXPECT_LT(files.size(), 60u);  // of 60 runs: it stopped before the end
  for (const auto& e : fs::directory_iterator(work))
    EXPECT_NE(e.path().extension(), ".part") << "SIGINT leaves no partial file: " << e.path();
  ASSERT_EQ(run_cli({"run", study_path.string(), "-o", out.string(), "-q", "--resume"},
                    dir / "r.out", dir / "r.err"),
            0)
      << read_text(dir / "r.err");
  EXPECT_TRUE(fs::exists(out));
}

TEST(Batch, FailedRunIsRecordedWithItsReasonAndTheSweepGoesOn) {
  const fs::path dir = fresh_dir("failing");
  const fs::path study_path = write_study(
      dir, "failing", "[[sweep]]\nkey = \"solver.max_steps\"\nvalues = [500000, 5, 500000]\n");
  const fs::path out = dir / "out.h5";
  EXPECT_EQ(
      run_cli({"run", study_path.string(), "-o", out.string(), "-q"}, dir / "f.out", dir / "f.err"),
      3);
  ASSERT_TRUE(fs::exists(out)) << read_text(dir / "f.err");
  const Dump d = dump_file(out, {});
  EXPECT_EQ(run_attr_string(d, "run-00000", "status"), "ok");
  EXPECT_EQ(run_attr_string(d, "run-00001", "status"), "solver_failure");
  EXPECT_FALSE(run_attr_string(d, "run-00001", "message").empty());
  EXPECT_EQ(run_attr_string(d, "run-00002", "status"), "ok");
  EXPECT_EQ(d.at("/summary#id").substr(0, 4), "(3,)");
  // The printed table has every row, and the reason.
  const std::string table = read_text(dir / "f.out");
  for (const char* id : {"run-00000", "run-00001", "run-00002"})
    EXPECT_NE(table.find(id), std::string::npos) << id;
  EXPECT_NE(table.find("solver_failure"), std::string::npos);
  EXPECT_NE(table.find("3 runs (0 reused), 1 failed"), std::string::npos) << table;
}

TEST(Batch, DryRunListsEveryRunWithItsSweptValues) {
  const fs::path dir = fresh_dir("dry");
  const fs::path study_path =
      write_study(dir, "dry",
                  "[[sweep]]\nkey = \"loads.body_weight\"\nrange = [400.0, 1200.0, 5]\n\n"
                  "[[sweep]]\nkey = \"loads.level\"\nvalues = [0.5, 1.0]\n\n" +
                      std::string(kControllers));
  const fs::path out = dir / "out.h5";
  ASSERT_EQ(run_cli({"run", study_path.string(), "-o", out.string(), "--dry-run"}, dir / "d.out",
                    dir / "d.err"),
            0);
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(wiresim::work_directory(out.string())));
  std::istringstream lines(read_text(dir / "d.out"));
  std::string line;
  std::getline(lines, line);
  EXPECT_EQ(line, "study 'dry': 40 runs");
  int n = 0;
  while (std::getline(lines, line)) {
    char id[16];
    std::snprintf(id, sizeof id, "run-%05d", n);
    EXPECT_EQ(line.rfind(id, 0), 0u) << line;
    const double w = 400.0 + 200.0 * (n / 8);
    std::ostringstream wtext;
    wtext << "loads.body_weight=" << w << ".0";
    EXPECT_NE(line.find(wtext.str()), std::string::npos) << line;
    EXPECT_NE(line.find((n / 4) % 2 ? "loads.level=1.0" : "loads.level=0.5"), std::string::npos)
        << line;
    EXPECT_NE(line.find("controller.kind="), std::string::npos) << line;
    EXPECT_NE(line.find("controller.sgn="), std::string::npos) << line;
    ++n;
  }
  EXPECT_EQ(n, 40);
}

TEST(Batch, ProgressLinesOnStderrAndQuietIsSilent) {
  const fs::path dir = fresh_dir("progress");
  const fs::path study_path = write_study(
      dir, "progress", "[[sweep]]\nkey = \"loads.body_weight\"\nvalues = [500.0, 700.0, 900.0]\n");
  ASSERT_EQ(run_cli({"run", study_path.string(), "-o", (dir / "p.h5").string(), "--progress"},
                    dir / "p.out", dir / "p.err"),
            0);
  const std::string err = read_text(dir / "p.err");
  EXPECT_NE(err.find("3/3 runs done"), std::string::npos) << err;
  EXPECT_TRUE(std::regex_search(err, std::regex("[0-9.]+ runs/s"))) << err;
  EXPECT_TRUE(std::regex_search(err, std::regex("[0-9]+(s|m[0-9]+s|h[0-9]+m) left"))) << err;
  EXPECT_NE(read_text(dir / "p.out").find("run-00002"), std::string::npos) << "summary table";

  ASSERT_EQ(run_cli({"run", study_path.string(), "-o", (dir / "q.h5").string(), "-q"},
                    dir / "q.out", dir / "q.err"),
            0);
  EXPECT_EQ(read_text(dir / "q.err"), "");
}

// ---------------------------------------------------------------------------------------------
// The executor seam and the progress callback (batch.hpp).

// A serial executor that runs the planned runs in reverse order: any executor that hands every
// planned run to the sink gives the same study file as the OpenMP one.
namespace {

class ReverseSerialExecutor final : public wiresim::Executor {
 public:
  std::vector<int> seen;
  void execute(const wiresim::Study& study, const std::vector<int>& runs,
               wiresim::RunSink& sink) override {
    for (auto it = runs.rbegin(); it != runs.rend(); ++it) {
      if (sink.stopping()) break;
      seen.push_back(*it);
      sink.accept(*it, wiresim::execute_run(study.runs[*it]));
    }
  }
};

}  // namespace

TEST(Batch, AnotherExecutorGivesTheSameFileAndProgressCountsEveryRunOnce) {
  const fs::path dir = fresh_dir("executor");
  const fs::path study_path = write_study(dir, "exe", kControllers);
  const wiresim::Study study = wiresim::load_study(study_path.string());
  ASSERT_EQ(study.runs.size(), 4u);

  wiresim::BatchOptions o1, o2;
  o1.output = (dir / "omp.h5").string();
  o1.threads = 2;
  o2.output = (dir / "reverse.h5").string();
  std::vector<wiresim::BatchProgress> reports;
  o2.progress = [&](const wiresim::BatchProgress& p) { reports.push_back(p); };
  const auto r1 = wiresim::run_study(study, o1);
  ReverseSerialExecutor reverse;
  const auto r2 = wiresim::run_study(study, o2, reverse);
  ASSERT_EQ(r1.completed, 4);
  ASSERT_EQ(r2.completed, 4);
  EXPECT_EQ(reverse.seen, (std::vector<int>{3, 2, 1, 0}));
  EXPECT_TRUE(same_dump(dump_file(o1.output, kTimingKeys), dump_file(o2.output, kTimingKeys)));

  // One report per executed run, in order, ending at the total; the library printed nothing.
  ASSERT_EQ(reports.size(), 4u);
  for (std::size_t i = 0; i < reports.size(); ++i) {
    EXPECT_EQ(reports[i].done, static_cast<int>(i) + 1);
    EXPECT_EQ(reports[i].total, 4);
    EXPECT_EQ(reports[i].reused, 0);
    EXPECT_GE(reports[i].runs_per_second, 0.0);
  }
  EXPECT_DOUBLE_EQ(reports.back().seconds_left, 0.0);
}

// One float64 column of /summary (integers converted), by name.
std::vector<double> summary_column(const fs::path& file, const char* name) {
  std::vector<double> out;
  const hid_t f = H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) return out;
  const hid_t d = H5Dopen2(f, "summary", H5P_DEFAULT);
  const hid_t mem = H5Tcreate(H5T_COMPOUND, sizeof(double));
  H5Tinsert(mem, name, 0, H5T_NATIVE_DOUBLE);
  const hid_t sp = H5Dget_space(d);
  out.resize(static_cast<std::size_t>(H5Sget_simple_extent_npoints(sp)));
  if (H5Dread(d, mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) < 0) out.clear();
  H5Sclose(sp);
  H5Tclose(mem);
  H5Dclose(d);
  H5Fclose(f);
  return out;
}

// docs/results-format.md: an invalid run (here the engine refuses an exact sgn on the elastic
// plant) has every figure NaN, in its summary, its run attributes and /summary, never the
// accumulators' starting values (min_tension 1e300, trolleys +-1e300, max_tension -1e300,
// metrics 0); the run beside it keeps its figures.
TEST(Batch, InvalidRunsFiguresAreNaN) {
  const fs::path dir = fresh_dir("invalid");
  const fs::path study_path = write_study(
      dir, "invalid", "[[sweep]]\nkey = \"plant.kind\"\nvalues = [\"ideal\", \"elastic\"]\n",
      "\n[controller]\nkind = \"robust\"\nsgn = \"filippov\"\n");
  const wiresim::Study study = wiresim::load_study(study_path.string());
  wiresim::BatchOptions o;
  o.output = (dir / "invalid.h5").string();
  const wiresim::BatchReport rep = wiresim::run_study(study, o);
  ASSERT_EQ(rep.summaries.size(), 2u);
  ASSERT_EQ(rep.summaries[0].status, wiresim::RunStatus::ok) << rep.summaries[0].message;
  ASSERT_EQ(rep.summaries[1].status, wiresim::RunStatus::invalid);
  EXPECT_NE(rep.summaries[1].message.find("relative degree"), std::string::npos);
  const wiresim::StudyFileContents back = wiresim::read_study_file(o.output);
  ASSERT_EQ(back.runs.size(), 2u);
  for (const wiresim::RunSummary* r : {&rep.summaries[1], &back.runs[1]}) {
    const wiresim::Assumptions& a = r->assumptions;
    EXPECT_TRUE(std::isnan(a.min_tension)) << a.min_tension;
    EXPECT_TRUE(std::isnan(a.min_tension_time));
    EXPECT_TRUE(std::isnan(a.worst_condition));
    EXPECT_TRUE(std::isnan(a.worst_bound_ratio));
    EXPECT_TRUE(std::isnan(r->metrics.max_position));
    EXPECT_TRUE(std::isnan(r->metrics.rms_attitude_manoeuvre));
    for (int i = 0; i < 3; ++i) {
      EXPECT_TRUE(std::isnan(a.trolley_min(i)));
      EXPECT_TRUE(std::isnan(a.trolley_max(i)));
      EXPECT_TRUE(std::isnan(a.max_tension(i)));
    }
  }
  for (const char* column :
       {"min_tension", "min_tension_time", "worst_condition", "worst_bound_ratio", "max_position",
        "final_attitude", "trolley_min_1", "trolley_max_3", "max_tension_2"}) {
    const std::vector<double> v = summary_column(o.output, column);
    ASSERT_EQ(v.size(), 2u) << column;
    EXPECT_TRUE(std::isfinite(v[0])) << column << " = " << v[0];
    EXPECT_TRUE(std::isnan(v[1])) << column << " = " << v[1];
  }
}

// Rewrites a file's root attribute `format` (a variable-length string, as the writer makes it).
void set_format_attribute(const fs::path& file, const std::string& format) {
  const hid_t f = H5Fopen(file.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(f, 0) << file;
  ASSERT_GE(H5Adelete(f, "format"), 0);
  const hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, H5T_VARIABLE);
  H5Tset_cset(type, H5T_CSET_UTF8);
  const hid_t space = H5Screate(H5S_SCALAR);
  const hid_t a = H5Acreate2(f, "format", type, space, H5P_DEFAULT, H5P_DEFAULT);
  const char* text = format.c_str();
  EXPECT_GE(H5Awrite(a, type, &text), 0);
  H5Aclose(a);
  H5Sclose(space);
  H5Tclose(type);
  H5Fclose(f);
}

// docs/batch.md: a work directory whose run files are of another results format (an older
// build's) is refused on --resume with the directory, its format and this build's named; its
// run files are kept (not silently re-run). The same directory with this build's format
// resumes.
TEST(Batch, ResumeRefusesAWorkDirectoryOfAnotherResultsFormat) {
  const fs::path dir = fresh_dir("format");
  const fs::path study_path = write_study(dir, "format", kControllers);
  const wiresim::Study study = wiresim::load_study(study_path.string());
  wiresim::BatchOptions o;
  o.output = (dir / "format.h5").string();
  struct FirstTwo final : wiresim::Executor {
    void execute(const wiresim::Study& s, const std::vector<int>& runs,
                 wiresim::RunSink& sink) override {
      for (std::size_t k = 0; k < 2 && k < runs.size(); ++k)
        sink.accept(runs[k], wiresim::execute_run(s.runs[runs[k]]));
    }
  } first_two;
  ASSERT_TRUE(wiresim::run_study(study, o, first_two).interrupted);
  const fs::path work = dir / "format.h5.d";
  const fs::path run1 = work / "run-00001.h5";
  ASSERT_TRUE(fs::exists(run1));
  EXPECT_EQ(std::string(wiresim::run_file_format()), "wiresim-run-3");
  set_format_attribute(run1, "wiresim-run-2");
  o.resume = true;
  try {
    wiresim::plan_study(study, o);
    ADD_FAILURE() << "a work directory of results format wiresim-run-2 must be refused";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(work.string()), std::string::npos) << m;
    EXPECT_NE(m.find("'wiresim-run-2'"), std::string::npos) << m;
    EXPECT_NE(m.find("'wiresim-run-3'"), std::string::npos) << m;
    EXPECT_NE(m.find("run-00001.h5"), std::string::npos) << m;
  }
  EXPECT_TRUE(fs::exists(run1));  // kept, not removed as unreadable
  // and through the CLI: exit 2 with the same message
  const wiresim::testing::CliResult cli =
      wiresim::testing::run_cli({"run", study_path.string(), "-o", o.output, "--resume", "-q"});
  EXPECT_EQ(cli.code, 2) << cli.out << cli.err;
  EXPECT_NE(cli.err.find("results format 'wiresim-run-2'"), std::string::npos) << cli.err;
  // this build's format again: the resume reuses both runs
  set_format_attribute(run1, "wiresim-run-3");
  EXPECT_EQ(wiresim::plan_study(study, o).reused, 2);
}

TEST(Batch, PlanningOnResumeListsOnlyTheRunsWithoutARunFile) {
  const fs::path dir = fresh_dir("plan");
  const fs::path study_path = write_study(dir, "plan", kControllers);
  const wiresim::Study study = wiresim::load_study(study_path.string());
  wiresim::BatchOptions o;
  o.output = (dir / "plan.h5").string();
  // Stop after two runs: an executor that executes only the first two planned runs.
  struct FirstTwo final : wiresim::Executor {
    void execute(const wiresim::Study& s, const std::vector<int>& runs,
                 wiresim::RunSink& sink) override {
      for (std::size_t k = 0; k < 2 && k < runs.size(); ++k)
        sink.accept(runs[k], wiresim::execute_run(s.runs[runs[k]]));
    }
  } first_two;
  const auto partial = wiresim::run_study(study, o, first_two);
  EXPECT_TRUE(partial.interrupted);
  EXPECT_EQ(partial.completed, 2);

  o.resume = true;
  {
    const wiresim::BatchPlan plan = wiresim::plan_study(study, o);
    EXPECT_EQ(plan.reused, 2);
    EXPECT_EQ(plan.todo, (std::vector<int>{2, 3}));
    ASSERT_TRUE(plan.summaries[0].has_value());
    EXPECT_EQ(plan.summaries[0]->id, "run-00000");
    EXPECT_FALSE(plan.summaries[2].has_value());
    // A plan holds the output's lock until it is destroyed: planning again is refused.
    EXPECT_THROW(wiresim::plan_study(study, o), std::runtime_error);
  }

  // Sharding is planning too: shard 1/2 of the same study owns runs 1 and 3 (3 still to do).
  o.shard_index = 1;
  o.shard_count = 2;
  EXPECT_EQ(wiresim::plan_study(study, o).todo, (std::vector<int>{3}));
}
