// Issue 10, results and terminal (format 3): the /summary columns max_tension_1..3 and the
// elastic plant's figures rig_*_1..3, one unit per column in every series' `unit` attribute,
// the swept values in the terminal tables of `run`, `check` and `inspect`, `check`'s one line per
// run, and the warning about sweeps that change nothing. End to end through the CLI; the
// columns are checked against the run's own series and attributes.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "cli_run.hpp"
#include "wiresim/observers.hpp"
#include "wiresim/regressor.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/study.hpp"
#include "wiresim/sweep_check.hpp"
#include "scratch_dir.hpp"

namespace {

namespace fs = std::filesystem;

struct Output {
  int status = -1;
  std::string out, err;
};

// Runs the CLI with stdout and stderr captured apart.
Output cli(const std::string& args) {
  const wiresim::testing::CliResult r = wiresim::testing::run_wiresim(args, false);
  Output o;
  o.status = r.code;
  o.out = r.out;
  o.err = r.err;
  return o;
}

std::string temp_dir(const std::string& name) {
  return wiresim::testing::scratch_dir("wiresim_summary_columns", name).string();
}

void write_file(const std::string& path, const std::string& text) {
  std::ofstream f(path);
  f << text;
}

std::string string_attribute(hid_t loc, const char* name) {
  const hid_t a = H5Aopen(loc, name, H5P_DEFAULT);
  if (a < 0) return "<missing>";
  const hid_t type = H5Aget_type(a);
  std::string out;
  if (H5Tis_variable_str(type) > 0) {
    char* s = nullptr;
    const hid_t mem = H5Tcopy(H5T_C_S1);
    H5Tset_size(mem, H5T_VARIABLE);
    H5Tset_cset(mem, H5Tget_cset(type));
    if (H5Aread(a, mem, &s) >= 0 && s) out = s;
    if (s) H5free_memory(s);
    H5Tclose(mem);
  }
  H5Tclose(type);
  H5Aclose(a);
  return out;
}

std::vector<double> double_attribute(hid_t loc, const char* name) {
  const hid_t a = H5Aopen(loc, name, H5P_DEFAULT);
  if (a < 0) return {};
  const hid_t sp = H5Aget_space(a);
  std::vector<double> v(static_cast<std::size_t>(H5Sget_simple_extent_npoints(sp)));
  H5Aread(a, H5T_NATIVE_DOUBLE, v.data());
  H5Sclose(sp);
  H5Aclose(a);
  return v;
}

// A dataset as (rows, columns, row-major values).
struct Array {
  hsize_t rows = 0, cols = 1;
  std::vector<double> v;
  double at(hsize_t r, hsize_t c) const { return v[r * cols + c]; }
};

Array dataset(hid_t file, const std::string& path) {
  Array a;
  const hid_t d = H5Dopen2(file, path.c_str(), H5P_DEFAULT);
  if (d < 0) return a;
  const hid_t sp = H5Dget_space(d);
  hsize_t dims[2] = {0, 1};
  H5Sget_simple_extent_dims(sp, dims, nullptr);
  a.rows = dims[0];
  a.cols = H5Sget_simple_extent_ndims(sp) > 1 ? dims[1] : 1;
  a.v.resize(a.rows * a.cols);
  if (!a.v.empty()) H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, a.v.data());
  H5Sclose(sp);
  H5Dclose(d);
  return a;
}

// One float64 (or integer, converted) column of /summary, by name; empty if there is none.
std::vector<double> summary_column(hid_t file, const std::string& name) {
  const hid_t d = H5Dopen2(file, "summary", H5P_DEFAULT);
  const hid_t ftype = H5Dget_type(d);
  std::vector<double> out;
  if (H5Tget_member_index(ftype, name.c_str()) >= 0) {
    const hid_t mem = H5Tcreate(H5T_COMPOUND, sizeof(double));
    H5Tinsert(mem, name.c_str(), 0, H5T_NATIVE_DOUBLE);
    const hid_t sp = H5Dget_space(d);
    out.resize(static_cast<std::size_t>(H5Sget_simple_extent_npoints(sp)));
    H5Dread(d, mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data());
    H5Sclose(sp);
    H5Tclose(mem);
  }
  H5Tclose(ftype);
  H5Dclose(d);
  return out;
}

