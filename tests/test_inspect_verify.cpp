// `wiresim inspect --csv` (/summary as CSV, every column, floats that read back exactly) and
// `wiresim inspect --verify` (every dataset read, so a corrupted chunk is found: issue 10,
// defect 1), end to end with the built binary and through the library.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "cli_run.hpp"
#include "wiresim/results_file.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/study.hpp"

namespace wiresim {
namespace {

namespace fs = std::filesystem;

struct Output {
  int status = -1;
  std::string out;  // stdout
  std::string err;  // stderr
};

Output run_cli(const std::string& args) {
  const wiresim::testing::CliResult r = wiresim::testing::run_wiresim(args, false);
  Output o;
  o.status = r.code;
  o.out = r.out;
  o.err = r.err;
  return o;
}

/// A fresh directory per test with a two-run study file (adaptive, robust; 0.5 s), removed
/// afterwards.
class StudyDir {
 public:
  StudyDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = fs::temp_directory_path() /
            ("wiresim-iv-" + std::to_string(::getpid()) + "-" + info->name());
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~StudyDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

  /// Runs the two-run study with the CLI; returns the result file. `long_series`: 1.5 s at a
  /// 1 ms output interval (e: 1501 x 6 doubles, 72 kB, stored deflated) instead of 0.5 s at
  /// the default 10 ms (51 rows, stored as one checksummed chunk: results-format.md).
  std::string run_study(bool long_series = false) const {
    std::ofstream(file("two.toml"))
        << "[study]\nname = \"two\"\n[reference]\nstart = [0.5, 1, 1, 0, 0, 0]\n"
           "goal = [0.7, 1.2, 1, 0, 0, 0.1]\nduration = 0.5\n[solver]\nhorizon = "
        << (long_series ? "1.5\n[output]\ninterval = 0.001\n" : "0.5\n")
        << "[[sweep]]\nkey = \"controller.kind\"\nvalues = [\"adaptive\", \"robust\"]\n";
    const std::string out = file("two.h5");
    const Output r = run_cli("run " + file("two.toml") + " -o " + out + " -q -j 1");
    EXPECT_EQ(r.status, 0) << r.out << r.err;
    return out;
  }

 private:
  fs::path path_;
};

/// Splits CSV text (RFC 4180: quoted fields may hold commas, quotes and line breaks) into rows.
std::vector<std::vector<std::string>> parse_csv(const std::string& text) {
  std::vector<std::vector<std::string>> rows(1);
  std::string field;
  bool quoted = false, in_quotes = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_quotes) {
      if (c == '"' && i + 1 < text.size() && text[i + 1] == '"') {
        field += '"';
        ++i;
      } else if (c == '"') {
        in_quotes = false;
      } else {
        field += c;
      }
    } else if (c == '"' && field.empty() && !quoted) {
      in_quotes = quoted = true;
    } else if (c == ',') {
      rows.back().push_back(field);
      field.clear();
      quoted = false;
    } else if (c == '\r' && i + 1 < text.size() && text[i + 1] == '\n') {
      rows.back().push_back(field);
      field.clear();
      quoted = false;
      rows.emplace_back();
      ++i;
    } else {
      field += c;
    }
  }
  if (rows.back().empty() && field.empty()) rows.pop_back();
  return rows;
}

std::size_t column(const std::vector<std::string>& header, const std::string& name) {
  for (std::size_t i = 0; i < header.size(); ++i)
    if (header[i] == name) return i;
  ADD_FAILURE() << "no column " << name;
  return 0;
}

/// The names of /summary's columns, in order, read with the HDF5 C API.
std::vector<std::string> summary_columns(const std::string& path) {
  std::vector<std::string> names;
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  const hid_t set = H5Dopen2(file, "summary", H5P_DEFAULT);
  const hid_t type = H5Dget_type(set);
  for (int i = 0; i < H5Tget_nmembers(type); ++i) {
    char* name = H5Tget_member_name(type, static_cast<unsigned>(i));
    names.emplace_back(name);
    H5free_memory(name);
  }
  H5Tclose(type);
  H5Dclose(set);
  H5Fclose(file);
  return names;
}

herr_t count_dataset(hid_t, const char*, const H5O_info_t* info, void* data) {
  if (info->type == H5O_TYPE_DATASET) ++*static_cast<long*>(data);
  return 0;
}

long count_datasets(const std::string& path) {
  long n = 0;
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  H5Ovisit(file, H5_INDEX_NAME, H5_ITER_INC, count_dataset, &n);
  H5Fclose(file);
  return n;
}

