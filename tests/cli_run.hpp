// Running the built `wiresim` executable (WIRESIM_BINARY) from a test: the one place for CLI
// tests. run_cli: no shell, the arguments reach the program exactly as given (a key of a
// megabyte, quotes, an empty argument), stdout and stderr are kept apart, and a time limit kills
// a program that blocks (SIGALRM survives exec). run_shell: a shell command line (cd, quoting,
// redirections written by the test), with stderr merged into stdout or kept apart.
#pragma once

#include <fcntl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace wiresim::testing {

struct CliResult {
  int code = -1;    ///< the exit status, or 128 + the signal that ended the program
  std::string out;  ///< stdout
  std::string err;  ///< stderr
  double seconds = 0.0;
};

struct CliOptions {
  std::filesystem::path cwd;  ///< working directory of the program ("" : the test's)
  rlim_t fsize = 0;           ///< > 0: RLIMIT_FSIZE in bytes (a full disk without a mount)
  unsigned timeout = 120;     ///< s; the program is killed by SIGALRM after this long
};

namespace detail {
inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}
}  // namespace detail

/// Runs `wiresim ARGS...` and returns its exit code, stdout and stderr.
inline CliResult run_cli(const std::vector<std::string>& args, const CliOptions& opt = {}) {
  namespace fs = std::filesystem;
  static int n = 0;
  const fs::path dir = fs::temp_directory_path() / ("wiresim_cli_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path o = dir / (std::to_string(n) + ".out");
  const fs::path e = dir / (std::to_string(n++) + ".err");
  std::vector<std::string> full = {WIRESIM_BINARY};
  full.insert(full.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : full) argv.push_back(a.data());
  argv.push_back(nullptr);
  const auto t0 = std::chrono::steady_clock::now();
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int fo = ::open(o.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int fe = ::open(e.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int fi = ::open("/dev/null", O_RDONLY);
    ::dup2(fo, 1);
    ::dup2(fe, 2);
    ::dup2(fi, 0);
    if (!opt.cwd.empty() && ::chdir(opt.cwd.c_str()) != 0) _exit(126);
    if (opt.fsize > 0) {
      const rlimit r{opt.fsize, opt.fsize};
      ::setrlimit(RLIMIT_FSIZE, &r);
    }
    std::signal(SIGALRM, SIG_DFL);
    if (opt.timeout > 0) ::alarm(opt.timeout);
    ::execv(argv[0], argv.data());
    _exit(127);
  }
  int st = 0;
  while (::waitpid(pid, &st, 0) < 0 && errno == EINTR) {
  }
  CliResult r;
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
  r.out = detail::slurp(o);
  r.err = detail::slurp(e);
  fs::remove(o);
  fs::remove(e);
  return r;
}

/// Runs a shell command line; `merge_stderr`: stderr is appended to `out` as the program wrote
/// it (2>&1), else it is kept apart in `err`. `code` is the exit status, -1 if the command did
/// not exit normally.
inline CliResult run_shell(const std::string& command, bool merge_stderr = true) {
  namespace fs = std::filesystem;
  static int n = 0;
  const fs::path err = fs::temp_directory_path() /
                       ("wiresim_sh_" + std::to_string(::getpid()) + "_" + std::to_string(n++));
  const std::string cmd = command + (merge_stderr ? " 2>&1" : " 2>'" + err.string() + "'");
  CliResult r;
  const auto t0 = std::chrono::steady_clock::now();
  FILE* p = ::popen(cmd.c_str(), "r");
  if (p == nullptr) return r;
  char buf[4096];
  std::size_t got = 0;
  while ((got = std::fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, got);
  const int st = ::pclose(p);
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  if (!merge_stderr) {
    r.err = detail::slurp(err);
    fs::remove(err);
  }
  return r;
}

/// `wiresim ARGS` through the shell (ARGS as one command-line string).
inline CliResult run_wiresim(const std::string& args, bool merge_stderr = true) {
  return run_shell(std::string("'") + WIRESIM_BINARY + "' " + args, merge_stderr);
}

inline bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

}  // namespace wiresim::testing
