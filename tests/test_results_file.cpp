// HDF5 result files (results_file.hpp, docs/results-format.md): run files are written
// atomically and read back exactly; the study file holds every run group, the exact series and
// a /summary table readable by h5py (and pandas).
#include <hdf5.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>
#include <stdexcept>
#include <string>
#include <vector>

#include "wiresim/results_file.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/study.hpp"

namespace wiresim {
namespace {

namespace fs = std::filesystem;

/// A fresh directory per test, removed afterwards.
class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = fs::temp_directory_path() /
            ("wiresim-h5-" + std::to_string(::getpid()) + "-" + info->test_suite_name() + "-" +
             info->name());
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  fs::path path_;
};

constexpr double kStep = 0.01;

double q_value(std::size_t k, int j, double scale) {
  return scale * std::sin((j + 1) * k * kStep) + j;
}

double e_value(std::size_t k, int j, double scale) {
  const double t = k * kStep;
  return scale * 1e-3 * (j + 1) * std::exp(-t) * std::cos(3.0 * t + j);
}

RunSpec make_spec(int index, double body_weight, const std::string& kind) {
  RunSpec spec;
  spec.index = index;
  char id[32];
  std::snprintf(id, sizeof id, "run-%05d", index);
  spec.id = id;
  spec.scenario = paper_scenario();
  spec.scenario.loads.body_weight = body_weight;
  spec.scenario.controller.kind =
      kind == "robust" ? ControllerKind::robust : ControllerKind::adaptive;
  spec.swept = {{"loads.body_weight", std::to_string(static_cast<int>(body_weight))},
                {"controller.kind", kind}};
  return spec;
}

/// A run with `samples` samples at 0.01 s and values that differ per run through `scale`.
RunResult make_result(const RunSpec& spec, std::size_t samples, double scale) {
  RunResult result;
  RunSummary& r = result.summary;
  r.id = spec.id;
  r.status = spec.index == 1 ? RunStatus::chattering : RunStatus::ok;
  r.message = spec.index == 1 ? "chattering: 201 events in 0.05 s at t = 0.73" : "";
  r.t_end = (samples - 1) * kStep;
  const double s = scale;
  r.metrics = {1.1 * s, 1.2 * s, 1.3 * s, 1.4 * s, 1.5 * s,
               2.1 * s, 2.2 * s, 2.3 * s, 2.4 * s, 2.5 * s};
  r.assumptions.loads_within_bounds = false;
  r.assumptions.worst_bound_ratio = 1.25 * s;
  r.assumptions.wires_pulling = spec.index != 2;
  r.assumptions.min_tension = 289.5 * s;
  r.assumptions.min_tension_wire = 2;
  r.assumptions.min_tension_time = 3.25;
  r.assumptions.trolleys_on_rails = true;
  r.assumptions.trolley_min = Vec3(-2.6, -1.0, 0.5);
  r.assumptions.trolley_max = Vec3(8.4, 7.0, 6.5);
  r.assumptions.pitch_ok = true;
  r.assumptions.worst_condition = 14.75;
  r.assumptions.projection_active = true;
  r.assumptions.projection_clips = 17;
  r.stats = {1001, 2002, 33, 404, 1505, 6, 7, 888, 9, 10, 12, 1.5e-3};
  r.stats.steps += spec.index;
  r.sliding_time = {0.5, 0.25, 0.125, 1.0, 2.0, 4.0};
  r.wall_time = 0.75 + spec.index;
  r.events = {{0.0, EventKind::sliding_entry, 3, 0.99},
              {0.5, EventKind::wire_push, 1, -12.5},
              {0.75, EventKind::trolley_back, 2, 9.5}};

  Channel t{"t", "s", "time", 1, {}};
  Channel q{"q", "m, m, m, rad, rad, rad", "pose (x, roll-pitch-yaw)", 6, {}};
  Channel e{"e", "m, m, m, rad, rad, rad", "tracking error q - q_d", 6, {}};
  for (std::size_t k = 0; k < samples; ++k) {
    t.data.push_back(k * kStep);
    for (int j = 0; j < 6; ++j) {
      q.data.push_back(q_value(k, j, s));
      e.data.push_back(e_value(k, j, s));
    }
  }
  result.series = {t, q, e};
  return result;
}

Provenance make_test_provenance(const Study& study) {
  return make_provenance(study, "wiresim run study.toml -o out.h5");
}

Study make_study() {
  Study study;
  study.path = "studies/test.toml";
  study.text = "# a test study\n[sweep]\n\"loads.body_weight\" = [800, 1000, 1200]\n"
               "\"controller.kind\" = [\"adaptive\", \"robust\"]\n";
  study.name = "test";
  study.base = paper_scenario();
  study.swept_keys = {"loads.body_weight", "controller.kind"};
  return study;
}

// --- small readers on the HDF5 C API for the checks ---------------------------------------

std::string read_string_attribute(hid_t loc, const char* name) {
  const hid_t attr = H5Aopen(loc, name, H5P_DEFAULT);
  if (attr < 0) throw std::runtime_error(std::string("no attribute ") + name);
  const hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, H5T_VARIABLE);
  H5Tset_cset(type, H5T_CSET_UTF8);
  char* text = nullptr;
  const herr_t status = H5Aread(attr, type, &text);
  std::string out = text ? text : "";
  H5free_memory(text);
  H5Tclose(type);
  H5Aclose(attr);
  if (status < 0) throw std::runtime_error(std::string("cannot read ") + name);
  return out;
}

double read_double_attribute(hid_t loc, const char* name) {
  const hid_t attr = H5Aopen(loc, name, H5P_DEFAULT);
  if (attr < 0) throw std::runtime_error(std::string("no attribute ") + name);
  double v = 0.0;
  H5Aread(attr, H5T_NATIVE_DOUBLE, &v);
  H5Aclose(attr);
  return v;
}