/// Overwrites 16 bytes in the middle of the first chunk of dataset `name` (deflated, or
/// checksummed for a small series): the damage a concurrent writer did in issue 10, defect 1.
void corrupt_first_chunk(const std::string& path, const char* name) {
  haddr_t address = 0;
  hsize_t size = 0;
  {
    const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    const hid_t set = H5Dopen2(file, name, H5P_DEFAULT);
    hsize_t offset[2] = {0, 0};
    unsigned mask = 0;
    const hid_t space = H5Dget_space(set);
    const herr_t status = H5Dget_chunk_info(set, space, 0, offset, &mask, &address, &size);
    H5Sclose(space);
    H5Dclose(set);
    H5Fclose(file);
    ASSERT_GE(status, 0);
  }
  ASSERT_GT(size, 32u);
  std::FILE* f = std::fopen(path.c_str(), "r+b");
  ASSERT_NE(f, nullptr);
  ASSERT_EQ(std::fseek(f, static_cast<long>(address + size / 2 - 8), SEEK_SET), 0);
  const std::string junk(16, '\xa5');
  ASSERT_EQ(std::fwrite(junk.data(), 1, junk.size(), f), junk.size());
  std::fclose(f);
}

TEST(InspectCsv, IsTheSummaryWithEveryColumnAndFloatsThatReadBackExactly) {
  StudyDir dir;
  const std::string h5 = dir.run_study();
  const Output o = run_cli("inspect " + h5 + " --csv");
  ASSERT_EQ(o.status, 0) << o.err;
  const auto rows = parse_csv(o.out);
  ASSERT_EQ(rows.size(), 3u) << o.out;  // header + 2 runs
  EXPECT_EQ(rows[0], summary_columns(h5));
  for (const auto& row : rows) EXPECT_EQ(row.size(), rows[0].size());

  const StudyFileContents f = read_study_file(h5);
  const auto& h = rows[0];
  for (std::size_t i = 0; i < 2; ++i) {
    const auto& row = rows[i + 1];
    const RunSummary& s = f.runs[i];
    EXPECT_EQ(row[column(h, "id")], s.id);
    EXPECT_EQ(row[column(h, "index")], std::to_string(i));
    EXPECT_EQ(row[column(h, "controller.kind")], i == 0 ? "adaptive" : "robust");
    EXPECT_EQ(row[column(h, "status")], "ok");
    // %.17g: every double is the file's bit for bit.
    EXPECT_EQ(std::strtod(row[column(h, "rms_position")].c_str(), nullptr), s.metrics.rms_position);
    EXPECT_EQ(std::strtod(row[column(h, "max_attitude_manoeuvre")].c_str(), nullptr),
              s.metrics.max_attitude_manoeuvre);
    EXPECT_EQ(std::strtod(row[column(h, "min_tension")].c_str(), nullptr),
              s.assumptions.min_tension);
    EXPECT_EQ(std::strtod(row[column(h, "worst_condition")].c_str(), nullptr),
              s.assumptions.worst_condition);
    EXPECT_EQ(std::strtod(row[column(h, "wall_time")].c_str(), nullptr), s.wall_time);
    EXPECT_EQ(row[column(h, "min_tension_wire")], std::to_string(s.assumptions.min_tension_wire));
    EXPECT_EQ(row[column(h, "solver_steps")], std::to_string(s.stats.steps));
    EXPECT_EQ(row[column(h, "wires_pulling")], s.assumptions.wires_pulling ? "1" : "0");
  }
  EXPECT_EQ(o.out.find("wiresim-study-4"), std::string::npos) << "only the CSV on stdout";
}

TEST(InspectCsv, QuotesCommasQuotesAndLineBreaksAndRefusesAFileWithoutASummary) {
  StudyDir dir;
  Study study;
  study.path = "studies/q.toml";
  study.text = "[study]\nname = \"q\"\n";
  study.name = "q";
  study.base = paper_scenario();
  study.swept_keys = {"controller.kind"};
  const Provenance prov = make_provenance(study, "wiresim run q.toml");
  RunSpec spec;
  spec.index = 0;
  spec.id = "run-00000";
  spec.scenario = paper_scenario();
  spec.swept = {{"controller.kind", "robust, \"odd\""}};
  RunResult result;
  result.summary.id = spec.id;
  result.summary.status = RunStatus::solver_failure;
  result.summary.message = "CVODE: \"too much work\",\nat t = 0.5";
  result.series = {Channel{"t", "s", "time", 1, {0.0}}};
  const std::string run_file = dir.file("run-00000.h5");
  write_run_file(run_file, spec, result, prov);
  const std::string h5 = dir.file("q.h5");
  assemble_study_file(h5, study, {run_file}, prov);

  const std::string csv = summary_csv(h5);
  EXPECT_NE(csv.find(",\"robust, \"\"odd\"\"\",solver_failure,"
                     "\"CVODE: \"\"too much work\"\",\nat t = 0.5\","),
            std::string::npos)
      << csv;
  const auto rows = parse_csv(csv);
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[1][column(rows[0], "message")], result.summary.message);
  EXPECT_EQ(rows[1][column(rows[0], "controller.kind")], "robust, \"odd\"");

  // A run file has no /summary: the CLI says so, naming the file, and exits 2.
  const Output o = run_cli("inspect " + run_file + " --csv");
  EXPECT_EQ(o.status, 2);
  EXPECT_NE(o.err.find(run_file), std::string::npos) << o.err;
  EXPECT_NE(o.err.find("no /summary table"), std::string::npos) << o.err;
  EXPECT_TRUE(o.out.empty()) << o.out;
}

