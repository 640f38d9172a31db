// Golden files: every shipped study (except the 1000-run gait_throughput) run by the current
// build must reproduce the committed result files in tests/data/golden/ bit for bit: every
// dataset, every attribute and every compound column, except the ones that record when and how
// the run was made (wall time, creation time, command line, git revision).
//
// The golden files are made by hand only (tests/data/golden/regenerate.sh), before a change that
// must not alter results; a change that alters them on purpose regenerates them and says why.
// Two lists below are the only way to relax the comparison, each entry with its reason:
//   kAllowedAdditions: objects, attributes or compound columns that the current build may write
//                      and the golden file does not have (a new channel, a new summary column);
//   kRelaxed:          datasets/attributes whose floating-point values may differ in the last
//                      bits because arithmetic was deliberately reordered; compared at 1e-12
//                      relative. Counters (steps, events, restarts) are never relaxed.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <regex>
#include <set>
#include <string>
#include <vector>

#include "cli_run.hpp"

namespace {

// Written by when and how the run was made, never compared.
const std::set<std::string> kWhenAndHow{"wall_time", "created", "command_line", "git_revision"};
// A pinned copy of a study (tests/data/golden/bdf/) also has its own text, path and hash.
const std::set<std::string> kPinnedCopy{"wall_time",  "created",    "command_line", "git_revision",
                                        "study_text", "study_path", "study_hash"};
// What compare_files ignores (kWhenAndHow, or kPinnedCopy for a pinned copy).
std::set<std::string> kIgnoredNames = kWhenAndHow;

// Regular expressions over keys: "/path" (object), "/path@attr" (attribute),
// "/path#column" or "/path@attr#column" (compound column).
// Empty since the golden files were regenerated for format 4 (see docs/results-format.md; format
// 3 was issue 10, results: one unit per
// column, max_tension, the elastic plant's rig_* columns, the full columns_doc). Before that
// they were format 1 and these lists allowed format 2's additions (the trolley extents and the
// limits verdict in /summary, /@limits_report) and the /@format change; the regeneration was
// checked object by object to differ from the format-1 files in exactly format 2's and format
// 3's items (the commit that regenerated them lists them). Add an entry only with its reason.
// Regenerated once more in the fourth session, after merging every branch, checked object by
// object against the files before: only /runs/*/parameters/controller@sample_switching (issue
// 12's new key, "sgn" everywhere) was added and /summary@columns_doc changed (a figure never
// measured is NaN); perf-ideal's earlier regeneration (ERK dense output of degree 3) changed the
// sampled runs' RHS counts and some event times by at most 1.6e-8 s, no trajectory.
// Fifth session (commit 60305ee): rig.h5 and paper_elastic.h5 regenerated for the elastic
// plant's band edge computed without cancellation (actuator_commands' det = |T x s|^2 instead
// of tt ss - ts^2), compared object by object: the rig results moved by <= 7e-6 of a series'
// largest value (2e-6 on metrics), the diverging paper_elastic run by <= 5e-4 in its last
// milliseconds; the ideal-plant files unchanged.
// Seventh session: every file regenerated for cond(B) computed exactly, ||B||_1 ||B^-1||_1 from
// the LU's inverse, instead of Hager's estimate (issue 11; docs/model.md, "Metrics"), compared
// object by object: only worst_condition (up by at most 1.2e-3 relative, down by at most
// 4e-16), the cond_B series (up by at most a factor 3.3 at single samples), the two texts that
// name it (/summary@columns_doc, cond_B's description) and the provenance attributes changed.
// Eighth session: every file regenerated for solver.wire_solve = "reduced" (B u = [w; 0] by a
// 6 x 6 LU after T3 = f - T1 - T2, issue 11; geometry.hpp), compared object by object: the same
// studies with wire_solve = "full" reproduce the files before bit for bit (apart from wall
// times, study text and hash and the new parameters/solver@wire_solve); with "reduced" the
// ideal-plant series moved by at most 5.1e-11 of a series' largest value (trolley; tension
// 1.4e-13; e 9e-13 in the sampled runs, whose plant applies B's wrench of the held u_k, and
// where events restart a run), event times by at most 1.3e-12 s (one repeated trolley_limit at
// the same instant of gait_sweep's run-00034 is now recorded once), and the elastic files by at
// most 2.5e-5 of e's largest value (rig.h5; a run's rms position by 3.3e-7 relative), the
// diverging paper_elastic run by 3.4e-5, one of its unrealisable events moving by 3.3 ms.
// Ninth session: every file regenerated for cond(B)'s inverse taken column by column
// (WireSolver::inverse(): nine 6 x 1 solves of the reduced LU instead of one 6 x 9 solve, whose
// generic triangular-matrix path cost more than the nine together; issue 11, BM_WireSolve
// 569 -> 463 ns with cond), compared object by object: only the cond(B) outputs changed, by
// at most 5.5e-16 relative (runs/*@worst_condition, /summary#worst_condition, the cond_B
// series), and the provenance attributes; nothing else, on either plant.
const std::vector<std::string> kAllowedAdditions{};
// Attributes whose value changed on purpose: {key, golden value, current value}.
struct ChangedValue {
  std::string key, golden, now;
};
const std::vector<ChangedValue> kChangedValues{};
const std::vector<std::string> kRelaxed{};

bool matches_any(const std::vector<std::string>& patterns, const std::string& key) {
  for (const auto& p : patterns)
    if (std::regex_match(key, std::regex(p))) return true;
  return false;
}

// One leaf column of a dataset or attribute, in a canonical form.
struct Column {
  H5T_class_t cls = H5T_NO_CLASS;
  std::vector<double> reals;
  std::vector<long long> ints;
  std::vector<std::string> strings;
  std::vector<hsize_t> dims;
};

struct Reader {
  hid_t obj;
  bool attribute;
  hid_t space() const { return attribute ? H5Aget_space(obj) : H5Dget_space(obj); }
  hid_t type() const { return attribute ? H5Aget_type(obj) : H5Dget_type(obj); }
  herr_t read(hid_t mem, void* buf) const {
    return attribute ? H5Aread(obj, mem, buf)
                     : H5Dread(obj, mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf);
  }
};

// A memory type holding only `member` of a compound, at offset 0 (a partial compound read), or
// the leaf type itself when `member` is empty.
hid_t wrap(hid_t leaf, const std::string& member) {
  if (member.empty()) return H5Tcopy(leaf);
  const hid_t c = H5Tcreate(H5T_COMPOUND, H5Tget_size(leaf));
  H5Tinsert(c, member.c_str(), 0, leaf);
  return c;
}

bool read_column(const Reader& r, hid_t leaf_file_type, const std::string& member, Column& col,
                 std::string& error) {
  const hid_t space = r.space();
  const int rank = H5Sget_simple_extent_ndims(space);
  col.dims.assign(rank > 0 ? rank : 0, 0);
  if (rank > 0) H5Sget_simple_extent_dims(space, col.dims.data(), nullptr);
  const auto n = static_cast<std::size_t>(H5Sget_simple_extent_npoints(space));
  H5Sclose(space);
  col.cls = H5Tget_class(leaf_file_type);
  bool ok = true;
  if (col.cls == H5T_FLOAT) {
    col.reals.resize(n);
    const hid_t m = wrap(H5T_NATIVE_DOUBLE, member);
    ok = n == 0 || r.read(m, col.reals.data()) >= 0;
    H5Tclose(m);
  } else if (col.cls == H5T_INTEGER || col.cls == H5T_ENUM || col.cls == H5T_BITFIELD) {
    col.ints.resize(n);
    const hid_t m = wrap(H5T_NATIVE_LLONG, member);
    ok = n == 0 || r.read(m, col.ints.data()) >= 0;
    H5Tclose(m);
  } else if (col.cls == H5T_STRING) {
    col.strings.resize(n);
    if (H5Tis_variable_str(leaf_file_type) > 0) {
      const hid_t s = H5Tcopy(H5T_C_S1);
      H5Tset_size(s, H5T_VARIABLE);
      H5Tset_cset(s, H5Tget_cset(leaf_file_type));  // no conversion between character sets
      const hid_t m = wrap(s, member);
      std::vector<char*> p(n, nullptr);
      ok = n == 0 || r.read(m, p.data()) >= 0;
      for (std::size_t i = 0; ok && i < n; ++i) col.strings[i] = p[i] ? p[i] : "";
      for (char* c : p) H5free_memory(c);
      H5Tclose(m);
      H5Tclose(s);
    } else {
      const std::size_t w = H5Tget_size(leaf_file_type);
      const hid_t s = H5Tcopy(H5T_C_S1);
      H5Tset_size(s, w);
      H5Tset_cset(s, H5Tget_cset(leaf_file_type));
      const hid_t m = wrap(s, member);
      std::vector<char> buf(n * w + 1, '\0');
      ok = n == 0 || r.read(m, buf.data()) >= 0;
      for (std::size_t i = 0; ok && i < n; ++i) {
        std::string v(buf.data() + i * w, w);
        v.erase(v.find_last_not_of(std::string("\0 ", 2)) + 1);
        col.strings[i] = v;
      }
      H5Tclose(m);
      H5Tclose(s);
    }
  } else {
    error = "unsupported HDF5 type class " + std::to_string(col.cls);
    return false;
  }
  if (!ok) error = "read failed";
  return ok;
}

// Every leaf column of a dataset or attribute: "" for a plain one, member names for a compound.
std::map<std::string, Column> read_columns(const Reader& r, std::string& error) {
  std::map<std::string, Column> out;
  const hid_t t = r.type();
  if (H5Tget_class(t) == H5T_COMPOUND) {
    const int nm = H5Tget_nmembers(t);
    for (int i = 0; i < nm; ++i) {
      char* name = H5Tget_member_name(t, static_cast<unsigned>(i));
      const hid_t mt = H5Tget_member_type(t, static_cast<unsigned>(i));
      Column c;
      if (!read_column(r, mt, name, c, error)) error = std::string(name) + ": " + error;
      out[name] = std::move(c);
      H5Tclose(mt);
      H5free_memory(name);
    }
  } else {
    Column c;
    read_column(r, t, "", c, error);
    out[""] = std::move(c);
  }
  H5Tclose(t);
  return out;
}

struct Comparison {
  std::vector<std::string> differences;
  int compared = 0;
  void differ(const std::string& key, const std::string& what) {
    if (differences.size() < 40) differences.push_back(key + ": " + what);
  }
};

std::string fmt(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

void compare_columns(const std::string& key, const std::map<std::string, Column>& gold,
                     const std::map<std::string, Column>& now, Comparison& cmp) {
  for (const auto& [member, g] : gold) {
    const std::string ckey = member.empty() ? key : key + "#" + member;
    if (kIgnoredNames.count(member)) continue;
    const auto it = now.find(member);
    if (it == now.end()) {
      cmp.differ(ckey, "missing in the current output");
      continue;
    }
    const Column& c = it->second;
    ++cmp.compared;
    if (g.dims != c.dims) {
      cmp.differ(ckey, "shape differs");
      continue;
    }
    if (g.cls != c.cls) {
      cmp.differ(ckey, "type class differs");
      continue;
    }
    const bool relaxed = matches_any(kRelaxed, ckey);
    for (std::size_t i = 0; i < g.reals.size(); ++i) {
      const double a = g.reals[i], b = c.reals[i];
      bool same = std::memcmp(&a, &b, sizeof a) == 0;
      if (!same && relaxed) same = std::abs(a - b) <= 1e-12 * std::max(std::abs(a), std::abs(b));
      if (!same) {
        cmp.differ(ckey, "element " + std::to_string(i) + ": golden " + fmt(a) + ", now " + fmt(b));
        break;
      }
    }
    if (g.ints != c.ints) cmp.differ(ckey, "integer values differ");
    for (std::size_t i = 0; i < g.strings.size(); ++i)
      if (g.strings[i] != c.strings[i]) {
        cmp.differ(ckey, "element " + std::to_string(i) + ": golden '" + g.strings[i] + "', now '" +
                             c.strings[i] + "'");
        break;
      }
  }
  for (const auto& [member, c] : now) {
    if (gold.count(member) || kIgnoredNames.count(member)) continue;
    const std::string ckey = key + "#" + member;
    if (!matches_any(kAllowedAdditions, ckey)) cmp.differ(ckey, "added (not in the allow-list)");
  }
}

std::vector<std::pair<std::string, H5O_type_t>> objects(hid_t file) {
  std::vector<std::pair<std::string, H5O_type_t>> out;
  H5Ovisit2(
      file, H5_INDEX_NAME, H5_ITER_INC,
      [](hid_t, const char* name, const H5O_info_t* info, void* data) -> herr_t {
        auto* v = static_cast<std::vector<std::pair<std::string, H5O_type_t>>*>(data);
        const std::string n = name;
        v->emplace_back(n == "." ? "/" : "/" + n, info->type);
        return 0;
      },
      &out, H5O_INFO_BASIC);
  return out;
}

std::vector<std::string> attribute_names(hid_t obj) {
  std::vector<std::string> out;
  H5Aiterate2(
      obj, H5_INDEX_NAME, H5_ITER_INC, nullptr,
      [](hid_t, const char* name, const H5A_info_t*, void* data) -> herr_t {
        static_cast<std::vector<std::string>*>(data)->push_back(name);
        return 0;
      },
      &out);
  return out;
}

Comparison compare_files(const std::string& golden, const std::string& current) {
  Comparison cmp;
  const hid_t fg = H5Fopen(golden.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  const hid_t fc = H5Fopen(current.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (fg < 0 || fc < 0) {
    cmp.differ(fg < 0 ? golden : current, "cannot open");
    if (fg >= 0) H5Fclose(fg);
    if (fc >= 0) H5Fclose(fc);
    return cmp;
  }
  const auto og = objects(fg), oc = objects(fc);
  std::set<std::string> gold_paths;
  for (const auto& [path, type] : og) gold_paths.insert(path);
  for (const auto& [path, type] : oc)
    if (!gold_paths.count(path) && !matches_any(kAllowedAdditions, path))
      cmp.differ(path, "added (not in the allow-list)");
  for (const auto& [path, type] : og) {
    if (H5Lexists(fc, path.c_str(), H5P_DEFAULT) <= 0 && path != "/") {
      cmp.differ(path, "missing in the current output");
      continue;
    }
    const hid_t a = H5Oopen(fg, path.c_str(), H5P_DEFAULT);
    const hid_t b = H5Oopen(fc, path.c_str(), H5P_DEFAULT);
    std::string err;
    if (type == H5O_TYPE_DATASET) {
      const auto g = read_columns({a, false}, err);
      const auto c = read_columns({b, false}, err);
      if (!err.empty()) cmp.differ(path, err);
      compare_columns(path, g, c, cmp);
    }
    const auto ag = attribute_names(a), ac = attribute_names(b);
    const std::set<std::string> ag_set(ag.begin(), ag.end());
    for (const auto& name : ac)
      if (!ag_set.count(name) && !kIgnoredNames.count(name) &&
          !matches_any(kAllowedAdditions, path + "@" + name))
        cmp.differ(path + "@" + name, "added (not in the allow-list)");
    for (const auto& name : ag) {
      if (kIgnoredNames.count(name)) continue;
      const std::string key = path + "@" + name;
      if (H5Aexists(b, name.c_str()) <= 0) {
        cmp.differ(key, "missing in the current output");
        continue;
      }
      err.clear();
      const hid_t xa = H5Aopen(a, name.c_str(), H5P_DEFAULT);
      const hid_t xb = H5Aopen(b, name.c_str(), H5P_DEFAULT);
      const auto g = read_columns({xa, true}, err);
      const auto c = read_columns({xb, true}, err);
      if (!err.empty()) cmp.differ(key, err);
      const auto changed = std::find_if(kChangedValues.begin(), kChangedValues.end(),
                                        [&](const ChangedValue& v) { return v.key == key; });
      if (changed != kChangedValues.end()) {
        // Exactly the documented change, from the documented old value.
        const auto value = [](const std::map<std::string, Column>& cols) {
          return cols.size() == 1 && cols.begin()->second.strings.size() == 1
                     ? cols.begin()->second.strings[0]
                     : std::string("?");
        };
        // (or none: a golden file compared with a copy of itself)
        const bool documented = value(g) == changed->golden && value(c) == changed->now;
        if (!documented && !(value(g) == changed->golden && value(c) == changed->golden))
          cmp.differ(key, "golden '" + value(g) + "', now '" + value(c) +
                              "'; expected the change '" + changed->golden + "' -> '" +
                              changed->now + "'");
      } else {
        compare_columns(key, g, c, cmp);
      }
      H5Aclose(xa);
      H5Aclose(xb);
    }
    H5Oclose(a);
    H5Oclose(b);
  }
  H5Fclose(fg);
  H5Fclose(fc);
  return cmp;
}

int run_command(const std::string& cmd, std::string& output) {
  const wiresim::testing::CliResult r = wiresim::testing::run_shell(cmd);
  output += r.out;
  return r.code;
}

// Runs studies/NAME.toml from the source root (so the recorded study_path matches) into a
// temporary file and compares it with tests/data/golden/NAME.h5. `exit_code`: the run's (3 when
// runs fail and are recorded, as paper_elastic's do).
void expect_golden(const std::string& name, int exit_code = 0) {
  namespace fs = std::filesystem;
  const fs::path dir =
      fs::path(::testing::TempDir()) / ("golden-" + std::to_string(getpid()) + "-" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string out = (dir / (name + ".h5")).string();
  std::string text;
  const std::string cmd = std::string("cd '") + WIRESIM_SOURCE_DIR + "' && '" + WIRESIM_BINARY +
                          "' run studies/" + name + ".toml -o '" + out + "' -q -j 2";
  ASSERT_EQ(run_command(cmd, text), exit_code) << cmd << "\n" << text;
  const std::string golden = std::string(WIRESIM_SOURCE_DIR) + "/tests/data/golden/" + name + ".h5";
  const Comparison cmp = compare_files(golden, out);
  std::string report;
  for (const auto& d : cmp.differences) report += "  " + d + "\n";
  EXPECT_TRUE(cmp.differences.empty())
      << name << ": the current build's output differs from " << golden << ":\n"
      << report;
  EXPECT_GT(cmp.compared, 100) << "too little compared: the comparison itself is broken";
  fs::remove_all(dir);
}

// Runs tests/data/golden/bdf/NAME.toml (studies/NAME.toml pinned to solver.method = "bdf")
// and compares it with tests/data/golden/bdf/NAME.h5, the golden file made before the sampled
// runs' default integrator became ERK (issue 11): every value, the study's text, path and hash
// excepted.
void expect_pinned_bdf(const std::string& name) {
  namespace fs = std::filesystem;
  const fs::path dir =
      fs::path(::testing::TempDir()) / ("golden-bdf-" + std::to_string(getpid()) + "-" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string out = (dir / (name + ".h5")).string();
  std::string text;
  const std::string cmd = std::string("cd '") + WIRESIM_SOURCE_DIR + "' && '" + WIRESIM_BINARY +
                          "' run tests/data/golden/bdf/" + name + ".toml -o '" + out + "' -q -j 2";
  ASSERT_EQ(run_command(cmd, text), 0) << cmd << "\n" << text;
  const std::string golden =
      std::string(WIRESIM_SOURCE_DIR) + "/tests/data/golden/bdf/" + name + ".h5";
  kIgnoredNames = kPinnedCopy;
  const Comparison cmp = compare_files(golden, out);
  kIgnoredNames = kWhenAndHow;
  std::string report;
  for (const auto& d : cmp.differences) report += "  " + d + "\n";
  EXPECT_TRUE(cmp.differences.empty()) << name << " pinned to bdf differs from " << golden << ":\n"
                                       << report;
  EXPECT_GT(cmp.compared, 100) << "too little compared: the comparison itself is broken";
  fs::remove_all(dir);
}

}  // namespace

// The old path of the sampled runs (CVODE BDF) still gives the old numbers bit for bit.
TEST(GoldenFiles, SampledBdfPathUnchanged) { expect_pinned_bdf("tune_check"); }

TEST(GoldenFiles, ComparisonDetectsAChangedValue) {
  // The comparison must be able to fail: a copy of a golden file with one series value changed
  // in its last bit, one attribute changed and one column added is reported three times.
  namespace fs = std::filesystem;
  const std::string golden = std::string(WIRESIM_SOURCE_DIR) + "/tests/data/golden/paper.h5";
  const std::string copy =
      ::testing::TempDir() + "/golden-tampered-" + std::to_string(getpid()) + ".h5";
  fs::copy_file(golden, copy, fs::copy_options::overwrite_existing);
  const hid_t f = H5Fopen(copy.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  const hid_t d = H5Dopen2(f, "/runs/run-00000/series/e", H5P_DEFAULT);
  ASSERT_GE(d, 0);
  std::vector<double> e(1001 * 6);
  ASSERT_GE(H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, e.data()), 0);
  e[600] = std::nextafter(e[600], 1.0);
  ASSERT_GE(H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, e.data()), 0);
  H5Dclose(d);
  const hid_t run = H5Gopen2(f, "/runs/run-00001", H5P_DEFAULT);
  const long long steps = 1;
  const hid_t a = H5Aopen(run, "solver_steps", H5P_DEFAULT);
  ASSERT_GE(H5Awrite(a, H5T_NATIVE_LLONG, &steps), 0);
  H5Aclose(a);
  const hid_t sp = H5Screate(H5S_SCALAR);
  const hid_t extra =
      H5Acreate2(run, "not_in_golden", H5T_NATIVE_DOUBLE, sp, H5P_DEFAULT, H5P_DEFAULT);
  const double one = 1.0;
  H5Awrite(extra, H5T_NATIVE_DOUBLE, &one);
  H5Aclose(extra);
  H5Sclose(sp);
  H5Gclose(run);
  H5Fclose(f);
  const Comparison cmp = compare_files(golden, copy);
  ASSERT_EQ(cmp.differences.size(), 3u);
  EXPECT_NE(cmp.differences[0].find("run-00000/series/e"), std::string::npos) << cmp.differences[0];
  std::string all;
  for (const auto& s : cmp.differences) all += s + "\n";
  EXPECT_NE(all.find("run-00001@solver_steps"), std::string::npos) << all;
  EXPECT_NE(all.find("run-00001@not_in_golden: added"), std::string::npos) << all;
  EXPECT_TRUE(compare_files(golden, golden).differences.empty());
}

TEST(GoldenFiles, Paper) { expect_golden("paper"); }
TEST(GoldenFiles, PaperAdaptive) { expect_golden("paper_adaptive"); }
TEST(GoldenFiles, PaperRobust) { expect_golden("paper_robust"); }
TEST(GoldenFiles, GaitSweep) { expect_golden("gait_sweep"); }
TEST(GoldenFiles, Verdict) { expect_golden("verdict"); }
TEST(GoldenFiles, TuneBase) { expect_golden("tune_base"); }
TEST(GoldenFiles, TuneCheck) { expect_golden("tune_check"); }
TEST(GoldenFiles, TuneValidation) { expect_golden("tune_validation"); }
// the elastic plant (MODEL.md §10-11): the rig, and the paper's unrealisable scenario on it
TEST(GoldenFiles, Rig) { expect_golden("rig"); }
TEST(GoldenFiles, PaperElastic) { expect_golden("paper_elastic", 3); }