std::vector<hsize_t> dataset_shape(hid_t set) {
  const hid_t space = H5Dget_space(set);
  const int rank = H5Sget_simple_extent_ndims(space);
  std::vector<hsize_t> dims(static_cast<std::size_t>(std::max(rank, 0)));
  H5Sget_simple_extent_dims(space, dims.data(), nullptr);
  H5Sclose(space);
  return dims;
}

std::vector<double> read_doubles(hid_t loc, const char* name) {
  const hid_t set = H5Dopen2(loc, name, H5P_DEFAULT);
  if (set < 0) throw std::runtime_error(std::string("no dataset ") + name);
  std::size_t n = 1;
  for (hsize_t d : dataset_shape(set)) n *= d;
  std::vector<double> v(n);
  H5Dread(set, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
  H5Dclose(set);
  return v;
}

bool link_exists(hid_t loc, const char* path) { return H5Lexists(loc, path, H5P_DEFAULT) > 0; }

/// Writes three run files (800 N adaptive, 1000 N robust, 1200 N adaptive; the last one with
/// 3001 samples, more than one chunk) and assembles them into `study.h5`.
struct ThreeRunStudy {
  explicit ThreeRunStudy(const TempDir& dir) : study(make_study()) {
    provenance = make_test_provenance(study);
    const double weights[] = {800.0, 1000.0, 1200.0};
    const char* kinds[] = {"adaptive", "robust", "adaptive"};
    const std::size_t samples[] = {101, 101, 3001};
    for (int i = 0; i < 3; ++i) {
      specs.push_back(make_spec(i, weights[i], kinds[i]));
      results.push_back(make_result(specs.back(), samples[i], 1.0 + i));
      run_files.push_back(dir.file(specs.back().id + ".h5"));
      write_run_file(run_files.back(), specs.back(), results.back(), provenance);
    }
    output = dir.file("study.h5");
    assemble_study_file(output, study, run_files, provenance);
  }
  Study study;
  Provenance provenance;
  std::vector<RunSpec> specs;
  std::vector<RunResult> results;
  std::vector<std::string> run_files;
  std::string output;
};

// --- tests ----------------------------------------------------------------------------------

TEST(ResultsFile, RunFileIsRenamedFromPartAndItsSummaryReadsBackExactly) {
  TempDir dir;
  const Study study = make_study();
  const RunSpec spec = make_spec(1, 1000.0, "robust");
  const RunResult result = make_result(spec, 101, 2.0);
  const std::string path = dir.file("run-00001.h5");
  write_run_file(path, spec, result, make_test_provenance(study));

  EXPECT_TRUE(fs::exists(path));
  EXPECT_FALSE(fs::exists(path + ".part"));

  const RunSummary back = read_run_summary(path);
  const RunSummary& want = result.summary;
  EXPECT_EQ(back.id, "run-00001");
  EXPECT_EQ(back.status, RunStatus::chattering);
  EXPECT_EQ(back.message, want.message);
  EXPECT_EQ(back.t_end, want.t_end);
  EXPECT_EQ(back.wall_time, want.wall_time);
  EXPECT_EQ(back.metrics.rms_position_manoeuvre, 2.2);
  EXPECT_EQ(back.metrics.max_position_manoeuvre, want.metrics.max_position_manoeuvre);
  EXPECT_EQ(back.metrics.rms_position, want.metrics.rms_position);
  EXPECT_EQ(back.metrics.max_position, want.metrics.max_position);
  EXPECT_EQ(back.metrics.final_position, want.metrics.final_position);
  EXPECT_EQ(back.metrics.rms_attitude_manoeuvre, want.metrics.rms_attitude_manoeuvre);
  EXPECT_EQ(back.metrics.max_attitude_manoeuvre, want.metrics.max_attitude_manoeuvre);
  EXPECT_EQ(back.metrics.rms_attitude, want.metrics.rms_attitude);
  EXPECT_EQ(back.metrics.max_attitude, want.metrics.max_attitude);
  EXPECT_EQ(back.metrics.final_attitude, 5.0);

  const Assumptions& a = back.assumptions;
  EXPECT_FALSE(a.loads_within_bounds);
  EXPECT_EQ(a.worst_bound_ratio, 2.5);
  EXPECT_TRUE(a.wires_pulling);
  EXPECT_EQ(a.min_tension, 579.0);
  EXPECT_EQ(a.min_tension_wire, 2);
  EXPECT_EQ(a.min_tension_time, 3.25);
  EXPECT_TRUE(a.trolleys_on_rails);
  EXPECT_EQ(a.trolley_min, Vec3(-2.6, -1.0, 0.5));
  EXPECT_EQ(a.trolley_max, Vec3(8.4, 7.0, 6.5));
  EXPECT_TRUE(a.pitch_ok);
  EXPECT_EQ(a.worst_condition, 14.75);
  EXPECT_TRUE(a.projection_active);
  EXPECT_EQ(a.projection_clips, 17);

  const SolverStatistics& s = back.stats;
  EXPECT_EQ(s.steps, 1002);
  EXPECT_EQ(s.rhs_evals, 2002);
  EXPECT_EQ(s.jac_evals, 33);
  EXPECT_EQ(s.lin_setups, 404);
  EXPECT_EQ(s.nonlin_iters, 1505);
  EXPECT_EQ(s.nonlin_conv_fails, 6);
  EXPECT_EQ(s.err_test_fails, 7);
  EXPECT_EQ(s.root_evals, 888);
  EXPECT_EQ(s.restarts, 9);
  EXPECT_EQ(s.events, 10);
  EXPECT_EQ(s.recorded_events, 12);
  EXPECT_EQ(s.last_step, 1.5e-3);
  EXPECT_EQ(back.sliding_time, want.sliding_time);

  ASSERT_EQ(back.events.size(), 3u);
  EXPECT_EQ(back.events[1].t, 0.5);
  EXPECT_EQ(back.events[1].kind, EventKind::wire_push);
  EXPECT_EQ(back.events[1].index, 1);
  EXPECT_EQ(back.events[1].value, -12.5);
  EXPECT_EQ(back.events[2].kind, EventKind::trolley_back);
}

TEST(ResultsFile, RunFileHoldsTheResolvedScenarioAsParameters) {
  TempDir dir;
  const RunSpec spec = make_spec(0, 800.0, "robust");
  const std::string path = dir.file("run.h5");
  write_run_file(path, spec, make_result(spec, 11, 1.0), make_test_provenance(make_study()));

  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  const hid_t params = H5Gopen2(file, "/runs/run-00000/parameters", H5P_DEFAULT);
  ASSERT_GE(params, 0);
  const std::vector<double> origin = read_doubles(params, "geometry/rail_origin");
  ASSERT_EQ(origin.size(), 9u);
  const Geometry g = paper_geometry();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) EXPECT_EQ(origin[3 * i + j], g.rails[i].origin[j]);
  const std::vector<double> travel = read_doubles(params, "geometry/rail_travel");
  ASSERT_EQ(travel.size(), 6u);
  EXPECT_EQ(travel[0], -3.0);
  EXPECT_EQ(travel[1], 10.0);
  const std::vector<double> attachments = read_doubles(params, "geometry/attachments");
  EXPECT_EQ(attachments[2 * 3 + 1], -1.0);  // rho_3 = (0, -1, 0.3)

  const hid_t controller = H5Gopen2(params, "controller", H5P_DEFAULT);
  ASSERT_GE(controller, 0);
  EXPECT_EQ(read_string_attribute(controller, "kind"), "robust");
  EXPECT_EQ(read_string_attribute(controller, "layout"), "paper18");
  EXPECT_EQ(read_string_attribute(controller, "realisation"), "filippov");
  const hid_t loads = H5Gopen2(params, "loads", H5P_DEFAULT);
  EXPECT_EQ(read_string_attribute(loads, "model"), "paper");
  EXPECT_EQ(read_double_attribute(loads, "body_weight"), 800.0);
  const hid_t bound = H5Gopen2(controller, "bound", H5P_DEFAULT);
  EXPECT_EQ(read_double_attribute(bound, "mass"), 3.0);
  const hid_t solver = H5Gopen2(params, "solver", H5P_DEFAULT);
  // solver.method as the scenario holds it: the default "auto" (bdf for this filippov run,
  // erk for a sampled one: effective_method, issue 11).
  EXPECT_EQ(read_string_attribute(solver, "method"), "auto");
  EXPECT_EQ(read_double_attribute(solver, "rtol"), 1e-6);
  H5Gclose(solver);
  H5Gclose(bound);
  H5Gclose(loads);
  H5Gclose(controller);
  H5Gclose(params);
  EXPECT_EQ(read_string_attribute(file, "format"), "wiresim-run-3");
  H5Fclose(file);
}