TEST(InspectVerify, ReadsEveryDatasetOfASoundFile) {
  StudyDir dir;
  const std::string h5 = dir.run_study();
  const long datasets = count_datasets(h5);
  // Per run: the series t, e, tension, trolley, the events and four geometry datasets; and
  // /summary.
  EXPECT_EQ(datasets, 2 * (4 + 1 + 4) + 1);
  const FileCheck c = verify_results_file(h5);
  EXPECT_TRUE(c.ok()) << c.problems.front();
  EXPECT_EQ(c.datasets, datasets);
  EXPECT_GT(c.attributes, 2 * 30);  // every run's summary attributes at least
  const Output o = run_cli("inspect " + h5 + " --verify");
  EXPECT_EQ(o.status, 0) << o.err;
  EXPECT_NE(o.out.find("every dataset (" + std::to_string(datasets) + ","), std::string::npos)
      << o.out;
  EXPECT_NE(o.out.find("run-00001  robust/filippov"), std::string::npos) << o.out;
}

/// A corrupted chunk of `series` (e of run-00001) is found by --verify, named with HDF5's root
/// cause (`cause`), and missed by plain inspect.
void expect_corruption_found(const std::string& h5, const std::string& cause) {
  ASSERT_NO_FATAL_FAILURE(corrupt_first_chunk(h5, "/runs/run-00001/series/e"));

  // The defect: the summary and the run attributes still read fine.
  const Output plain = run_cli("inspect " + h5);
  EXPECT_EQ(plain.status, 0) << plain.err;

  const FileCheck c = verify_results_file(h5);
  ASSERT_EQ(c.problems.size(), 1u);
  EXPECT_NE(c.problems[0].find("/runs/run-00001/series/e: rows 0-"), std::string::npos)
      << c.problems[0];
  EXPECT_EQ(c.datasets, count_datasets(h5));  // the others were all read

  const Output o = run_cli("inspect " + h5 + " --verify");
  EXPECT_EQ(o.status, 2);
  EXPECT_NE(o.err.find("/runs/run-00001/series/e"), std::string::npos) << o.err;
  EXPECT_NE(o.err.find("is damaged: 1 problem(s)"), std::string::npos) << o.err;
  EXPECT_NE(o.err.find(cause), std::string::npos) << o.err;  // the root cause
  EXPECT_EQ(o.out.find("run-00000"), std::string::npos) << "no table for a damaged file";

  const Output csv = run_cli("inspect " + h5 + " --verify --csv");
  EXPECT_EQ(csv.status, 2);
  EXPECT_TRUE(csv.out.empty()) << csv.out;
}

/// Which filters dataset `name` of `path` has, in order.
std::vector<H5Z_filter_t> filters_of(const std::string& path, const char* name) {
  std::vector<H5Z_filter_t> out;
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  const hid_t set = H5Dopen2(file, name, H5P_DEFAULT);
  const hid_t dcpl = H5Dget_create_plist(set);
  for (int k = 0; k < H5Pget_nfilters(dcpl); ++k) {
    unsigned flags = 0;
    std::size_t n = 0;
    unsigned config = 0;
    out.push_back(
        H5Pget_filter2(dcpl, static_cast<unsigned>(k), &flags, &n, nullptr, 0, nullptr, &config));
  }
  H5Pclose(dcpl);
  H5Dclose(set);
  H5Fclose(file);
  return out;
}

// A small series (51 x 6 doubles) is one chunk with a Fletcher-32 checksum, not deflated: the
// checksum finds the damage that inflate found before.
TEST(InspectVerify, FindsACorruptedChunkThatPlainInspectMisses) {
  StudyDir dir;
  const std::string h5 = dir.run_study();
  ASSERT_EQ(filters_of(h5, "/runs/run-00001/series/e"),
            std::vector<H5Z_filter_t>{H5Z_FILTER_FLETCHER32});
  expect_corruption_found(h5, "data error detected by Fletcher32 checksum");
}

// A series from 64 kB on (1501 x 6 doubles) is shuffled and deflated: inflate finds the damage.
TEST(InspectVerify, FindsACorruptedDeflatedChunkOfALargeSeries) {
  StudyDir dir;
  const std::string h5 = dir.run_study(true);
  ASSERT_EQ(filters_of(h5, "/runs/run-00001/series/e"),
            (std::vector<H5Z_filter_t>{H5Z_FILTER_SHUFFLE, H5Z_FILTER_DEFLATE}));
  expect_corruption_found(h5, "inflate() failed");
}

}  // namespace
}  // namespace wiresim
