#include "wiresim/work_dir.hpp"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <thread>
#include <vector>

namespace wiresim {

namespace fs = std::filesystem;

namespace {

std::atomic<unsigned> g_part_counter{0};

std::string read_first_line(const std::string& path) {
  std::ifstream f(path);
  std::string line;
  std::getline(f, line);
  return line;
}

// Writes `text` to a private file and links it to `path`. Returns false if `path` existed.
bool publish_once(const std::string& path, const std::string& text) {
  const std::string part = private_part_name(path);
  {
    std::ofstream f(part, std::ios::binary | std::ios::trunc);
    f << text;
    f.flush();
    if (!f) throw std::runtime_error("cannot write " + part);
  }
  const int rc = ::link(part.c_str(), path.c_str());
  const int err = errno;
  fs::remove(part);
  if (rc == 0) return true;
  if (err == EEXIST) return false;
  throw std::runtime_error("cannot create " + path + ": " + std::strerror(err));
}

}  // namespace

std::string private_part_name(const std::string& path) {
  char host[256] = "host";
  gethostname(host, sizeof host - 1);
  host[sizeof host - 1] = '\0';
  return path + ".part." + host + "." + std::to_string(getpid()) + "." +
         std::to_string(g_part_counter++);
}

bool prepare_work_directory(const std::string& dir, const std::string& study_text,
                            const std::string& hash, bool resume) {
  const std::string hash_file = dir + "/study.hash";
  // study.hash is published before any run starts, so a work directory without it holds no
  // run file (one killed right after it was created): it is simply taken over.
  if (fs::exists(hash_file)) {
    const std::string old = read_first_line(hash_file);
    if (!resume)
      throw std::runtime_error(dir +
                               " exists (an interrupted run of a study?): pass --resume to "
                               "finish it, or remove it to start again");
    if (old != hash)
      throw std::runtime_error(dir + " belongs to another study (hash " + old + ", this study " +
                               hash + "): remove it to start again");
    return false;
  }
  fs::create_directories(dir);  // no error if another process just made it
  publish_once(dir + "/study.toml", study_text);
  if (publish_once(hash_file, hash + "\n")) return true;
  // Another process published it between our check and our link: it must be this study's.
  const std::string old = read_first_line(hash_file);
  if (old != hash)
    throw std::runtime_error(dir + " belongs to another study (hash " + old + ", this study " +
                             hash + "): remove it to start again");
  return false;
}

// Unlinks from up to 16 threads: on a file system that discards freed blocks online (ext4
// -o discard, as here) an unlink of a synced run file waits about 3 ms, and the waits overlap
// (300 synced 88 kB files: 2.6 ms per unlink from one thread, 0.25 ms from 16;
// docs/performance.md).
void remove_work_directory(const std::string& dir) {
  std::vector<fs::path> files;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec))
    if (it->is_regular_file(ec)) files.push_back(it->path());
  const std::size_t n = std::min<std::size_t>(16, files.size() / 8);
  std::vector<std::thread> pool;
  for (std::size_t k = 0; k < n; ++k)
    pool.emplace_back([&files, k, n] {
      for (std::size_t i = k; i < files.size(); i += n) ::unlink(files[i].c_str());
    });
  for (auto& t : pool) t.join();
  fs::remove_all(dir);
}

}  // namespace wiresim
