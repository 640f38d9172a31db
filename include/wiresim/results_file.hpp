// HDF5 result files (C API only; every call from one thread at a time).
//
// Crash safety: a study writes each completed run to its own small HDF5 file inside a work
// directory (written as NAME.part, closed, then renamed atomically), and lists it in a
// manifest. The study file that users open is assembled from those run files at the end
// (again written as .part and renamed). A study killed at any moment leaves only closed,
// readable run files; `--resume` assembles from them and runs only what is missing.
#pragma once

#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "wiresim/results.hpp"
#include "wiresim/study.hpp"

namespace wiresim {

/// Provenance stored as attributes on the study file's root group.
struct Provenance {
  std::string study_path;
  std::string study_text;      ///< the study file's text, verbatim
  std::string study_hash;      ///< hex FNV-1a 64 of study_text: resume refuses another study
  std::string engine_version;  ///< kVersion
  std::string git_revision;    ///< kGitRevision
  std::string created;         ///< ISO 8601 UTC
  std::string command_line;
};

Provenance make_provenance(const Study& study, const std::string& command_line);

/// Writes one completed run (its resolved parameters, summary, events and time series) to
/// `path` atomically: `path + ".part"`, closed, renamed. Throws std::runtime_error on failure.
void write_run_file(const std::string& path, const RunSpec& spec, const RunResult& result,
                    const Provenance& provenance);

/// Syncs and renames run files left as `PATH.part` (closed and complete) by
/// StudyFileAssembler::write_run: every file's data reach the disk (fdatasync) before any is
/// renamed to PATH, and each directory is synced once after the renames. One call for many
/// files costs about one journal commit, where write_run_file costs two per file. Throws
/// std::runtime_error naming a file that cannot be renamed, or passes on what `renamed` throws
/// (the renames done before are synced; the later files stay PATH.part). `renamed`, when given,
/// is called with each path's index right after its rename (the batch's manifest lines: a kill
/// can then leave at most one renamed file unlisted).
void commit_run_files(const std::vector<std::string>& paths,
                      const std::function<void(std::size_t)>& renamed = {});

/// Starts the writeback of `path`'s dirty pages to the disk without waiting for it
/// (sync_file_range, SYNC_FILE_RANGE_WRITE; best effort: a missing file or a file system without
/// it is ignored; it can block while the device's queue is full). The batch runner's syncer
/// calls it on the study file being assembled every 8 MB the file grows, so that its final
/// fsync finds little left to write.
void start_writeback(const std::string& path);

/// The results format of the run files this build writes (the root attribute `format`).
const char* run_file_format();

/// A run file written in another results format than run_file_format() (by another build):
/// its runs cannot be mixed with this build's in one study file (docs/batch.md).
class RunFormatError : public std::runtime_error {
 public:
  RunFormatError(const std::string& file, std::string found)
      : std::runtime_error("run file '" + file + "' is in results format '" + found +
                           "', this build writes '" + run_file_format() + "'"),
        found_(std::move(found)) {}
  const std::string& found() const { return found_; }

 private:
  std::string found_;
};

/// Reads back the summary of a run file (for resume and for assembling the summary table).
/// Throws RunFormatError for a run file of another results format, std::runtime_error for one
/// that cannot be read.
RunSummary read_run_summary(const std::string& path);

/// What `wiresim inspect` shows of a study file: its provenance and every run's summary (in
/// run order) with its swept values. Throws std::runtime_error naming the file.
struct StudyFileContents {
  Provenance provenance;
  std::string format;
  std::vector<RunSummary> runs;
  std::vector<std::vector<std::pair<std::string, std::string>>> swept;
};
StudyFileContents read_study_file(const std::string& path);

/// /summary of a study file as CSV (RFC 4180, CRLF line ends): a header of the column names,
/// one line per run; floats with 17 significant digits (they read back exactly), `nan` and
/// `inf` as such, strings quoted when they hold a comma, a quote or a line break. Any column
/// the table has is written. Throws std::runtime_error naming the file.
std::string summary_csv(const std::string& path);

/// What verify_results_file() found: every dataset read in full, every attribute read.
struct FileCheck {
  long datasets = 0;
  long attributes = 0;
  unsigned long long bytes = 0;       ///< dataset data read (in memory, decompressed)
  std::vector<std::string> problems;  ///< one per unreadable object or block, naming its path
  bool ok() const { return problems.empty(); }
};
/// Reads every dataset (all its rows, so every compressed chunk is inflated) and every
/// attribute of a results file, and checks that a study file's run_count, /runs and /summary
/// agree. Damage is reported in `problems`, not thrown; only a file that cannot be opened
/// throws std::runtime_error.
FileCheck verify_results_file(const std::string& path);

/// The study file assembled run by run while a study runs (so no serial tail at the end): it
/// is `output + ".part"` until finish() commits it; destroyed unfinished, the .part is removed.
class StudyFileAssembler {
 public:
  StudyFileAssembler(const std::string& output, const Provenance& provenance);
  ~StudyFileAssembler();
  StudyFileAssembler(const StudyFileAssembler&) = delete;
  StudyFileAssembler& operator=(const StudyFileAssembler&) = delete;
  /// Copies the run group of a (closed) run file into the study file.
  void add_run(const std::string& run_file);
  /// Writes the run file `run_file` as write_run_file does, but leaves it closed as
  /// `run_file + ".part"` for commit_run_files(), and copies its run group into the study file
  /// from the still-open run file (one file opened per run instead of two). Sets
  /// `run_file_written` once the .part is complete and closed: a copy that fails (no space for
  /// the study file) throws after that, so the run file is not lost.
  void write_run(const std::string& run_file, const RunSpec& spec, const RunResult& result,
                 bool& run_file_written);
  /// Writes /summary (in the study's run order) and the root attributes; renames into place.
  void finish(const Study& study);

  struct Impl;  ///< results_file.cpp

 private:
  std::unique_ptr<Impl> impl_;
};

/// Assembles the study file at `output` from run files (in run order): root attributes from
/// `provenance`, one group /runs/<id> per run (copied whole from its run file), and the
/// table /summary with one row per run. Written as `output + ".part"` and renamed.
void assemble_study_file(const std::string& output, const Study& study,
                         const std::vector<std::string>& run_files, const Provenance& provenance);

/// A small HDF5 report (the tuner's): string and real attributes, 1-D datasets of reals and
/// strings, in groups one level below the root ("" is the root). Written as PATH.part and
/// renamed by commit(); every HDF5 call is checked and made under the library's HDF5 lock, like
/// every other file this library writes. Destroyed uncommitted, the .part is removed.
class ReportFile {
 public:
  explicit ReportFile(const std::string& path);
  ~ReportFile();
  ReportFile(const ReportFile&) = delete;
  ReportFile& operator=(const ReportFile&) = delete;
  void attribute(const std::string& group, const std::string& name, const std::string& value);
  void attribute(const std::string& group, const std::string& name, double value);
  void reals(const std::string& group, const std::string& name, const std::vector<double>& v);
  void strings(const std::string& group, const std::string& name,
               const std::vector<std::string>& v);
  void commit();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace wiresim