TEST(ResultsFile, FailedRunWriteThrowsNamingTheFileAndLeavesNothingBehind) {
  TempDir dir;
  const RunSpec spec = make_spec(0, 800.0, "adaptive");
  RunResult bad = make_result(spec, 11, 1.0);
  bad.series[1].data.pop_back();  // q: 65 values, not a multiple of 6
  const std::string path = dir.file("run-00000.h5");
  try {
    write_run_file(path, spec, bad, make_test_provenance(make_study()));
    FAIL() << "expected an exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("run-00000.h5.part"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("series 'q'"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(path));
  EXPECT_FALSE(fs::exists(path + ".part"));

  const std::string nowhere = dir.file("no/such/dir/run.h5");
  try {
    write_run_file(nowhere, spec, make_result(spec, 11, 1.0), make_test_provenance(make_study()));
    FAIL() << "expected an exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("no/such/dir/run.h5.part"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(read_run_summary(dir.file("missing.h5")), std::runtime_error);
}

TEST(ResultsFile, StudyFileHoldsEveryRunGroupWithExactSeries) {
  TempDir dir;
  const ThreeRunStudy s(dir);
  EXPECT_TRUE(fs::exists(s.output));
  EXPECT_FALSE(fs::exists(s.output + ".part"));

  const hid_t file = H5Fopen(s.output.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  for (const auto& spec : s.specs) {
    const std::string run = "/runs/" + spec.id;
    EXPECT_TRUE(link_exists(file, run.c_str())) << run;
    EXPECT_TRUE(link_exists(file, (run + "/parameters").c_str())) << run;
    EXPECT_TRUE(link_exists(file, (run + "/events").c_str())) << run;
  }

  // Run 2: q has 3001 x 6 values, exactly as written; t is 1-D.
  const hid_t series = H5Gopen2(file, "/runs/run-00002/series", H5P_DEFAULT);
  ASSERT_GE(series, 0);
  const hid_t q = H5Dopen2(series, "q", H5P_DEFAULT);
  ASSERT_GE(q, 0);
  EXPECT_EQ(dataset_shape(q), (std::vector<hsize_t>{3001, 6}));
  const hid_t dcpl = H5Dget_create_plist(q);
  EXPECT_EQ(H5Pget_layout(dcpl), H5D_CHUNKED);
  hsize_t chunk[2] = {0, 0};
  EXPECT_EQ(H5Pget_chunk(dcpl, 2, chunk), 2);
  EXPECT_EQ(chunk[0], 1024u);
  EXPECT_EQ(chunk[1], 6u);
  EXPECT_EQ(H5Pget_nfilters(dcpl), 2);  // shuffle, deflate
  H5Pclose(dcpl);
  EXPECT_EQ(read_string_attribute(q, "unit"), "m, m, m, rad, rad, rad");
  H5Dclose(q);
  const std::vector<double> qv = read_doubles(series, "q");
  ASSERT_EQ(qv.size(), 3001u * 6u);
  for (std::size_t k : {0ul, 1ul, 1023ul, 1024ul, 3000ul})
    for (int j = 0; j < 6; ++j) EXPECT_EQ(qv[6 * k + j], q_value(k, j, 3.0)) << k << "," << j;
  const hid_t t = H5Dopen2(series, "t", H5P_DEFAULT);
  EXPECT_EQ(dataset_shape(t), (std::vector<hsize_t>{3001}));
  H5Dclose(t);
  const std::vector<double> tv = read_doubles(series, "t");
  EXPECT_EQ(tv[3000], 3000 * kStep);
  H5Gclose(series);

  // Run 0's events table: compound (t, kind, index, value).
  struct EventRow {
    double t;
    char kind[32];
    std::int32_t index;
    double value;
  };
  const hid_t events = H5Dopen2(file, "/runs/run-00000/events", H5P_DEFAULT);
  ASSERT_GE(events, 0);
  EXPECT_EQ(dataset_shape(events), (std::vector<hsize_t>{3}));
  const hid_t etype = H5Tcreate(H5T_COMPOUND, sizeof(EventRow));
  const hid_t kind = H5Tcopy(H5T_C_S1);
  H5Tset_size(kind, 32);
  H5Tset_cset(kind, H5T_CSET_UTF8);  // the file's strings are UTF-8; HDF5 won't convert ASCII
  H5Tinsert(etype, "t", HOFFSET(EventRow, t), H5T_NATIVE_DOUBLE);
  H5Tinsert(etype, "kind", HOFFSET(EventRow, kind), kind);
  H5Tinsert(etype, "index", HOFFSET(EventRow, index), H5T_NATIVE_INT32);
  H5Tinsert(etype, "value", HOFFSET(EventRow, value), H5T_NATIVE_DOUBLE);
  EventRow rows[3];
  ASSERT_GE(H5Dread(events, etype, H5S_ALL, H5S_ALL, H5P_DEFAULT, rows), 0);
  EXPECT_STREQ(rows[0].kind, "sliding_entry");
  EXPECT_EQ(rows[0].index, 3);
  EXPECT_EQ(rows[0].value, 0.99);
  EXPECT_EQ(rows[1].t, 0.5);
  EXPECT_STREQ(rows[1].kind, "wire_push");
  H5Tclose(kind);
  H5Tclose(etype);
  H5Dclose(events);

  // Run attributes survive the copy.
  const hid_t run1 = H5Gopen2(file, "/runs/run-00001", H5P_DEFAULT);
  EXPECT_EQ(read_string_attribute(run1, "status"), "chattering");
  EXPECT_EQ(read_double_attribute(run1, "rms_position"), 1.3 * 2.0);
  EXPECT_EQ(read_double_attribute(run1, "solver_steps"), 1002.0);
  H5Gclose(run1);
  H5Fclose(file);
}

/// The layout of a dataset: its chunk dimensions and its filters, in order.
struct Layout {
  H5D_layout_t layout = H5D_LAYOUT_ERROR;
  std::vector<hsize_t> chunk;
  std::vector<H5Z_filter_t> filters;
};

Layout layout_of(hid_t loc, const char* name) {
  Layout out;
  const hid_t set = H5Dopen2(loc, name, H5P_DEFAULT);
  const hid_t dcpl = H5Dget_create_plist(set);
  out.layout = H5Pget_layout(dcpl);
  if (out.layout == H5D_CHUNKED) {
    out.chunk.assign(2, 0);
    out.chunk.resize(static_cast<std::size_t>(H5Pget_chunk(dcpl, 2, out.chunk.data())));
  }
  for (int k = 0; k < H5Pget_nfilters(dcpl); ++k) {
    unsigned flags = 0, config = 0;
    std::size_t n = 0;
    out.filters.push_back(
        H5Pget_filter2(dcpl, static_cast<unsigned>(k), &flags, &n, nullptr, 0, nullptr, &config));
  }
  H5Pclose(dcpl);
  H5Dclose(set);
  return out;
}

// docs/results-format.md, series: a series under 64 kB (rows x width x 8 bytes) is one chunk of
// the whole series with a Fletcher-32 checksum; from 64 kB on, chunks of 1024 rows, shuffled and
// deflated. q (6 columns) crosses the line between 1365 rows (65 520 bytes) and 1366 (65 568);
// t (1 column) stays below it. Both layouts read back bit for bit, in the run file and in the
// study file (H5Ocopy keeps them).
TEST(ResultsFile, SmallSeriesAreOneChecksummedChunkLargeOnesDeflatedAndBothReadBackExactly) {
  TempDir dir;
  const Study study = make_study();
  const Provenance prov = make_test_provenance(study);
  const std::size_t samples[] = {101, 1365, 1366, 3001};
  std::vector<std::string> files;
  for (int i = 0; i < 4; ++i) {
    const RunSpec spec = make_spec(i, 800.0 + 100 * i, "adaptive");
    files.push_back(dir.file(spec.id + ".h5"));
    write_run_file(files.back(), spec, make_result(spec, samples[i], 1.0 + i), prov);
  }
  const std::string out = dir.file("study.h5");
  assemble_study_file(out, study, files, prov);
  for (const std::string& path : {files[0], files[1], files[2], files[3], out}) {
    const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    ASSERT_GE(file, 0) << path;
    for (int i = 0; i < 4; ++i) {
      const std::string id = "run-0000" + std::to_string(i);
      if (path != out && path != files[i]) continue;
      const hid_t series = H5Gopen2(file, ("/runs/" + id + "/series").c_str(), H5P_DEFAULT);
      ASSERT_GE(series, 0) << path << " " << id;
      const hsize_t n = samples[i];
      const bool small = n * 6 * 8 < 65536;
      const Layout q = layout_of(series, "q");
      EXPECT_EQ(q.layout, H5D_CHUNKED) << id;
      if (small) {
        EXPECT_EQ(q.chunk, (std::vector<hsize_t>{n, 6})) << id;
        EXPECT_EQ(q.filters, std::vector<H5Z_filter_t>{H5Z_FILTER_FLETCHER32}) << id;
      } else {
        EXPECT_EQ(q.chunk, (std::vector<hsize_t>{std::min<hsize_t>(n, 1024), 6})) << id;
        EXPECT_EQ(q.filters, (std::vector<H5Z_filter_t>{H5Z_FILTER_SHUFFLE, H5Z_FILTER_DEFLATE}))
            << id;
      }
      const Layout t = layout_of(series, "t");
      EXPECT_EQ(t.chunk, std::vector<hsize_t>{n}) << id;
      EXPECT_EQ(t.filters, std::vector<H5Z_filter_t>{H5Z_FILTER_FLETCHER32}) << id;
      const std::vector<double> qv = read_doubles(series, "q");
      const std::vector<double> ev = read_doubles(series, "e");
      const std::vector<double> tv = read_doubles(series, "t");
      ASSERT_EQ(qv.size(), n * 6);
      ASSERT_EQ(ev.size(), n * 6);
      ASSERT_EQ(tv.size(), n);
      const double scale = 1.0 + i;
      for (std::size_t k = 0; k < n; ++k) {
        EXPECT_EQ(tv[k], k * kStep) << id << " " << k;
        for (int j = 0; j < 6; ++j) {
          ASSERT_EQ(qv[6 * k + j], q_value(k, j, scale)) << id << " " << k << "," << j;
          ASSERT_EQ(ev[6 * k + j], e_value(k, j, scale)) << id << " " << k << "," << j;
        }
      }
      H5Gclose(series);
    }
    H5Fclose(file);
  }
}

// The batch runner's path: StudyFileAssembler::write_run leaves the run file complete as
// NAME.part (not yet synced or renamed) and copies its group into the study file from the open
// run file; commit_run_files renames it and reports each rename. The study file equals one
// assembled from run files written by write_run_file, run by run and value by value.
TEST(ResultsFile, WriteRunLeavesAPartThatCommitRenamesAndAssemblesTheSameStudyFile) {
  TempDir dir;
  const Study study = make_study();
  const Provenance prov = make_test_provenance(study);
  std::vector<std::string> files;
  std::vector<std::string> ref_files;
  const std::string out = dir.file("study.h5");
  {
    StudyFileAssembler assembler(out, prov);
    for (int i = 0; i < 3; ++i) {
      const RunSpec spec = make_spec(i, 800.0 + 200 * i, i == 1 ? "robust" : "adaptive");
      const RunResult result = make_result(spec, i == 2 ? 3001 : 101, 1.0 + i);
      files.push_back(dir.file(spec.id + ".h5"));
      bool written = false;
      assembler.write_run(files.back(), spec, result, written);
      EXPECT_TRUE(written);
      EXPECT_TRUE(fs::exists(files.back() + ".part"));
      EXPECT_FALSE(fs::exists(files.back()));
      ref_files.push_back(dir.file("ref-" + spec.id + ".h5"));
      write_run_file(ref_files.back(), spec, result, prov);
    }
    // Each rename is reported as it happens (the batch's manifest lines follow them one by
    // one): at the call for file i, files up to i are renamed and the later ones still .part.
    std::vector<std::size_t> reported;
    commit_run_files(files, [&](std::size_t i) {
      reported.push_back(i);
      for (std::size_t k = 0; k < files.size(); ++k) {
        EXPECT_EQ(fs::exists(files[k]), k <= i) << i << " " << k;
        EXPECT_EQ(fs::exists(files[k] + ".part"), k > i) << i << " " << k;
      }
    });
    EXPECT_EQ(reported, (std::vector<std::size_t>{0, 1, 2}));
    assembler.finish(study);
  }
  for (const auto& f : files) {
    EXPECT_TRUE(fs::exists(f)) << f;
    EXPECT_FALSE(fs::exists(f + ".part")) << f;
    EXPECT_EQ(read_run_summary(f).id, read_run_summary(ref_files[&f - files.data()]).id);
  }
  const std::string ref = dir.file("ref.h5");
  assemble_study_file(ref, study, ref_files, prov);
  const StudyFileContents a = read_study_file(out), b = read_study_file(ref);
  ASSERT_EQ(a.runs.size(), 3u);
  ASSERT_EQ(b.runs.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(a.runs[i].id, b.runs[i].id);
    EXPECT_EQ(a.runs[i].status, b.runs[i].status);
    EXPECT_EQ(a.runs[i].metrics.rms_position, b.runs[i].metrics.rms_position);
    EXPECT_EQ(a.runs[i].stats.steps, b.runs[i].stats.steps);
    EXPECT_EQ(a.swept[i], b.swept[i]);
  }
  const hid_t fa = H5Fopen(out.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  const hid_t fb = H5Fopen(ref.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  for (int i = 0; i < 3; ++i)
    for (const char* ch : {"t", "q", "e"}) {
      const std::string name = "/runs/run-0000" + std::to_string(i) + "/series/" + ch;
      EXPECT_EQ(read_doubles(fa, name.c_str()), read_doubles(fb, name.c_str())) << name;
    }
  H5Fclose(fa);
  H5Fclose(fb);
}

TEST(ResultsFile, StudyRootAttributesHoldTheProvenance) {
  TempDir dir;
  const ThreeRunStudy s(dir);
  const hid_t file = H5Fopen(s.output.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  EXPECT_EQ(read_string_attribute(file, "study_text"), s.study.text);
  EXPECT_EQ(read_string_attribute(file, "study_path"), "studies/test.toml");
  EXPECT_EQ(read_string_attribute(file, "study_hash"), s.provenance.study_hash);
  EXPECT_EQ(read_string_attribute(file, "format"), "wiresim-study-4");
  EXPECT_EQ(read_string_attribute(file, "command_line"), "wiresim run study.toml -o out.h5");
  EXPECT_EQ(read_string_attribute(file, "created"), s.provenance.created);
  EXPECT_FALSE(read_string_attribute(file, "engine_version").empty());
  EXPECT_FALSE(read_string_attribute(file, "git_revision").empty());
  EXPECT_EQ(read_double_attribute(file, "run_count"), 3.0);
  H5Fclose(file);
}

TEST(ResultsFile, SummaryTableHasOneRowPerRunWithSweptValuesAndMetrics) {
  TempDir dir;
  const ThreeRunStudy s(dir);
  const hid_t file = H5Fopen(s.output.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  const hid_t summary = H5Dopen2(file, "summary", H5P_DEFAULT);
  ASSERT_GE(summary, 0);
  EXPECT_EQ(dataset_shape(summary), (std::vector<hsize_t>{3}));

  // The stored types: body weight numeric, controller kind a string.
  const hid_t ftype = H5Dget_type(summary);
  const int weight_member = H5Tget_member_index(ftype, "loads.body_weight");
  ASSERT_GE(weight_member, 0);
  EXPECT_EQ(H5Tget_member_class(ftype, static_cast<unsigned>(weight_member)), H5T_FLOAT);
  const int kind_member = H5Tget_member_index(ftype, "controller.kind");
  ASSERT_GE(kind_member, 0);
  EXPECT_EQ(H5Tget_member_class(ftype, static_cast<unsigned>(kind_member)), H5T_STRING);
  for (const char* name : {"id", "index", "status", "message", "rms_position_manoeuvre",
                           "final_attitude", "min_tension", "min_tension_wire", "wires_pulling",
                           "trolleys_on_rails", "loads_within_bounds", "worst_bound_ratio",
                           "worst_condition", "projection_active", "events",
                           "sliding_time_total", "solver_steps", "solver_recorded_events",
                           "wall_time"})
    EXPECT_GE(H5Tget_member_index(ftype, name), 0) << name;
  H5Tclose(ftype);

  // Read a subset of the columns by name (HDF5 matches compound members by name).
  struct Row {
    char id[16];
    std::int32_t index;
    double body_weight;
    char kind[16];
    char status[16];
    char message[200];
    double rms_position;
    double min_tension;
    std::uint8_t wires_pulling;
    std::int64_t events;
    double sliding_time_total;
    std::int64_t solver_steps;
  };
  auto text = [](std::size_t n) {
    const hid_t t = H5Tcopy(H5T_C_S1);
    H5Tset_size(t, n);
    H5Tset_cset(t, H5T_CSET_UTF8);
    return t;
  };
  const hid_t s16 = text(16), s200 = text(200);
  const hid_t mtype = H5Tcreate(H5T_COMPOUND, sizeof(Row));
  H5Tinsert(mtype, "id", HOFFSET(Row, id), s16);
  H5Tinsert(mtype, "index", HOFFSET(Row, index), H5T_NATIVE_INT32);
  H5Tinsert(mtype, "loads.body_weight", HOFFSET(Row, body_weight), H5T_NATIVE_DOUBLE);
  H5Tinsert(mtype, "controller.kind", HOFFSET(Row, kind), s16);
  H5Tinsert(mtype, "status", HOFFSET(Row, status), s16);
  H5Tinsert(mtype, "message", HOFFSET(Row, message), s200);
  H5Tinsert(mtype, "rms_position", HOFFSET(Row, rms_position), H5T_NATIVE_DOUBLE);
  H5Tinsert(mtype, "min_tension", HOFFSET(Row, min_tension), H5T_NATIVE_DOUBLE);
  H5Tinsert(mtype, "wires_pulling", HOFFSET(Row, wires_pulling), H5T_NATIVE_UINT8);
  H5Tinsert(mtype, "events", HOFFSET(Row, events), H5T_NATIVE_INT64);
  H5Tinsert(mtype, "sliding_time_total", HOFFSET(Row, sliding_time_total), H5T_NATIVE_DOUBLE);
  H5Tinsert(mtype, "solver_steps", HOFFSET(Row, solver_steps), H5T_NATIVE_INT64);
  Row rows[3];
  ASSERT_GE(H5Dread(summary, mtype, H5S_ALL, H5S_ALL, H5P_DEFAULT, rows), 0);
  const double weights[] = {800.0, 1000.0, 1200.0};
  const char* kinds[] = {"adaptive", "robust", "adaptive"};
  for (int i = 0; i < 3; ++i) {
    EXPECT_STREQ(rows[i].id, s.specs[i].id.c_str());
    EXPECT_EQ(rows[i].index, i);
    EXPECT_EQ(rows[i].body_weight, weights[i]);
    EXPECT_STREQ(rows[i].kind, kinds[i]);
    EXPECT_EQ(rows[i].rms_position, 1.3 * (1.0 + i));
    EXPECT_EQ(rows[i].min_tension, 289.5 * (1.0 + i));
    EXPECT_EQ(rows[i].wires_pulling, i == 2 ? 0 : 1);
    EXPECT_EQ(rows[i].events, 10);
    EXPECT_EQ(rows[i].sliding_time_total, 7.875);
    EXPECT_EQ(rows[i].solver_steps, 1001 + i);
  }
  EXPECT_STREQ(rows[0].status, "ok");
  EXPECT_STREQ(rows[1].status, "chattering");
  EXPECT_STREQ(rows[1].message, "chattering: 201 events in 0.05 s at t = 0.73");
  EXPECT_STREQ(rows[0].message, "");
  EXPECT_FALSE(read_string_attribute(summary, "columns_doc").empty());
  H5Tclose(mtype);
  H5Tclose(s16);
  H5Tclose(s200);
  H5Dclose(summary);
  H5Fclose(file);
}

TEST(ResultsFile, LongTextsAreWholeInAttributesAndCutAtACharacterInTheSummary) {
  TempDir dir;
  Study study = make_study();
  study.text = std::string(200000, '#') + "\n";  // larger than an object header (64 KiB)
  const RunSpec spec = make_spec(0, 800.0, "adaptive");
  RunResult result = make_result(spec, 11, 1.0);
  // 15 + 7 * 21 bytes, then a 2-byte character at bytes 159 and 160: the cut must drop it.
  std::string message = "chattering at: ";
  while (message.size() < 300) message += "|theta| = 1.4 rad \u03b8 ";  // 21 bytes each
  ASSERT_EQ(message.compare(159, 2, "\u03b8"), 0);
  result.summary.message = message;
  const std::string run = dir.file("run.h5"), out = dir.file("study.h5");
  const Provenance provenance = make_provenance(study, "");
  write_run_file(run, spec, result, provenance);
  EXPECT_EQ(read_run_summary(run).message, message);
  assemble_study_file(out, study, {run}, provenance);

  const hid_t file = H5Fopen(out.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  EXPECT_EQ(read_string_attribute(file, "study_text"), study.text);
  const hid_t group = H5Gopen2(file, "/runs/run-00000", H5P_DEFAULT);
  EXPECT_EQ(read_string_attribute(group, "message"), message);
  H5Gclose(group);
  struct Row {
    char message[161];
  };
  const hid_t s161 = H5Tcopy(H5T_C_S1);
  H5Tset_size(s161, 161);
  H5Tset_cset(s161, H5T_CSET_UTF8);
  const hid_t type = H5Tcreate(H5T_COMPOUND, sizeof(Row));
  H5Tinsert(type, "message", HOFFSET(Row, message), s161);
  const hid_t summary = H5Dopen2(file, "summary", H5P_DEFAULT);
  Row row{};
  ASSERT_GE(H5Dread(summary, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, &row), 0);
  const std::string cut(row.message);
  EXPECT_EQ(cut.size(), 159u);
  EXPECT_EQ(message.compare(0, cut.size(), cut), 0);
  EXPECT_NE(static_cast<unsigned char>(message[cut.size()]) & 0xC0, 0x80);  // at a boundary
  H5Dclose(summary);
  H5Tclose(type);
  H5Tclose(s161);
  H5Fclose(file);
}

TEST(ResultsFile, AssembleRefusesARunFileOfAnotherStudy) {
  TempDir dir;
  const Study study = make_study();
  Study other = study;
  other.text += "# changed\n";
  const RunSpec a = make_spec(0, 800.0, "adaptive"), b = make_spec(1, 1000.0, "robust");
  const std::string fa = dir.file("a.h5"), fb = dir.file("b.h5");
  write_run_file(fa, a, make_result(a, 11, 1.0), make_provenance(study, ""));
  write_run_file(fb, b, make_result(b, 11, 1.0), make_provenance(other, ""));
  const std::string out = dir.file("study.h5");
  EXPECT_THROW(assemble_study_file(out, study, {fa, fb}, make_provenance(study, "")),
               std::runtime_error);
  EXPECT_THROW(assemble_study_file(out, study, {fa, fa}, make_provenance(study, "")),
               std::runtime_error);  // the same run twice
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(out + ".part"));
}

TEST(ResultsFile, NoHdf5ObjectIsLeftOpenAfterSuccessOrFailure) {
  TempDir dir;
  const ssize_t before = H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_ALL);
  { const ThreeRunStudy s(dir); }
  EXPECT_EQ(H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_ALL), before);
  const RunSpec spec = make_spec(7, 800.0, "adaptive");
  RunResult bad = make_result(spec, 11, 1.0);
  bad.series.push_back(bad.series[1]);  // a second channel 'q': fails deep inside the file
  EXPECT_THROW(write_run_file(dir.file("bad.h5"), spec, bad, make_provenance(make_study(), "")),
               std::runtime_error);
  EXPECT_FALSE(fs::exists(dir.file("bad.h5.part")));
  EXPECT_EQ(H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_ALL), before);
}

TEST(ResultsFile, ProvenanceHashIsFnv1a64OfTheStudyTextAndTimeIsIso8601Utc) {
  Study study;
  study.path = "x.toml";
  study.text = "";
  EXPECT_EQ(make_provenance(study, "").study_hash, "cbf29ce484222325");  // FNV-1a 64 offset
  study.text = "a";
  const Provenance p = make_provenance(study, "wiresim run x.toml");
  EXPECT_EQ(p.study_hash, "af63dc4c8601ec8c");  // published FNV-1a 64 test vector
  EXPECT_EQ(p.study_path, "x.toml");
  EXPECT_EQ(p.study_text, "a");
  EXPECT_EQ(p.command_line, "wiresim run x.toml");
  EXPECT_TRUE(std::regex_match(p.created, std::regex(R"(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ)")))
      << p.created;
  EXPECT_FALSE(p.engine_version.empty());
}

TEST(ResultsFile, RunStatusAndEventKindHaveTheirStudyFileNames) {
  EXPECT_STREQ(to_string(RunStatus::ok), "ok");
  EXPECT_STREQ(to_string(RunStatus::solver_failure), "solver_failure");
  EXPECT_STREQ(to_string(RunStatus::pitch_guard), "pitch_guard");
  EXPECT_STREQ(to_string(EventKind::sliding_exit), "sliding_exit");
  EXPECT_STREQ(to_string(EventKind::wire_pull), "wire_pull");
}

TEST(ResultsFile, StudyFileOpensWithH5pyAndTheSummaryBecomesATable) {
  const char* python = "/usr/bin/python3";
  if (std::system("/usr/bin/python3 -c 'import h5py, numpy' >/dev/null 2>&1") != 0)
    GTEST_SKIP() << python << " with h5py and numpy is not available";
  TempDir dir;
  const ThreeRunStudy s(dir);
  const std::string script = dir.file("check.py");
  std::ofstream(script) << R"PY(
import sys
import h5py, numpy as np
with h5py.File(sys.argv[1], "r") as f:
    assert f.attrs["format"] == "wiresim-study-4", f.attrs["format"]
    assert f.attrs["run_count"] == 3
    table = f["summary"][()]
    assert table.shape == (3,)
    ids = [x.decode() for x in table["id"]]
    assert ids == ["run-00000", "run-00001", "run-00002"], ids
    assert list(table["loads.body_weight"]) == [800.0, 1000.0, 1200.0]
    assert [x.decode() for x in table["controller.kind"]] == ["adaptive", "robust", "adaptive"]
    assert np.allclose(table["rms_position"], [1.3, 2.6, 3.9], rtol=0, atol=1e-15)
    q = f["runs/run-00002/series/q"]
    assert q.shape == (3001, 6) and q.attrs["unit"] == "m, m, m, rad, rad, rad"
    t = f["runs/run-00002/series/t"][()]
    assert t.shape == (3001,) and t[-1] == 3000 * 0.01
    ev = f["runs/run-00000/events"][()]
    assert ev["kind"][1] == b"wire_push" and ev["value"][1] == -12.5
    swept = [x.decode() if isinstance(x, bytes) else x
             for x in f["runs/run-00001/parameters"].attrs["swept"]]
    assert swept == ["loads.body_weight=1000", "controller.kind=robust"], swept
    try:
        import pandas as pd
    except ImportError:
        pd = None
    if pd is not None:
        df = pd.DataFrame(table)
        for c in df.columns:
            if df[c].dtype == object:
                df[c] = df[c].str.decode("utf-8")
        assert list(df["id"]) == ids
        assert df.loc[df["controller.kind"] == "robust", "status"].item() == "chattering"
print("ok")
)PY";
  const std::string log = dir.file("check.log");
  const std::string command =
      std::string(python) + " " + script + " " + s.output + " >" + log + " 2>&1";
  const int status = std::system(command.c_str());
  std::ifstream in(log);
  const std::string output((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(status, 0) << output;
  EXPECT_NE(output.find("ok"), std::string::npos) << output;
}

TEST(ResultsFile, PlotScriptsDrawEveryRunAndTheSummaryOfAStudyFile) {
  if (std::system("/usr/bin/python3 -c 'import h5py, numpy, matplotlib' >/dev/null 2>&1") != 0)
    GTEST_SKIP() << "/usr/bin/python3 with h5py, numpy and matplotlib is not available";
  TempDir dir;
  const ThreeRunStudy s(dir);
  const std::string scripts = std::string(WIRESIM_SOURCE_DIR) + "/scripts/";
  const std::string out = dir.file("plots");
  const std::string log = dir.file("plots.log");
  auto run = [&](const std::string& args) {
    const std::string command = "/usr/bin/python3 " + args + " >" + log + " 2>&1";
    const int status = std::system(command.c_str());
    std::ifstream in(log);
    const std::string output((std::istreambuf_iterator<char>(in)),
                             std::istreambuf_iterator<char>());
    EXPECT_EQ(status, 0) << command << "\n" << output;
    return output;
  };
  const std::string errors = run(scripts + "plot_errors.py " + s.output + " -o " + out);
  for (const char* png : {"study-run-00000-errors.png", "study-run-00001-errors.png",
                          "study-run-00002-errors.png", "study-errors-overlay.png"}) {
    EXPECT_TRUE(fs::exists(out + "/" + png)) << png;
    EXPECT_NE(errors.find(out + "/" + png), std::string::npos) << errors;
  }
  run(scripts + "plot_errors.py " + s.output + " -o " + out + "/one --runs run-00001");
  EXPECT_TRUE(fs::exists(out + "/one/study-run-00001-errors.png"));
  EXPECT_FALSE(fs::exists(out + "/one/study-run-00000-errors.png"));

  const std::string summary = run(scripts + "plot_summary.py " + s.output + " -o " + out);
  const std::string png = out + "/study-rms_position-vs-loads.body_weight.png";
  EXPECT_TRUE(fs::exists(png));
  EXPECT_NE(summary.find(png), std::string::npos) << summary;
  EXPECT_GT(fs::file_size(png), 10000u);
}

}  // namespace
}  // namespace wiresim