std::vector<std::string> split_units(const std::string& unit) {
  std::vector<std::string> parts;
  std::string cur;
  for (char c : unit) {
    if (c == ',') {
      parts.push_back(cur);
      cur.clear();
    } else if (!(c == ' ' && cur.empty())) {
      cur += c;
    }
  }
  parts.push_back(cur);
  return parts;
}

std::vector<std::string> child_names(hid_t loc, const char* path) {
  std::vector<std::string> names;
  const hid_t g = H5Gopen2(loc, path, H5P_DEFAULT);
  H5G_info_t info;
  H5Gget_info(g, &info);
  for (hsize_t k = 0; k < info.nlinks; ++k) {
    char name[256];
    H5Lget_name_by_idx(g, ".", H5_INDEX_NAME, H5_ITER_INC, k, name, sizeof name, H5P_DEFAULT);
    names.emplace_back(name);
  }
  H5Gclose(g);
  return names;
}

// The ideal plant, 0.6 s, every channel: adaptive and robust, and both parameter layouts.
constexpr const char* kIdealStudy = R"([study]
name = "cols"
[reference]
start = [0.5, 1, 1, 0, 0, 0]
goal = [0.7, 1.2, 1, 0, 0, 0.1]
duration = 0.5
[solver]
horizon = 0.6
[output]
interval = 0.001
channels = ["q", "q_d", "e", "s", "sigma", "k", "p_hat", "u", "tension", "trolley", "length", "cond_B"]
[[sweep]]
key = "controller.kind"
values = ["adaptive", "robust"]
[[sweep]]
key = "controller.layout"
values = ["paper18", "minimal13"]
)";

class IdealStudyFile : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = temp_dir("summary-cols-ideal");
    write_file(dir_ + "/cols.toml", kIdealStudy);
    out_ = dir_ + "/cols.h5";
    run_ = cli("run " + dir_ + "/cols.toml -o " + out_ + " -j 2");
  }
  static std::string dir_, out_;
  static Output run_;
};
std::string IdealStudyFile::dir_, IdealStudyFile::out_;
Output IdealStudyFile::run_;

