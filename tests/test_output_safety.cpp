// Never lose or overwrite a result (issue 10, "Never lose or overwrite a result by a slip" and
// defects 1, 2, 3 and 8): the output lock, an existing output refused unless --force, -o
// checked before any run, study names that stay plain file names, --resume on a finished
// study, a full disk (RLIMIT_FSIZE), a kill during the cleanup.
//
// The CLI tests run the real `wiresim` executable (WIRESIM_BINARY) as a child process and
// check its exit code and message.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/file.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "wiresim/batch.hpp"
#include "wiresim/results_file.hpp"
#include "wiresim/study.hpp"
#include "scratch_dir.hpp"

namespace {

namespace fs = std::filesystem;

fs::path fresh_dir(const std::string& name) {
  return wiresim::testing::scratch_dir("wiresim_test_safety", name);
}

std::string read_text(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// A small study (2 s, paper geometry, gait loads) with `runs` body weights.
fs::path write_study(const fs::path& dir, const std::string& name, int runs,
                     const std::string& study_name = "") {
  std::ostringstream t;
  t << "[study]\nname = \"" << (study_name.empty() ? name : study_name) << "\"\n\n"
    << "[geometry]\nfile = \"" << WIRESIM_SOURCE_DIR << "/data/paper_rails.toml\"\n\n"
    << "[reference]\nstart = [0.5, 1.0, 1.0, 0.0, 0.0, 0.0]\n"
    << "goal = [1.0, 1.5, 1.0, 0.02, 0.05, 0.1]\nduration = 2.0\n\n"
    << "[loads]\nmodel = \"gait\"\nbody_weight = 800.0\ncadence = 1.8\nlevel = 0.5\n\n"
    << "[solver]\nhorizon = 2.0\n\n"
    << "[output]\ninterval = 0.02\n\n";
  if (runs > 1)
    t << "[[sweep]]\nkey = \"loads.body_weight\"\nrange = [500.0, 900.0, " << runs << "]\n";
  const fs::path p = dir / (name + ".toml");
  std::ofstream(p) << t.str();
  return p;
}

struct Result {
  int code = -1;
  std::string out, err;
};

// Runs the CLI with its stdout/stderr in files under `dir`; `fsize` > 0 sets RLIMIT_FSIZE
// (bytes) in the child, which makes write() past that size fail with EFBIG: a full disk
// without a mount.
Result cli(const fs::path& dir, const std::vector<std::string>& args, rlim_t fsize = 0,
           const fs::path& cwd = {}) {
  static int n = 0;
  const fs::path o = dir / ("cli" + std::to_string(n) + ".out");
  const fs::path e = dir / ("cli" + std::to_string(n++) + ".err");
  std::vector<std::string> full = {WIRESIM_BINARY};
  full.insert(full.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : full) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = fork();
  if (pid == 0) {
    const int fo = ::open(o.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int fe = ::open(e.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fo, 1);
    ::dup2(fe, 2);
    if (!cwd.empty() && ::chdir(cwd.c_str()) != 0) _exit(126);
    if (fsize > 0) {
      const rlimit r{fsize, fsize};
      setrlimit(RLIMIT_FSIZE, &r);
    }
    execv(argv[0], argv.data());
    _exit(127);
  }
  int st = 0;
  while (waitpid(pid, &st, 0) < 0 && errno == EINTR) {
  }
  Result r;
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
  r.out = read_text(o);
  r.err = read_text(e);
  return r;
}

bool contains(const std::string& s, const std::string& what) {
  return s.find(what) != std::string::npos;
}

std::vector<std::string> listing(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    names.push_back(fs::relative(e.path(), dir).string());
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace

// Defect 1: the lock is taken before any file is touched. The test holds the lock itself, as a
// first process writing the study would, with that process's OUTPUT.part and work directory.
TEST(OutputSafety, ALockedOutputIsRefusedBeforeAnyFileIsTouched) {
  const fs::path dir = fresh_dir("locked");
  const fs::path study = write_study(dir, "locked", 2);
  const fs::path out_dir = dir / "out";
  fs::create_directories(out_dir / "o.h5.d");
  const fs::path out = out_dir / "o.h5";
  std::ofstream(out_dir / "o.h5.part") << "the first process's study file, being assembled";
  std::ofstream(out_dir / "o.h5.d" / "run-00000.h5.part") << "a run file being written";

  const int fd = ::open(wiresim::lock_file(out.string()).c_str(), O_RDWR | O_CREAT, 0644);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::flock(fd, LOCK_EX | LOCK_NB), 0);
  ASSERT_EQ(::pwrite(fd, "4242\n", 5, 0), 5);
  const auto before = listing(out_dir);

  for (const std::vector<std::string>& extra :
       {std::vector<std::string>{}, {"--resume"}, {"--force"}, {"--resume", "--force"}}) {
    std::vector<std::string> args = {"run", study.string(), "-o", out.string(), "-q"};
    args.insert(args.end(), extra.begin(), extra.end());
    const Result r = cli(dir, args);
    EXPECT_EQ(r.code, 2) << r.err;
    EXPECT_TRUE(contains(r.err, "is being written by another process (pid 4242)")) << r.err;
    EXPECT_TRUE(contains(r.err, "o.h5.lock")) << r.err;
    EXPECT_EQ(listing(out_dir), before);
    EXPECT_EQ(read_text(out_dir / "o.h5.part"), "the first process's study file, being assembled");
    EXPECT_EQ(read_text(out_dir / "o.h5.d" / "run-00000.h5.part"), "a run file being written");
  }
  // In-process too: a second OutputLock on the same output throws while the first is held.
  EXPECT_THROW(wiresim::OutputLock second(out.string()), std::runtime_error);

  // Once the lock is released the study runs, and the lock file is gone afterwards.
  ::close(fd);
  fs::remove(out_dir / "o.h5.part");
  fs::remove_all(out_dir / "o.h5.d");
  const Result ok = cli(dir, {"run", study.string(), "-o", out.string(), "-q"});
  ASSERT_EQ(ok.code, 0) << ok.err;
  EXPECT_EQ(wiresim::read_study_file(out.string()).runs.size(), 2u);
  EXPECT_FALSE(fs::exists(wiresim::lock_file(out.string())));
  {
    wiresim::OutputLock a(out.string());  // free again, and exclusive
    EXPECT_THROW(wiresim::OutputLock b(out.string()), std::runtime_error);
  }
  EXPECT_NO_THROW(wiresim::OutputLock c(out.string()));
}

// Defect 3: an existing output, even one that is not HDF5, is refused unless --force.
TEST(OutputSafety, AnExistingOutputIsRefusedUnlessForce) {
  const fs::path dir = fresh_dir("existing");
  const fs::path study = write_study(dir, "existing", 1);
  const fs::path out = dir / "o.h5";
  std::ofstream(out) << "my thesis";
  const Result r = cli(dir, {"run", study.string(), "-o", out.string(), "-q"});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(contains(r.err, "'" + out.string() + "' exists: refusing to replace it")) << r.err;
  EXPECT_TRUE(contains(r.err, "--force")) << r.err;
  EXPECT_EQ(read_text(out), "my thesis");
  EXPECT_FALSE(fs::exists(wiresim::work_directory(out.string())));
  EXPECT_FALSE(fs::exists(wiresim::lock_file(out.string())));
  // --resume does not replace a file that is not this study's either.
  const Result rr = cli(dir, {"run", study.string(), "-o", out.string(), "-q", "--resume"});
  EXPECT_EQ(rr.code, 2);
  EXPECT_TRUE(contains(rr.err, "is not a finished file of this study")) << rr.err;
  EXPECT_EQ(read_text(out), "my thesis");

  const Result f = cli(dir, {"run", study.string(), "-o", out.string(), "-q", "--force"});
  ASSERT_EQ(f.code, 0) << f.err;
  EXPECT_EQ(wiresim::read_study_file(out.string()).runs.size(), 1u);
}

// Defect 3: -o is checked before the study is loaded or run.
TEST(OutputSafety, BadOutputLocationsAreRefusedBeforeAnyRun) {
  const fs::path dir = fresh_dir("location");
  const fs::path study = write_study(dir, "location", 2);
  std::ofstream(dir / "afile") << "x";
  fs::create_directories(dir / "adir");
  struct Case {
    std::string output, message;
  };
  const std::vector<Case> cases = {
      {"", "the output path is empty"},
      {".", "'.' is a directory"},
      {"/", "'/' names a directory"},
      {(dir / "adir").string(), "is a directory: give a file name in it"},
      {(dir / "adir").string() + "/", "names a directory"},
      {(dir / "afile" / "o.h5").string(), "'" + (dir / "afile").string() + "' is not a directory"},
      {(dir / "afile" / "deeper" / "o.h5").string(), "is not a directory"},
      {"/proc/wiresim-test/o.h5", "cannot create the directory '/proc/wiresim-test'"},
  };
  for (const Case& c : cases) {
    const auto t0 = std::chrono::steady_clock::now();
    const Result r = cli(dir, {"run", study.string(), "-o", c.output, "-q"}, 0, dir);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(r.code, 2) << c.output << ": " << r.err;
    EXPECT_TRUE(contains(r.err, c.message)) << c.output << ": " << r.err;
    EXPECT_LT(s, 2.0) << c.output << ": refused only after running";
  }
  // Nothing was written anywhere: no results/, no work directory, no lock file.
  EXPECT_FALSE(fs::exists(dir / "results"));
  EXPECT_FALSE(fs::exists(dir / "adir.d"));
  EXPECT_TRUE(fs::is_empty(dir / "adir"));
  // The library refuses the same way.
  EXPECT_THROW(wiresim::check_output_location(""), std::runtime_error);
  EXPECT_THROW(wiresim::check_output_location("/"), std::runtime_error);
  EXPECT_NO_THROW(wiresim::check_output_location((dir / "new" / "o.h5").string()));
  EXPECT_TRUE(fs::is_directory(dir / "new"));
}

// Defects 3 and 8: study.name names results/NAME.h5, so it must stay a plain file name there.
TEST(OutputSafety, StudyNamesThatEscapeResultsOrHideCharactersAreRefused) {
  const fs::path dir = fresh_dir("names");
  struct Case {
    std::string name, message;
  };
  const std::vector<Case> cases = {
      {"../../escaped", "must be a plain file name"},
      {"a/b", "must be a plain file name"},
      {"..", "must not start with '.'"},
      {".hidden", "must not start with '.'"},
      {"evil\xE2\x80\xAEtxt.h5", "U+202E"},  // right-to-left override
      {"zero\xE2\x80\x8Bwidth", "U+200B"},   // zero-width space
      {"bom\xEF\xBB\xBF", "U+FEFF"},
      {"tab\\tname", "U+0009"},  // TOML escape: a real tab
  };
  for (const Case& c : cases) {
    const fs::path study = write_study(dir, "s", 1, c.name);
    try {
      wiresim::load_study(study.string());
      ADD_FAILURE() << c.name << " was accepted";
    } catch (const wiresim::StudyError& e) {
      EXPECT_EQ(e.key(), "study.name") << e.what();
      EXPECT_EQ(e.line(), 2) << e.what();
      EXPECT_TRUE(contains(e.what(), c.message)) << c.name << ": " << e.what();
    }
    const Result r = cli(dir, {"run", study.string(), "-q"}, 0, dir);
    EXPECT_EQ(r.code, 2) << r.err;
    EXPECT_TRUE(contains(r.err, "study.name")) << r.err;
  }
  EXPECT_FALSE(fs::exists(dir / "results"));
  EXPECT_FALSE(fs::exists(dir.parent_path() / "escaped.h5"));
  // Non-ASCII letters are fine.
  const fs::path ok = write_study(dir, "s", 1, "Gangstudie-\xC3\xA4\xC3\xB6");
  EXPECT_EQ(wiresim::load_study(ok.string()).name, "Gangstudie-\xC3\xA4\xC3\xB6");
}

// "--resume on a finished study is a no-op that says so", and defect 8: a kill during the
// cleanup (after the study file was renamed into place) does not make --resume rerun runs.
TEST(OutputSafety, ResumeOnAFinishedStudyIsANoOpEvenAfterAKillDuringCleanup) {
  const fs::path dir = fresh_dir("finished");
  const fs::path study = write_study(dir, "finished", 2);
  const fs::path out = dir / "o.h5";
  ASSERT_EQ(cli(dir, {"run", study.string(), "-o", out.string(), "-q"}).code, 0);
  const std::string bytes = read_text(out);
  const auto mtime = fs::last_write_time(out);
  const Result r = cli(dir, {"run", study.string(), "-o", out.string(), "-q", "--resume"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(contains(r.out, out.string() + " is already finished (2 runs of this study); "
                                             "nothing to do"))
      << r.out;
  EXPECT_EQ(read_text(out), bytes);
  EXPECT_EQ(fs::last_write_time(out), mtime);

  // A kill right after the rename: the output is complete and the whole work directory
  // (study.hash, both run files) is still there. Built from two shards of the same study.
  const fs::path out2 = dir / "o2.h5";
  ASSERT_EQ(cli(dir, {"run", study.string(), "-o", out2.string(), "-q", "--shard", "0/2"}).code, 0);
  ASSERT_EQ(
      cli(dir, {"run", study.string(), "-o", out2.string(), "-q", "--shard", "1/2", "--resume"})
          .code,
      0);
  EXPECT_FALSE(fs::exists(wiresim::lock_file(out2.string())));
  const fs::path work2 = wiresim::work_directory(out2.string());
  ASSERT_TRUE(fs::exists(work2 / "study.hash"));
  ASSERT_TRUE(fs::exists(work2 / "run-00001.h5"));
  fs::copy_file(out, out2);
  // ... and a kill inside an earlier removal: OUTPUT.d.removing without study.hash.
  fs::create_directories(work2.string() + ".removing");
  fs::copy_file(work2 / "run-00000.h5", work2.string() + ".removing/run-00000.h5");
  const Result r2 = cli(dir, {"run", study.string(), "-o", out2.string(), "-q", "--resume"});
  EXPECT_EQ(r2.code, 0) << r2.err;
  EXPECT_TRUE(contains(r2.out, "is already finished")) << r2.out;
  EXPECT_FALSE(contains(r2.out, "runs (")) << "runs were run again:\n" << r2.out;
  EXPECT_EQ(read_text(out2), bytes);
  EXPECT_FALSE(fs::exists(work2));
  EXPECT_FALSE(fs::exists(work2.string() + ".removing"));
  // A normal finish leaves neither behind.
  EXPECT_FALSE(fs::exists(wiresim::work_directory(out.string())));
  EXPECT_FALSE(fs::exists(wiresim::work_directory(out.string()) + ".removing"));
}

// Defect 2: a full disk (RLIMIT_FSIZE: no file may grow past the limit) exits 2 naming the
// file and the errno, keeps every completed run file, and --resume finishes once there is
// space, to the same runs as an unconstrained study.
TEST(OutputSafety, AFullDiskExitsTwoKeepsRunFilesAndResumeFinishes) {
  const fs::path dir = fresh_dir("full");
  const fs::path study = write_study(dir, "full", 4);
  const fs::path ref = dir / "ref.h5";
  ASSERT_EQ(cli(dir, {"run", study.string(), "-o", ref.string(), "-q", "-j", "1"}).code, 0);
  const fs::path out = dir / "o.h5";
  const fs::path work = wiresim::work_directory(out.string());
  // The largest run file fits, the assembled study file (about 4 run files) does not.
  const auto run_size = fs::file_size(ref) / 4;
  const Result r =
      cli(dir, {"run", study.string(), "-o", out.string(), "-q", "-j", "1"}, run_size * 2);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_TRUE(contains(r.err, "o.h5")) << r.err;
  EXPECT_TRUE(contains(r.err, std::strerror(EFBIG))) << r.err;
  EXPECT_FALSE(fs::exists(out));
  int kept = 0;
  for (int i = 0; i < 4; ++i) {
    const fs::path f = work / ("run-0000" + std::to_string(i) + ".h5");
    if (fs::exists(f)) {
      EXPECT_NO_THROW(wiresim::read_run_summary(f.string())) << f;
      ++kept;
    }
  }
  EXPECT_GE(kept, 1);
  const Result again = cli(dir, {"run", study.string(), "-o", out.string(), "-q", "--resume"});
  ASSERT_EQ(again.code, 0) << again.err;
  EXPECT_TRUE(contains(again.out, "4 runs (" + std::to_string(kept) + " reused)")) << again.out;
  const auto a = wiresim::read_study_file(ref.string());
  const auto b = wiresim::read_study_file(out.string());
  ASSERT_EQ(b.runs.size(), 4u);
  for (int i = 0; i < 4; ++i)
    EXPECT_EQ(a.runs[i].metrics.rms_position, b.runs[i].metrics.rms_position) << i;
}