// max_tension_j is the greatest tension of wire j: at least the maximum of column j of the
// run's `tension` series (the summary also sees the restarts between two output samples), and
// exactly it when the run has no restarts; the same number as the run attribute max_tension.
// The ideal plant has no elastic figures: every rig_* column is NaN.
TEST_F(IdealStudyFile, MaxTensionPerWireIsTheTensionSeriesMaximumAndRigColumnsAreNaN) {
  ASSERT_EQ(run_.status, 0) << run_.out << run_.err;
  const hid_t f = H5Fopen(out_.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  EXPECT_EQ(string_attribute(f, "format"), "wiresim-study-4");
  const std::vector<std::string> ids = child_names(f, "runs");
  ASSERT_EQ(ids.size(), 4u);
  const std::vector<double> restarts = summary_column(f, "solver_restarts");
  int exact = 0;
  for (int j = 0; j < 3; ++j) {
    const std::vector<double> col = summary_column(f, "max_tension_" + std::to_string(j + 1));
    ASSERT_EQ(col.size(), 4u) << j;
    for (std::size_t r = 0; r < ids.size(); ++r) {
      const Array ten = dataset(f, "/runs/" + ids[r] + "/series/tension");
      ASSERT_EQ(ten.cols, 3u);
      ASSERT_GT(ten.rows, 500u);
      double series_max = -1e300;
      for (hsize_t k = 0; k < ten.rows; ++k) series_max = std::max(series_max, ten.at(k, j));
      EXPECT_GE(col[r], series_max) << ids[r] << " wire " << j + 1;
      if (restarts[r] == 0) {
        EXPECT_EQ(col[r], series_max) << ids[r] << " wire " << j + 1;
        ++exact;
      }
      const hid_t run = H5Gopen2(f, ("/runs/" + ids[r]).c_str(), H5P_DEFAULT);
      const std::vector<double> attr = double_attribute(run, "max_tension");
      H5Gclose(run);
      ASSERT_EQ(attr.size(), 3u);
      EXPECT_EQ(attr[j], col[r]);
    }
  }
  EXPECT_GT(exact, 0) << "no run without restarts: the exact comparison never ran";
  for (const char* name :
       {"rig_min_tension", "rig_max_tension", "rig_slack_time", "rig_slack_events",
        "rig_clipped_intervals", "rig_clipped_time", "rig_stop_time", "rig_stop_arrivals"})
    for (int j = 1; j <= 3; ++j) {
      const std::vector<double> col =
          summary_column(f, std::string(name) + "_" + std::to_string(j));
      ASSERT_EQ(col.size(), 4u) << name << j;
      for (double v : col) EXPECT_TRUE(std::isnan(v)) << name << j << " = " << v;
    }
  H5Fclose(f);
}

// /summary@columns_doc documents every column of the table (by name, or as NAME_1..3, solver_*,
// or the rms_/max_/final_ pattern of the tracking metrics) and every run status.
TEST_F(IdealStudyFile, ColumnsDocDocumentsEveryColumnAndStatus) {
  ASSERT_EQ(run_.status, 0) << run_.out << run_.err;
  const hid_t f = H5Fopen(out_.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  const hid_t d = H5Dopen2(f, "summary", H5P_DEFAULT);
  const std::string doc = string_attribute(d, "columns_doc");
  const hid_t type = H5Dget_type(d);
  std::vector<std::string> columns;
  for (int k = 0; k < H5Tget_nmembers(type); ++k) {
    char* name = H5Tget_member_name(type, static_cast<unsigned>(k));
    columns.emplace_back(name);
    H5free_memory(name);
  }
  H5Tclose(type);
  H5Dclose(d);
  H5Fclose(f);
  // 2 swept keys, 52 format-2 columns, 3 + 24 of format 3, 3 of format 4
  ASSERT_EQ(columns.size(), 81u);
  const std::regex metric(R"((rms|max|final)_(position|attitude)(_manoeuvre)?)");
  const std::regex per_index(R"((.+)_[123])");
  for (const std::string& c : columns) {
    if (c == "controller.kind" || c == "controller.layout") continue;  // "<dotted key>"
    std::smatch m;
    const bool documented =
        doc.find(c) != std::string::npos ||
        (std::regex_match(c, m, per_index) &&
         doc.find(m[1].str() + "_1..3") != std::string::npos) ||
        (c.rfind("solver_", 0) == 0 && doc.find("solver_*") != std::string::npos) ||
        (std::regex_match(c, m, metric) &&
         doc.find("rms_/max_/final_" + m[2].str()) != std::string::npos);
    EXPECT_TRUE(documented) << "column '" << c << "' is not in columns_doc:\n" << doc;
  }
  for (const char* status : {"ok", "solver_failure", "chattering", "pitch_guard", "invalid",
                             "plant_limit", "non_finite"})
    EXPECT_NE(doc.find(status), std::string::npos) << status;
  EXPECT_NE(doc.find("NaN on the ideal plant"), std::string::npos) << doc;
}

// Every series carries one unit per column (format 3): u 9, tension/trolley/length 3, sigma 6,
// p_hat one per parameter of the run's layout, in the layout's order.
TEST_F(IdealStudyFile, EverySeriesHasOneUnitPerColumn) {
  ASSERT_EQ(run_.status, 0) << run_.out << run_.err;
  const hid_t f = H5Fopen(out_.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  int checked = 0;
  for (const std::string& id : child_names(f, "runs")) {
    const std::string g = "/runs/" + id + "/series";
    for (const std::string& name : child_names(f, g.c_str())) {
      const hid_t d = H5Dopen2(f, (g + "/" + name).c_str(), H5P_DEFAULT);
      const std::string unit = string_attribute(d, "unit");
      H5Dclose(d);
      const Array a = dataset(f, g + "/" + name);
      const std::vector<std::string> units = split_units(unit);
      EXPECT_EQ(units.size(), a.cols) << id << "/" << name << ": '" << unit << "'";
      for (const std::string& u : units) EXPECT_FALSE(u.empty()) << id << "/" << name;
      ++checked;
      if (name == "u") {
        EXPECT_EQ(units, std::vector<std::string>(9, "N"));
      }
      if (name == "tension") {
        EXPECT_EQ(unit, "N, N, N");
      }
      if (name == "trolley" || name == "length") {
        EXPECT_EQ(unit, "m, m, m");
      }
      if (name == "sigma") {
        EXPECT_EQ(unit, "1, 1, 1, 1, 1, 1");
      }
      if (name == "k") {
        EXPECT_EQ(unit, "N, N, N, N m, N m, N m");
      }
    }
    const hid_t c = H5Gopen2(f, ("/runs/" + id + "/parameters/controller").c_str(), H5P_DEFAULT);
    const std::string layout = string_attribute(c, "layout");
    H5Gclose(c);
    const hid_t p = H5Dopen2(f, (g + "/p_hat").c_str(), H5P_DEFAULT);
    const std::vector<std::string> units = split_units(string_attribute(p, "unit"));
    H5Dclose(p);
    if (layout == "paper18") {
      ASSERT_EQ(units.size(), 18u) << id;
      const std::vector<std::string> head{"kg", "N", "kg", "N", "kg", "N", "N m", "N m", "N m"};
      EXPECT_EQ(std::vector<std::string>(units.begin(), units.begin() + 9), head) << id;
      for (int j = 9; j < 18; ++j) EXPECT_EQ(units[j], "kg m^2") << id << " " << j;
    } else {
      ASSERT_EQ(layout, "minimal13") << id;
      ASSERT_EQ(units.size(), 13u) << id;
      EXPECT_EQ(units[0], "kg");
      for (int j = 1; j < 7; ++j) EXPECT_EQ(units[j], "kg m^2") << id << " " << j;
      for (int j = 7; j < 10; ++j) EXPECT_EQ(units[j], "N") << id << " " << j;
      for (int j = 10; j < 13; ++j) EXPECT_EQ(units[j], "N m") << id << " " << j;
    }
  }
  EXPECT_EQ(checked, 4 * 13);  // t and the twelve channels of every run
  H5Fclose(f);
  // The helper the recorder uses, for each layout: as many units as parameters.
  for (auto layout : {wiresim::ParameterLayout::paper18, wiresim::ParameterLayout::minimal13})
    EXPECT_EQ(split_units(wiresim::parameter_units(layout)).size(),
              static_cast<std::size_t>(wiresim::parameter_count(layout)));
  EXPECT_EQ(wiresim::repeated_unit("m", 3), "m, m, m");
}

// `run` and `inspect` print the swept values of every run beside its id (controller.kind is
// the controller column; controller.layout is a column of its own).
TEST_F(IdealStudyFile, RunAndInspectTablesShowTheSweptValues) {
  ASSERT_EQ(run_.status, 0) << run_.out << run_.err;
  for (const std::string* text : {&run_.out}) {
    EXPECT_NE(text->find("controller.layout"), std::string::npos) << *text;
    EXPECT_NE(text->find("run-00000  adaptive          paper18"), std::string::npos) << *text;
    EXPECT_NE(text->find("run-00001  adaptive          minimal13"), std::string::npos) << *text;
    EXPECT_NE(text->find("run-00003  robust/filippov   minimal13"), std::string::npos) << *text;
  }
  const Output in = cli("inspect " + out_);
  EXPECT_EQ(in.status, 0) << in.err;
  EXPECT_NE(in.out.find("wiresim-study-4, 4 runs"), std::string::npos) << in.out;
  EXPECT_NE(in.out.find("controller.layout"), std::string::npos) << in.out;
  EXPECT_NE(in.out.find("run-00002  robust/filippov   paper18"), std::string::npos) << in.out;
  EXPECT_NE(in.out.find("run-00001  adaptive          minimal13"), std::string::npos) << in.out;
}

// The elastic plant (the paper's scenario on it, studies/paper_elastic.toml: both runs end early,
// with slack, clipped commands and unrealisable commands): the rig_* columns are the run's rig_*
// attributes, the slack and stop counts are the slack and stop_arrive events of the run's event
// table, and max_tension_j (output samples and restarts) lies between the maximum of the actual
// tension series and rig_max_tension_j (which also sees the located events, such as the one
// that ended the run).
TEST(ElasticStudyFile, RigColumnsAreTheRunsFiguresAndCountItsEvents) {
  const std::string dir = temp_dir("summary-cols-rig");
  std::ifstream in(std::string(WIRESIM_SOURCE_DIR) + "/studies/paper_elastic.toml");
  std::stringstream ss;
  ss << in.rdbuf();
  std::string text = ss.str();
  // The geometry file relative to the copy; a short horizon.
  const std::string from = "../data/";
  for (std::size_t p = text.find(from); p != std::string::npos; p = text.find(from, p + 1))
    text.replace(p, from.size(), std::string(WIRESIM_SOURCE_DIR) + "/data/");
  write_file(dir + "/rig.toml", text);
  const std::string out = dir + "/rig.h5";
  const Output r = cli("run " + dir + "/rig.toml -o " + out + " -q -j 2");
  ASSERT_TRUE(r.status == 0 || r.status == 3) << r.out << r.err;
  const hid_t f = H5Fopen(out.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  const std::vector<std::string> ids = child_names(f, "runs");
  ASSERT_FALSE(ids.empty());
  const std::map<std::string, const char*> names{{"rig_min_tension", "rig_min_tension"},
                                                 {"rig_max_tension", "rig_max_tension"},
                                                 {"rig_slack_time", "rig_slack_time"},
                                                 {"rig_slack_events", "rig_slack_events"},
                                                 {"rig_clipped_intervals", "rig_clipped_intervals"},
                                                 {"rig_clipped_time", "rig_clipped_time"},
                                                 {"rig_stop_time", "rig_stop_time"},
                                                 {"rig_stop_arrivals", "rig_stop_arrivals"}};
  double any_figure = 0.0;
  for (std::size_t r = 0; r < ids.size(); ++r) {
    const hid_t run = H5Gopen2(f, ("/runs/" + ids[r]).c_str(), H5P_DEFAULT);
    ASSERT_GT(H5Aexists(run, "rig_min_tension"), 0) << ids[r] << " is not on the elastic plant";
    for (const auto& [column, attr] : names) {
      const std::vector<double> a = double_attribute(run, attr);
      ASSERT_EQ(a.size(), 3u);
      for (int j = 0; j < 3; ++j) {
        const std::vector<double> col = summary_column(f, column + "_" + std::to_string(j + 1));
        ASSERT_EQ(col.size(), ids.size()) << column;
        EXPECT_EQ(col[r], a[j]) << ids[r] << " " << column << "_" << j + 1;
      }
      if (column != "rig_min_tension" && column != "rig_max_tension")
        for (double v : a) any_figure += v;
    }
    H5Gclose(run);
    // Events: count slack and stop_arrive per wire / trolley.
    struct Row {
      char kind[24];
      int index;
    };
    const hid_t ev = H5Dopen2(f, ("/runs/" + ids[r] + "/events").c_str(), H5P_DEFAULT);
    const hid_t str = H5Tcopy(H5T_C_S1);
    H5Tset_size(str, 24);
    H5Tset_cset(str, H5T_CSET_UTF8);
    const hid_t mem = H5Tcreate(H5T_COMPOUND, sizeof(Row));
    H5Tinsert(mem, "kind", HOFFSET(Row, kind), str);
    H5Tinsert(mem, "index", HOFFSET(Row, index), H5T_NATIVE_INT);
    const hid_t sp = H5Dget_space(ev);
    std::vector<Row> rows(static_cast<std::size_t>(H5Sget_simple_extent_npoints(sp)));
    if (!rows.empty()) H5Dread(ev, mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, rows.data());
    H5Sclose(sp);
    H5Tclose(mem);
    H5Tclose(str);
    H5Dclose(ev);
    std::array<int, 3> slack{}, arrive{};
    for (const Row& row : rows) {
      const std::string kind(row.kind, strnlen(row.kind, sizeof row.kind));
      if (kind == "slack") ++slack[row.index];
      if (kind == "stop_arrive") ++arrive[row.index];
    }
    const Array ten = dataset(f, "/runs/" + ids[r] + "/series/tension");
    for (int j = 0; j < 3; ++j) {
      const std::string n = std::to_string(j + 1);
      EXPECT_EQ(summary_column(f, "rig_slack_events_" + n)[r], slack[j]) << ids[r] << " wire " << n;
      EXPECT_EQ(summary_column(f, "rig_stop_arrivals_" + n)[r], arrive[j])
          << ids[r] << " trolley " << n;
      double series_max = -1e300, series_min = 1e300;
      for (hsize_t k = 0; k < ten.rows; ++k) {
        series_max = std::max(series_max, ten.at(k, j));
        series_min = std::min(series_min, ten.at(k, j));
      }
      const double rig_max = summary_column(f, "rig_max_tension_" + n)[r];
      const double max_tension = summary_column(f, "max_tension_" + n)[r];
      EXPECT_GE(max_tension, series_max) << ids[r];
      EXPECT_GE(rig_max, max_tension) << ids[r];  // the plant's figures also see the events
      EXPECT_LE(summary_column(f, "rig_min_tension_" + n)[r], series_min) << ids[r];
      EXPECT_GE(summary_column(f, "rig_min_tension_" + n)[r], 0.0) << ids[r];  // ropes only pull
    }
  }
  EXPECT_GT(any_figure, 0.0) << "every slack, stop and clip figure is 0: the study tests nothing";
  H5Fclose(f);
}

// `check` on a sweep whose references differ prints one line per run with its swept values;
// --full prints the reports; --brief forces the lines; both together exit 2.
TEST(CliCheckBrief, OneLinePerRunWithTheSweptValues) {
  const std::string study = std::string(WIRESIM_SOURCE_DIR) + "/studies/gait_sweep.toml";
  const Output o = cli("check " + study);
  int lines = 0, infeasible = 0;
  std::istringstream in(o.out);
  for (std::string line; std::getline(in, line);)
    if (line.rfind("run-", 0) == 0) {
      ++lines;
      EXPECT_NE(line.find("FEASIBLE"), std::string::npos) << line;
      if (line.find("INFEASIBLE (trolley") != std::string::npos) ++infeasible;
    }
  // The gait sweep's level 1.0 runs take trolley 3 off its rail (a known result of the study):
  // exit 1, as for the full reports.
  EXPECT_GT(infeasible, 0) << o.out;
  EXPECT_EQ(o.status, 1) << o.out << o.err;
  const wiresim::Study s = wiresim::load_study(study);
  EXPECT_EQ(lines, static_cast<int>(s.runs.size())) << o.out;
  EXPECT_EQ(o.out.find("verdict:"), std::string::npos) << "full reports in the brief mode";
  // The header names the swept keys; each run's line holds its values.
  for (const std::string& key : s.swept_keys) {
    if (key != "controller.kind" && key != "controller.sgn") {
      EXPECT_NE(o.out.find(key), std::string::npos) << key << "\n" << o.out;
    }
  }
  const wiresim::RunSpec& last = s.runs.back();
  std::string last_line;
  std::istringstream in2(o.out);
  for (std::string line; std::getline(in2, line);)
    if (line.rfind(last.id, 0) == 0) last_line = line;
  for (const auto& [k, v] : last.swept) {
    if (k != "controller.kind" && k != "controller.sgn") {
      EXPECT_NE(last_line.find(" " + v + " "), std::string::npos)
          << k << "=" << v << ": " << last_line;
    }
  }

  const Output full = cli("check --full " + study);
  EXPECT_EQ(full.status, 1);
  EXPECT_NE(full.out.find("verdict: FEASIBLE"), std::string::npos) << full.out;
  // The paper study's two runs share one reference: the full report, as before.
  const Output paper = cli(std::string("check ") + WIRESIM_SOURCE_DIR + "/studies/paper.toml");
  EXPECT_EQ(paper.status, 0);
  EXPECT_NE(paper.out.find("verdict: FEASIBLE"), std::string::npos) << paper.out;
  const Output brief =
      cli(std::string("check --brief ") + WIRESIM_SOURCE_DIR + "/studies/paper.toml");
  EXPECT_EQ(brief.status, 0);
  EXPECT_NE(brief.out.find("run-00001  robust/filippov"), std::string::npos) << brief.out;
  EXPECT_EQ(cli("check --brief --full " + study).status, 2);
}

// An infeasible run in the brief mode: exit 1, and its line says why.
TEST(CliCheckBrief, InfeasibleRunExits1AndItsLineSaysWhichWirePushes) {
  const std::string dir = temp_dir("check-brief-up");
  write_file(dir + "/up.csv", "t,fx,fy,fz,tx,ty,tz\n0,0,0,-500,0,0,0\n10,0,0,-500,0,0,0\n");
  write_file(dir + "/up.toml",
             "[study]\nname = \"up\"\n[loads]\nmodel = \"gait\"\ntable = \"up.csv\"\n"
             "[[sweep]]\nkey = \"loads.model\"\nvalues = [\"gait\", \"table\"]\n");
  const Output o = cli("check " + dir + "/up.toml");
  EXPECT_EQ(o.status, 1) << o.out << o.err;
  std::string table_line;
  std::istringstream in(o.out);
  for (std::string line; std::getline(in, line);)
    if (line.rfind("run-00001", 0) == 0) table_line = line;
  EXPECT_NE(table_line.find(" table "), std::string::npos) << o.out;
  EXPECT_NE(table_line.find("INFEASIBLE"), std::string::npos) << o.out;
  EXPECT_NE(table_line.find("would have to push"), std::string::npos) << o.out;
}

// A sweep of a key the runs do not use is warned about before the runs; every value still runs
// and gives the identical row.
TEST(SweepWarnings, BodyWeightUnderThePaperLoadsIsWarnedAboutAndStillRun) {
  const std::string dir = temp_dir("sweep-warn");
  write_file(dir + "/w.toml",
             "[study]\nname = \"w\"\n[reference]\nstart = [0.5, 1, 1, 0, 0, 0]\n"
             "goal = [0.7, 1.2, 1, 0, 0, 0.1]\nduration = 0.3\n[loads]\nmodel = \"paper\"\n"
             "[solver]\nhorizon = 0.3\n[[sweep]]\nkey = \"loads.body_weight\"\n"
             "values = [800.0, 1200.0]\n");
  const std::string out = dir + "/w.h5";
  const Output o = cli("run " + dir + "/w.toml -o " + out + " -q");
  EXPECT_EQ(o.status, 0) << o.out << o.err;
  EXPECT_NE(o.err.find("wiresim: warning: " + dir +
                       "/w.toml:11: the sweep of 'loads.body_weight' changes nothing: "
                       "loads.model = \"paper\" does not use it (only gait, passive and material "
                       "do); every value is run, but the rows of runs that differ only in it "
                       "will be identical"),
            std::string::npos)
      << o.err;
  const hid_t f = H5Fopen(out.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  const std::vector<double> w = summary_column(f, "loads.body_weight");
  const std::vector<double> rms = summary_column(f, "rms_position");
  const std::vector<double> tmax = summary_column(f, "max_tension_1");
  H5Fclose(f);
  ASSERT_EQ(w.size(), 2u);
  EXPECT_EQ(w[0], 800.0);
  EXPECT_EQ(w[1], 1200.0);
  EXPECT_EQ(rms[0], rms[1]);
  EXPECT_EQ(tmax[0], tmax[1]);
  EXPECT_GT(rms[0], 0.0);
  // --dry-run and check warn too; a gait sweep of the weight does not warn.
  EXPECT_NE(cli("run " + dir + "/w.toml --dry-run").err.find("changes nothing"), std::string::npos);
  EXPECT_NE(cli("check " + dir + "/w.toml").err.find("changes nothing"), std::string::npos);
  write_file(dir + "/g.toml",
             "[study]\nname = \"g\"\n[loads]\nmodel = \"gait\"\n[[sweep]]\n"
             "key = \"loads.body_weight\"\nvalues = [800.0, 1200.0]\n");
  const Output g = cli("run " + dir + "/g.toml --dry-run");
  EXPECT_EQ(g.status, 0);
  EXPECT_EQ(g.err.find("warning"), std::string::npos) << g.err;
}

// The rules, on the loaded studies: boundary_layer unless robust with sgn = boundary_layer,
// sample_rate unless sampled, and a sweep inert in only some runs says how many.
TEST(SweepWarnings, BoundaryLayerAndSampleRateAndPartlyInertSweeps) {
  using wiresim::ineffective_sweep_warnings;
  using wiresim::load_study_text;
  const std::string head = "[study]\nname = \"x\"\n[controller]\nkind = \"robust\"\n";
  auto warnings = [&](const std::string& body) {
    return ineffective_sweep_warnings(load_study_text(head + body, "x.toml"));
  };
  auto w = warnings(
      "sgn = \"filippov\"\n[[sweep]]\nkey = \"controller.boundary_layer\"\n"
      "values = [0.01, 0.02]\n");
  ASSERT_EQ(w.size(), 1u);
  EXPECT_NE(w[0].find("the sweep of 'controller.boundary_layer' changes nothing: controller.sgn "
                      "= \"filippov\" does not use it (only sgn = \"boundary_layer\" or "
                      "sample_switching = \"boundary_layer\" does)"),
            std::string::npos)
      << w[0];
  // The sampled controller reads phi only with sample_switching = "boundary_layer" (issue 12).
  w = warnings(
      "sgn = \"sampled\"\n[[sweep]]\nkey = \"controller.boundary_layer\"\n"
      "values = [0.01, 0.02]\n");
  ASSERT_EQ(w.size(), 1u);
  EXPECT_NE(w[0].find("controller.sgn = \"sampled\" with sample_switching = \"sgn\" does not "
                      "use it"),
            std::string::npos)
      << w[0];
  EXPECT_TRUE(warnings("sgn = \"sampled\"\nsample_switching = \"boundary_layer\"\n[[sweep]]\n"
                       "key = \"controller.boundary_layer\"\nvalues = [0.01, 0.02]\n")
                  .empty());
  w = warnings(
      "sgn = \"boundary_layer\"\n[[sweep]]\nkey = \"controller.sample_switching\"\n"
      "values = [\"sgn\", \"boundary_layer\"]\n");
  ASSERT_EQ(w.size(), 1u);
  EXPECT_NE(w[0].find("only sgn = \"sampled\" does"), std::string::npos) << w[0];
  EXPECT_TRUE(warnings("sgn = \"boundary_layer\"\n[[sweep]]\nkey = \"controller.boundary_layer\"\n"
                       "values = [0.01, 0.02]\n")
                  .empty());
  w = warnings(
      "sgn = \"boundary_layer\"\n[[sweep]]\nkey = \"controller.sample_rate\"\n"
      "values = [500.0, 1000.0]\n");
  ASSERT_EQ(w.size(), 1u);
  EXPECT_NE(w[0].find("'controller.sample_rate' changes nothing: controller.sgn = "
                      "\"boundary_layer\" does not use it (only sgn = \"sampled\" does)"),
            std::string::npos)
      << w[0];
  EXPECT_TRUE(warnings("sgn = \"sampled\"\n[[sweep]]\nkey = \"controller.sample_rate\"\n"
                       "values = [500.0, 1000.0]\n")
                  .empty());
  // The weight under two load models: inert in the paper half.
  w = warnings(
      "[[sweep]]\nkey = \"loads.model\"\nvalues = [\"paper\", \"gait\"]\n[[sweep]]\n"
      "key = \"loads.body_weight\"\nvalues = [800.0, 1200.0]\n");
  ASSERT_EQ(w.size(), 1u);
  EXPECT_NE(w[0].find("'loads.body_weight' changes nothing in 2 of 4 runs: loads.model = "
                      "\"paper\" does not use it"),
            std::string::npos)
      << w[0];
  // The adaptive law has no switching term: its boundary layer is inert whatever sgn says.
  std::string why;
  wiresim::Scenario s = wiresim::paper_scenario();
  s.controller.kind = wiresim::ControllerKind::adaptive;
  s.controller.realisation = wiresim::SwitchRealisation::boundary_layer;
  EXPECT_FALSE(wiresim::key_affects("controller.boundary_layer.position", s, why));
  EXPECT_NE(why.find("controller.kind = \"adaptive\""), std::string::npos) << why;
  EXPECT_TRUE(wiresim::key_affects("controller.lambda", s, why));
}

}  // namespace
