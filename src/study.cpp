// The study loader (study.hpp): TOML study file -> validated Scenario per run.
//
// Pipeline
//   1. Parse the file and its `include`s (toml++) into one toml::table, recording the source
//      position of every key and array element under its dotted path ("geometry.rail[1].origin").
//      toml++ drops source regions when a table is copied, so positions live in that map.
//   2. Check every key against the schema below (unknown key -> error with a suggestion).
//   3. Read the [[sweep]] axes.
//   4. For each run: copy the table, write the swept values at their dotted keys (their source
//      is the [[sweep]] entry), and build the Scenario with build_scenario(), the one function
//      that validates keys. A swept value is therefore checked exactly like a base value.
//
// Every error is a StudyError "FILE:LINE:COL: key 'dotted.key': explanation".

#include "wiresim/study.hpp"

#include <toml++/toml.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <sstream>
#include <string_view>
#include <tuple>
#include <type_traits>

#include "wiresim/enum_names.hpp"
#include "wiresim/fields.hpp"
#include "wiresim/loads.hpp"
#include "wiresim/tuner.hpp"

namespace wiresim {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------
// StudyError
// ---------------------------------------------------------------------------------------------

namespace {

std::string format_error(const std::string& file, int line, int column, const std::string& key,
                         const std::string& what) {
  std::string out = file;
  if (line > 0) {
    out += ":" + std::to_string(line);
    if (column > 0) out += ":" + std::to_string(column);
  }
  out += ": ";
  if (!key.empty()) out += "key '" + key + "': ";
  return out + what;
}

}  // namespace

StudyError::StudyError(std::string file, int line, int column, std::string key,
                       const std::string& what)
    : std::runtime_error(format_error(file, line, column, key, what)),
      file_(std::move(file)),
      line_(line),
      column_(column),
      key_(std::move(key)) {}

namespace {

constexpr const char* kEmbeddedPath = "<embedded default>";
constexpr std::size_t kMaxRuns = 100000;  // a larger Cartesian product is almost surely a typo
constexpr int kMaxIncludeDepth = 16;
constexpr double kMetricGrid = 1e-3;     // s: metrics are evaluated on a 1 ms grid (MODEL.md)
constexpr double kUnitTolerance = 1e-5;  // | |s_i| - 1 | accepted (and normalised) for a direction
constexpr double kUsedAsWritten = 1e-6;  // | |s_i| - 1 | up to which it is used as written
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = 3.14159265358979323846;
// solver.horizon and output.interval are at most 1e12 s: the 1 ms grid index (horizon / 1 ms)
// then stays an exact integer in a double and in a long (issue 10, defect 6: an interval of 9e15 s
// overflowed std::lround and silently gave a 1 ms grid).
constexpr double kMaxHorizon = 1e12;
// The stored series of one run may take at most this much memory (issue 10, defect 4:
// horizon = 2147483647 ended in std::bad_alloc). Several runs are in memory at once (-j).
constexpr double kGiB = 1024.0 * 1024.0 * 1024.0;
constexpr double kMaxSeriesBytes = 1.0 * kGiB;
// An unknown key is compared (nearest-key search) and echoed by its start only (issue 10,
// defect 4: a 1 MB key took 111 s and was echoed whole).
constexpr std::size_t kMaxComparedKey = 256;
constexpr std::size_t kMaxShownKey = 80;

// ---------------------------------------------------------------------------------------------
// Small text and path helpers
// ---------------------------------------------------------------------------------------------

/// Shortest text that reads back to v ("0.1", "1e-06", "400").
std::string num(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

/// As num(), but a float always looks like one ("400.0"): the TOML spelling of the value.
std::string float_text(double v) {
  std::string s = num(v);
  if (std::isfinite(v) && s.find_first_of(".e") == std::string::npos) s += ".0";
  return s;
}

/// A key or name as a message shows it: at most kMaxShownKey bytes, then "... (N bytes)".
std::string shown(std::string_view text) {
  if (text.size() <= kMaxShownKey) return std::string(text);
  std::size_t cut = kMaxShownKey;
  while (cut > 0 && (static_cast<unsigned char>(text[cut]) & 0xC0u) == 0x80u) --cut;  // UTF-8
  return std::string(text.substr(0, cut)) + "... (" + std::to_string(text.size()) + " bytes)";
}

std::string join(std::string_view parent, std::string_view key) {
  if (parent.empty()) return std::string(key);
  std::string out(parent);
  out += '.';
  out += key;
  return out;
}

std::string indexed(std::string_view parent, std::size_t i) {
  return std::string(parent) + "[" + std::to_string(i) + "]";
}

/// "geometry.rail[1].origin" -> "geometry.rail[1]" -> "geometry.rail" -> "geometry" -> "".
std::string parent_of(std::string_view path) {
  const auto p = path.find_last_of(".[");
  return p == std::string_view::npos ? std::string() : std::string(path.substr(0, p));
}

std::string_view leaf_of(std::string_view path) {
  const auto p = path.find_last_of('.');
  return p == std::string_view::npos ? path : path.substr(p + 1);
}

/// The schema name of a path: array indices removed ("geometry.rail[1].origin" ->
/// "geometry.rail.origin").
std::string schema_name(std::string_view path) {
  std::string out;
  bool in_index = false;
  for (char ch : path) {
    if (ch == '[') in_index = true;
    if (!in_index) out += ch;
    if (ch == ']') in_index = false;
  }
  return out;
}

/// Whether `path` is `prefix` or lies under it.
bool covers(std::string_view prefix, std::string_view path) {
  if (path.size() < prefix.size() || path.substr(0, prefix.size()) != prefix) return false;
  return path.size() == prefix.size() || path[prefix.size()] == '.' || path[prefix.size()] == '[';
}

std::string ordinal(std::size_t i, std::size_t n) {  // "element 2 of 6"
  return std::to_string(i + 1) + " of " + std::to_string(n);
}

std::string plural(std::size_t n, std::string_view one, std::string_view many) {
  return std::to_string(n) + " " + std::string(n == 1 ? one : many);
}

/// Optimal-string-alignment edit distance (Levenshtein plus adjacent transpositions).
/// Both strings are compared by their first kMaxComparedKey bytes (the work is bounded).
std::size_t edit_distance(std::string_view a, std::string_view b) {
  a = a.substr(0, kMaxComparedKey);
  b = b.substr(0, kMaxComparedKey);
  const std::size_t n = a.size(), m = b.size();
  std::vector<std::vector<std::size_t>> d(n + 1, std::vector<std::size_t>(m + 1));
  for (std::size_t i = 0; i <= n; ++i) d[i][0] = i;
  for (std::size_t j = 0; j <= m; ++j) d[0][j] = j;
  for (std::size_t i = 1; i <= n; ++i) {
    for (std::size_t j = 1; j <= m; ++j) {
      const std::size_t cost = a[i - 1] == b[j - 1] ? 0 : 1;
      d[i][j] = std::min({d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1])
        d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
    }
  }
  return d[n][m];
}

/// The largest study, include or rail file read (bytes): valid studies are a few kB; the
/// limit bounds the memory of the parse (issue 10, defect 4).
constexpr std::size_t kMaxStudyBytes = 16u << 20;

/// A study, include or rail file's text (a regular file, at most kMaxStudyBytes; loads.hpp's
/// read_input_file), or the reason it cannot be read.
std::optional<std::string> read_text_file(const fs::path& path, std::string* why = nullptr) {
  try {
    return read_input_file(path.string(), kMaxStudyBytes);
  } catch (const std::exception& e) {
    if (why) {
      // read_input_file says "PATH: reason"; the caller names the path itself.
      const std::string what = e.what();
      const std::string prefix = path.string() + ": ";
      *why = what.rfind(prefix, 0) == 0 ? what.substr(prefix.size()) : what;
    }
    return std::nullopt;
  }
}

std::string_view type_name(const toml::node& n) {
  switch (n.type()) {
    case toml::node_type::table:
      return "a table";
    case toml::node_type::array:
      return "an array";
    case toml::node_type::string:
      return "a string";
    case toml::node_type::integer:
      return "an integer";
    case toml::node_type::floating_point:
      return "a floating-point number";
    case toml::node_type::boolean:
      return "a boolean";
    case toml::node_type::date:
      return "a date";
    case toml::node_type::time:
      return "a time";
    case toml::node_type::date_time:
      return "a date-time";
    default:
      return "nothing";
  }
}

/// A value as text for RunSpec::swept: strings bare, numbers in their TOML spelling.
std::string value_text(const toml::node& n, bool quote_strings = false) {
  if (const auto* s = n.as_string()) return quote_strings ? "\"" + s->get() + "\"" : s->get();
  if (const auto* b = n.as_boolean()) return b->get() ? "true" : "false";
  if (const auto* i = n.as_integer()) return std::to_string(i->get());
  if (const auto* f = n.as_floating_point()) return float_text(f->get());
  if (const auto* a = n.as_array()) {
    std::string out = "[";
    for (std::size_t i = 0; i < a->size(); ++i) out += (i ? ", " : "") + value_text((*a)[i], true);
    return out + "]";
  }
  if (const auto* t = n.as_table()) {
    std::string out = "{";
    bool first = true;
    for (const auto& [k, v] : *t) {
      out += (first ? " " : ", ") + std::string(k.str()) + " = " + value_text(v, true);
      first = false;
    }
    return out + " }";
  }
  std::ostringstream out;
  n.visit([&](const auto& v) { out << v; });
  return out.str();
}

// ---------------------------------------------------------------------------------------------
// Source positions
// ---------------------------------------------------------------------------------------------

/// Source region of every key, table and array element, by dotted path ("" is the document).
using Sources = std::map<std::string, toml::source_region, std::less<>>;

/// Records a table's keys: a [header] table at its header, anything else at its key.
void record_sources(const toml::node& node, const std::string& path, Sources& out) {
  if (const toml::table* t = node.as_table()) {
    for (const auto& [k, v] : *t) {
      const std::string p = join(path, k.str());
      const bool header = v.is_table() && !v.as_table()->is_inline() && v.source().begin.line > 0;
      out.emplace(p, header ? v.source() : k.source());
      record_sources(v, p, out);
    }
  } else if (const toml::array* a = node.as_array()) {
    for (std::size_t i = 0; i < a->size(); ++i) {
      const std::string p = indexed(path, i);
      out.emplace(p, (*a)[i].source());
      record_sources((*a)[i], p, out);
    }
  }
}

Sources sources_of(const toml::table& doc, const std::string& file) {
  Sources out;
  toml::source_region root = doc.source();
  if (root.begin.line == 0) root.begin = {1, 1};
  if (!root.path) root.path = std::make_shared<const std::string>(file);
  out.emplace("", root);
  record_sources(doc, "", out);
  return out;
}

/// A value written into a run's table by a sweep, and where it came from.
struct Injected {
  std::string path;
  toml::source_region where;
  std::string note;      ///< "swept by sweep[0]: value 2 of 3, run-00001"
  bool created = false;  ///< a table the sweep had to create (absent from the study)
};

/// Finds the source of a dotted path (or of its nearest enclosing table) and raises errors there.
class Locator {
 public:
  Locator(const Sources& sources, std::string file) : sources_(&sources), file_(std::move(file)) {}

  void inject(Injected value) { injected_.push_back(std::move(value)); }

  struct Place {
    const toml::source_region* region = nullptr;
    const std::string* note = nullptr;  ///< set for a swept value
  };

  Place at(std::string_view path) const {
    const Injected* best = nullptr;
    for (const Injected& i : injected_)
      if (covers(i.path, path) && (!best || i.path.size() > best->path.size())) best = &i;
    if (best) return {&best->where, &best->note};
    std::string p(path);
    for (;;) {
      if (const auto it = sources_->find(p); it != sources_->end()) return {&it->second, nullptr};
      if (p.empty()) return {};
      p = parent_of(p);
    }
  }

  std::string file_of(const Place& place) const {
    return place.region && place.region->path ? *place.region->path : file_;
  }

  /// Throws "FILE:LINE:COL: key 'key': what", located at `path`.
  [[noreturn]] void fail(std::string_view key, std::string_view path, std::string what) const {
    throw error(key, path, std::move(what));
  }

  /// The StudyError fail() throws (a warning is its text).
  StudyError error(std::string_view key, std::string_view path, std::string what) const {
    const Place place = at(path);
    if (place.note) what += " (" + *place.note + ")";
    const int line = place.region ? static_cast<int>(place.region->begin.line) : 0;
    const int column = place.region ? static_cast<int>(place.region->begin.column) : 0;
    return StudyError(file_of(place), line, column, shown(key), what);
  }

  /// A file name given at `path`, relative to the directory of the file that holds `path`.
  fs::path resolve(std::string_view path, const std::string& name) const {
    const fs::path p(name);
    if (p.is_absolute()) return p.lexically_normal();
    return (fs::path(file_of(at(path))).parent_path() / p).lexically_normal();
  }

  /// Whether the table at `path` exists only because a sweep wrote a key into it.
  bool created_by_sweep(std::string_view path) const {
    return std::any_of(injected_.begin(), injected_.end(),
                       [&](const Injected& i) { return i.created && i.path == path; });
  }

 private:
  const Sources* sources_;
  std::string file_;
  std::vector<Injected> injected_;
};

/// Caches shared by every run of one study (files named by the study are read once).
struct Context {
  std::map<std::string, Geometry> rail_files;
  std::map<std::string, std::vector<LoadSample>> load_tables;
  std::vector<std::string> warnings;  ///< "FILE:LINE:COL: key 'k': what", each once

  void warn(const Locator& loc, std::string_view key, std::string_view path, std::string what) {
    std::string text = loc.error(key, path, std::move(what)).what();
    if (std::find(warnings.begin(), warnings.end(), text) == warnings.end())
      warnings.push_back(std::move(text));
  }
};

/// A node being read: the key named in messages and the path that locates it.
struct Cursor {
  const Locator& loc;
  Context* ctx;
  std::string key;     ///< dotted key named in messages
  std::string at;      ///< locates the node: the key, or key[i] for an array element
  std::string prefix;  ///< "element 2 of 6: " for an array element

  [[noreturn]] void fail(const std::string& what) const { loc.fail(key, at, prefix + what); }
  Cursor element(std::size_t i, std::size_t n) const {
    return {loc, ctx, key, indexed(at, i), prefix + "element " + ordinal(i, n) + ": "};
  }
  Cursor member(std::string_view name) const {
    return {loc, ctx, join(key, name), join(at, name), prefix};
  }
};

[[noreturn]] void missing(const Cursor& table, std::string_view name, std::string_view hint = "") {
  const std::string key = join(table.key, name);
  std::string what = "missing required key '" + key + "'";
  if (!hint.empty()) what += " " + std::string(hint);
  table.loc.fail(key, table.at, what);
}

// ---------------------------------------------------------------------------------------------
// Reading typed values (each checks the TOML type, the array length and the range)
// ---------------------------------------------------------------------------------------------

/// An interval of admissible numbers, with its text for messages ("> 0", "in (0, 0.01]").
struct Bound {
  double lo = -kInf;
  double hi = kInf;
  bool lo_open = false;
  bool hi_open = false;

  bool admits(double v) const {
    return (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
  }
  std::string text() const {
    if (hi == kInf) return (lo_open ? "> " : ">= ") + num(lo);
    if (lo == -kInf) return (hi_open ? "< " : "<= ") + num(hi);
    return std::string("in ") + (lo_open ? "(" : "[") + num(lo) + ", " + num(hi) +
           (hi_open ? ")" : "]");
  }
};

constexpr Bound kAnyNumber{};
constexpr Bound kPositive{0.0, kInf, true, false};
constexpr Bound kNonNegative{0.0, kInf, false, false};

[[noreturn]] void wrong_type(const toml::node& n, const Cursor& c, std::string_view expected) {
  c.fail("expected " + std::string(expected) + ", found " + std::string(type_name(n)));
}

double read_real(const toml::node& n, const Cursor& c) {
  double v = 0.0;
  if (const auto* i = n.as_integer())
    v = static_cast<double>(i->get());  // an integer literal is accepted where a float is
  else if (const auto* f = n.as_floating_point())
    v = f->get();
  else
    wrong_type(n, c, "a number");
  if (!std::isfinite(v)) c.fail("expected a finite number, found " + num(v));
  return v;
}

double checked(double v, const Bound& b, const Cursor& c) {
  if (!b.admits(v)) c.fail("must be " + b.text() + ", found " + num(v));
  return v;
}

long long read_integer(const toml::node& n, const Cursor& c) {
  if (const auto* i = n.as_integer()) return i->get();
  wrong_type(n, c, "an integer");
}

bool read_flag(const toml::node& n, const Cursor& c) {
  if (const auto* b = n.as_boolean()) return b->get();
  wrong_type(n, c, "a boolean (true or false)");
}

std::string read_text(const toml::node& n, const Cursor& c) {
  if (const auto* s = n.as_string()) return s->get();
  wrong_type(n, c, "a string");
}

template <class E>
using Choices = std::vector<std::pair<std::string_view, E>>;

template <class E>
E read_choice(const toml::node& n, const Cursor& c, const Choices<E>& choices) {
  const std::string s = read_text(n, c);
  std::string valid;
  for (const auto& [name, value] : choices) {
    if (name == s) return value;
    valid += (valid.empty() ? "" : ", ") + std::string(name);
  }
  c.fail("unknown value '" + s + "'; expected one of: " + valid);
}

const toml::array& read_array(const toml::node& n, const Cursor& c, std::string_view expected) {
  if (const auto* a = n.as_array()) return *a;
  wrong_type(n, c, expected);
}

template <int N>
Eigen::Matrix<double, N, 1> read_vector(const toml::node& n, const Cursor& c, const Bound& b) {
  const std::string expected = "an array of " + std::to_string(N) + " numbers";
  const toml::array& a = read_array(n, c, expected);
  if (a.size() != static_cast<std::size_t>(N))
    c.fail("expected " + expected + ", found " + plural(a.size(), "value", "values"));
  Eigen::Matrix<double, N, 1> v;
  for (int i = 0; i < N; ++i) {
    const Cursor e = c.element(static_cast<std::size_t>(i), N);
    v[i] = checked(read_real(a[static_cast<std::size_t>(i)], e), b, e);
  }
  return v;
}

/// A Vec6 gain: a scalar (all six), [6], or { position = ., attitude = . } (a key left out
/// keeps its current value).
Vec6 read_axes(const toml::node& n, const Cursor& c, const Bound& b, Vec6 current) {
  if (n.is_number()) return Vec6::Constant(checked(read_real(n, c), b, c));
  if (n.is_array()) return read_vector<6>(n, c, b);
  if (const auto* t = n.as_table()) {
    if (const auto* p = t->get("position")) {
      const Cursor pc = c.member("position");
      current.head<3>().setConstant(checked(read_real(*p, pc), b, pc));
    }
    if (const auto* a = t->get("attitude")) {
      const Cursor ac = c.member("attitude");
      current.tail<3>().setConstant(checked(read_real(*a, ac), b, ac));
    }
    return current;
  }
  wrong_type(n, c, "a number, an array of 6 numbers or a table { position, attitude }");
}

/// A per-axis group value: a scalar (all three) or [3].
Vec3 read_group(const toml::node& n, const Cursor& c, const Bound& b) {
  if (n.is_number()) return Vec3::Constant(checked(read_real(n, c), b, c));
  if (n.is_array()) return read_vector<3>(n, c, b);
  wrong_type(n, c, "a number or an array of 3 numbers");
}

/// [min, max] with min < max.
std::pair<double, double> read_interval(const toml::node& n, const Cursor& c) {
  const Eigen::Vector2d v = read_vector<2>(n, c, kAnyNumber);
  if (!(v[0] < v[1]))
    c.fail("expected [min, max] with min < max, found [" + num(v[0]) + ", " + num(v[1]) + "]");
  return {v[0], v[1]};
}

/// A direction: within kUnitTolerance of unit length it is accepted and normalised (five-digit
/// directions such as [0.70711, 0.70711, 0] pass); beyond, the message gives the normalised
/// vector to copy (issue 10).
Vec3 read_unit_vector(const toml::node& n, const Cursor& c) {
  const Vec3 v = read_vector<3>(n, c, kAnyNumber);
  const double norm = v.norm();
  if (!(std::abs(norm - 1.0) <= kUnitTolerance)) {
    std::string what =
        "not a unit vector (|s| = " + num(norm) + ", more than " + num(kUnitTolerance) + " from 1)";
    if (norm > 0.0 && std::isfinite(norm)) {
      const Vec3 u = v / norm;
      char buf[96];
      std::snprintf(buf, sizeof buf, "[%.9g, %.9g, %.9g]", u[0], u[1], u[2]);
      what += "; normalised it is " + std::string(buf);
    }
    c.fail(what);
  }
  // Within the former tolerance (1e-6; e.g. the rig's nine-digit directions, which
  // rig_scenario() spells the same way): used exactly as written, so that every study accepted
  // before gives the same runs bit for bit. Between 1e-6 and 1e-5 (five-digit spellings, newly
  // accepted): normalised.
  return std::abs(norm - 1.0) > kUsedAsWritten ? Vec3(v / norm) : v;
}

/// J0: its diagonal [3] (entries > 0), or a 3x3 array of arrays, symmetric positive definite.
Mat3 read_inertia(const toml::node& n, const Cursor& c) {
  const std::string expected = "an array of 3 numbers (the diagonal) or of 3 rows of 3 numbers";
  const toml::array& a = read_array(n, c, expected);
  if (a.size() != 3)
    c.fail("expected " + expected + ", found " + plural(a.size(), "value", "values"));
  if (!a[0].is_array()) return read_vector<3>(n, c, kPositive).asDiagonal();
  Mat3 j;
  for (std::size_t i = 0; i < 3; ++i)
    j.row(static_cast<Eigen::Index>(i)) = read_vector<3>(a[i], c.element(i, 3), kAnyNumber);
  const double scale = j.cwiseAbs().maxCoeff();
  for (int r = 0; r < 3; ++r)
    for (int k = r + 1; k < 3; ++k)
      if (std::abs(j(r, k) - j(k, r)) > 1e-12 * scale)
        c.fail("the inertia matrix is not symmetric: row " + std::to_string(r + 1) + " column " +
               std::to_string(k + 1) + " is " + num(j(r, k)) + " but row " + std::to_string(k + 1) +
               " column " + std::to_string(r + 1) + " is " + num(j(k, r)));
  const double smallest =
      Eigen::SelfAdjointEigenSolver<Mat3>(j, Eigen::EigenvaluesOnly).eigenvalues().minCoeff();
  if (!(smallest > 0.0))
    c.fail("the inertia matrix is not positive definite (smallest eigenvalue " + num(smallest) +
           " kg m^2)");
  return j;
}

// ---------------------------------------------------------------------------------------------
// The schema: every key, its shape, and how it is read into the Scenario
// ---------------------------------------------------------------------------------------------

enum class Shape {
  table,    ///< a table of further keys
  tables,   ///< an array of tables
  real,     ///< a number (an integer literal is accepted)
  integer,  ///< an integer literal
  flag,     ///< a boolean
  text,     ///< a string (possibly one of a fixed set)
  texts,    ///< an array of strings
  vector,   ///< an array of numbers of fixed length
  axes6,    ///< scalar | [6] | { position, attitude }
  group3,   ///< scalar | [3]
  inertia,  ///< [3] diagonal | 3x3
  any,      ///< checked by the sweep reader
};

enum class Need {
  optional,
  required,  ///< required when its enclosing table is given
  always,    ///< required in every study
};

using Apply = std::function<void(const toml::node&, const Cursor&, Scenario&)>;
/// A key's current value in a scenario, as /parameters records it (group and name unset).
using ValueOf = std::function<ParameterRecord(const Scenario&)>;

/// One study key: how it is read (apply), described (unit, range, doc), read back (value) and
/// recorded (record_group/record_name). The entries below are the only description of a key.
struct Field {
  Field(std::string_view k, Shape sh, Apply a = nullptr, Need n = Need::optional, bool sw = true,
        ValueOf v = nullptr)
      : key(k), shape(sh), apply(std::move(a)), need(n), sweepable(sw), value(std::move(v)) {}

  std::string_view key;  ///< dotted, without array indices
  Shape shape;
  Apply apply;  ///< null: read by the enclosing key's Apply, or by the loader
  Need need = Need::optional;
  bool sweepable = true;
  ValueOf value;             ///< null: a table, or a key with no value of its own in the Scenario
  std::string range;         ///< admissible values, for messages and `wiresim keys`
  std::string_view unit;     ///< SI unit of the value
  std::string_view doc;      ///< one line for `wiresim keys`
  std::string record_group;  ///< where /parameters records the value ("" with record_name: root)
  std::string record_name;   ///< "" : not recorded
  bool gain = false;         ///< a controller gain the tuner may vary
  std::string_view type;     ///< type text for `wiresim keys` when the shape does not say it
  std::string default_text;  ///< the default as `wiresim keys` shows it, for a key without value

  Field&& in(std::string_view u) && {
    unit = u;
    return std::move(*this);
  }
  Field&& says(std::string_view d) && {
    doc = d;
    return std::move(*this);
  }
  /// Recorded as /parameters/GROUP/NAME ("body/mass"; a bare name records at the root).
  Field&& records(std::string_view path) && {
    const auto slash = path.rfind('/');
    record_group = slash == std::string_view::npos ? "" : std::string(path.substr(0, slash));
    record_name = std::string(slash == std::string_view::npos ? path : path.substr(slash + 1));
    return std::move(*this);
  }
  Field&& typed(std::string_view t) && {
    type = t;
    return std::move(*this);
  }
  Field&& tunable() && {
    gain = true;
    return std::move(*this);
  }
  Field&& admits(std::string r) && {
    range = std::move(r);
    return std::move(*this);
  }
  Field&& defaults(std::string d) && {
    default_text = std::move(d);
    return std::move(*this);
  }
};

// How a Scenario member becomes a ParameterRecord (the record's kind follows the C++ type).
ParameterRecord record_of(double v) {
  ParameterRecord r;
  r.kind = ParameterRecord::Kind::real;
  r.reals = {v};
  return r;
}
ParameterRecord record_of(long v) {
  ParameterRecord r;
  r.kind = ParameterRecord::Kind::int64;
  r.integer = v;
  return r;
}
ParameterRecord record_of(int v) {
  ParameterRecord r;
  r.kind = ParameterRecord::Kind::int32;
  r.integer = v;
  return r;
}
ParameterRecord record_of(bool v) {
  ParameterRecord r;
  r.kind = ParameterRecord::Kind::flag;
  r.flag = v;
  return r;
}
ParameterRecord record_of(const std::string& v) {
  ParameterRecord r;
  r.kind = ParameterRecord::Kind::text;
  r.text = v;
  return r;
}
ParameterRecord record_of(const std::vector<std::string>& v) {
  ParameterRecord r;
  r.kind = ParameterRecord::Kind::texts;
  r.texts = v;
  return r;
}
ParameterRecord reals_of(const double* data, std::vector<std::uint64_t> dims) {
  ParameterRecord r;
  r.kind = ParameterRecord::Kind::reals;
  std::size_t n = 1;
  for (auto d : dims) n *= d;
  r.reals.assign(data, data + n);
  r.dims = std::move(dims);
  return r;
}
template <int N>
ParameterRecord record_of(const Eigen::Matrix<double, N, 1>& v) {
  return reals_of(v.data(), {static_cast<std::uint64_t>(N)});
}
ParameterRecord record_of(const Mat3& m) {
  const Eigen::Matrix<double, 3, 3, Eigen::RowMajor> rows = m;
  return reals_of(rows.data(), {3, 3});
}
template <class E>
requires std::is_enum_v<E> ParameterRecord record_of(E v) {
  return record_of(std::string(enum_name(v)));
}

/// A recorded value as TOML text (the defaults `wiresim keys` lists).
std::string toml_text(const ParameterRecord& r) {
  switch (r.kind) {
    case ParameterRecord::Kind::real:
      return float_text(r.reals[0]);
    case ParameterRecord::Kind::int32:
    case ParameterRecord::Kind::int64:
      return std::to_string(r.integer);
    case ParameterRecord::Kind::flag:
      return r.flag ? "true" : "false";
    case ParameterRecord::Kind::text:
      return "\"" + r.text + "\"";
    case ParameterRecord::Kind::texts: {
      std::string out = "[";
      for (std::size_t i = 0; i < r.texts.size(); ++i)
        out += (i ? ", \"" : "\"") + r.texts[i] + "\"";
      return out + "]";
    }
    case ParameterRecord::Kind::reals: {
      const std::size_t cols = r.dims.size() == 2 ? r.dims[1] : r.reals.size();
      std::string out = "[";
      for (std::size_t i = 0; i < r.reals.size(); ++i) {
        if (r.dims.size() == 2 && i % cols == 0)
          out += (i ? "], [" : "[");
        else if (i)
          out += ", ";
        out += float_text(r.reals[i]);
      }
      return out + (r.dims.size() == 2 ? "]]" : "]");
    }
  }
  return "";
}

template <class E>
Choices<E> choices_of() {
  Choices<E> out;
  for (const EnumName<E>& n : enum_names(E{})) out.push_back({n.name, n.value});
  return out;
}

// Shorthand for "this member of the Scenario" in the table below.
#define WIRESIM_MEMBER(path) \
  [](Scenario & s) -> auto& { return s.path; }

template <class Member>
ValueOf value_of(Member member) {
  return [member](const Scenario& s) { return record_of(member(const_cast<Scenario&>(s))); };
}

Field table(std::string_view key, bool sweepable = true) {
  return {key, Shape::table, nullptr, Need::optional, sweepable};
}

/// A key read by its parent (or by the loader).
Field part(std::string_view key, Shape shape, bool sweepable = true) {
  return {key, shape, nullptr, Need::optional, sweepable};
}

/// A key read by a function of its own; `value` reads it back (may be null).
Field custom(std::string_view key, Shape shape, Apply apply, ValueOf value,
             Need need = Need::optional, bool sweepable = true) {
  return {key, shape, std::move(apply), need, sweepable, std::move(value)};
}

template <class Member>
Field real(std::string_view key, Bound bound, Member member) {
  Field f{key, Shape::real, [=](const toml::node& n, const Cursor& c, Scenario& s) {
            member(s) = checked(read_real(n, c), bound, c);
          }};
  f.value = value_of(member);
  f.range = bound.text();
  return f;
}

template <class Member>
Field integer(std::string_view key, long long min, Member member) {
  Field f{key, Shape::integer, [=](const toml::node& n, const Cursor& c, Scenario& s) {
            using T = std::remove_reference_t<decltype(member(s))>;
            const long long v = read_integer(n, c);
            if (v < min)
              c.fail("must be >= " + std::to_string(min) + ", found " + std::to_string(v));
            if (v > static_cast<long long>(std::numeric_limits<T>::max()))
              c.fail("must be <= " + std::to_string(std::numeric_limits<T>::max()) + ", found " +
                     std::to_string(v));
            member(s) = static_cast<T>(v);
          }};
  f.value = value_of(member);
  f.range = "integer >= " + std::to_string(min);
  return f;
}

template <class Member>
Field flag(std::string_view key, Member member) {
  Field f{key, Shape::flag,
          [=](const toml::node& n, const Cursor& c, Scenario& s) { member(s) = read_flag(n, c); }};
  f.value = value_of(member);
  f.range = "true or false";
  return f;
}

template <class Member>
Field choice(std::string_view key, Member member) {
  using E = std::remove_cvref_t<decltype(member(std::declval<Scenario&>()))>;
  Field f{key, Shape::text, [=](const toml::node& n, const Cursor& c, Scenario& s) {
            static const Choices<E> choices = choices_of<E>();
            member(s) = read_choice(n, c, choices);
          }};
  f.value = value_of(member);
  f.range = "one of: " + enum_choices<E>();
  return f;
}

template <int N, class Member>
Field vector(std::string_view key, Bound bound, Member member, Need need = Need::optional) {
  Field f{key, Shape::vector,
          [=](const toml::node& n, const Cursor& c, Scenario& s) {
            member(s) = read_vector<N>(n, c, bound);
          },
          need};
  f.value = value_of(member);
  f.range = bound.lo == -kInf && bound.hi == kInf ? "" : "each " + bound.text();
  return f;
}

template <class Member>
Field axes6(std::string_view key, Bound bound, Member member) {
  Field f{key, Shape::axes6, [=](const toml::node& n, const Cursor& c, Scenario& s) {
            member(s) = read_axes(n, c, bound, member(s));
          }};
  f.value = value_of(member);
  f.range = "each " + bound.text();
  return f;
}

/// controller.kd.position / .attitude: three entries of a Vec6 gain, read by the parent.
template <class Member>
Field axes_part(std::string_view key, Bound bound, Member member, int from) {
  Field f = part(key, Shape::real);
  f.value = [member, from](const Scenario& s) {
    const Vec3 v = member(const_cast<Scenario&>(s)).template segment<3>(from);
    return record_of(v);
  };
  f.range = bound.text();
  return f;
}

template <class Member>
Field group3(std::string_view key, Bound bound, Member member) {
  Field f{key, Shape::group3, [=](const toml::node& n, const Cursor& c, Scenario& s) {
            member(s) = read_group(n, c, bound);
          }};
  f.value = value_of(member);
  f.range = bound.lo == -kInf && bound.hi == kInf ? "" : "each " + bound.text();
  return f;
}

/// One axis of a per-axis group value (controller.initial_estimate.force_z): a number that
/// sets entry `axis` of the group, applied after the group's own key; read back, not recorded
/// (the group's record holds the vector).
template <class Member>
Field axis_element(std::string_view key, Member member, int axis, std::string_view group) {
  Field f{key, Shape::real, [=](const toml::node& n, const Cursor& c, Scenario& s) {
            member(s)[axis] = read_real(n, c);
          }};
  f.value = [=](const Scenario& s) { return record_of(member(const_cast<Scenario&>(s))[axis]); };
  f.doc = group;
  return f;
}

Geometry read_rails(const toml::node& n, const Cursor& c);
Geometry read_rail_file(const std::string& name, const Cursor& c);

/// [geometry]: `file` (a [[rail]] file) or three inline [[geometry.rail]] tables.
void apply_geometry(const toml::node& n, const Cursor& c, Scenario& s) {
  const toml::table& g = *n.as_table();
  const toml::node* file = g.get("file");
  const toml::node* rails = g.get("rail");
  if (file && rails)
    c.member("file").fail("give either geometry.file or [[geometry.rail]] tables, not both");
  if (!file && !rails)
    c.fail("[geometry] needs either file = \"...\" or three [[geometry.rail]] tables");
  if (file) {
    const Cursor fc = c.member("file");
    s.geometry = read_rail_file(read_text(*file, fc), fc);
  } else {
    s.geometry = read_rails(*rails, c.member("rail"));
  }
}

// The first character of `name` (UTF-8) that may not appear in a name used for a path, or
// "" if there is none: control characters (C0, DEL, C1) and the Unicode format characters
// that hide or reorder text (soft hyphen, bidirectional marks/overrides/isolates, zero-width
// characters, word joiner, BOM; issue 10, defect 8). Returns the code point as "U+XXXX".
std::string forbidden_name_character(const std::string& name) {
  for (std::size_t i = 0; i < name.size();) {
    const auto b = static_cast<unsigned char>(name[i]);
    std::uint32_t cp = b;
    std::size_t len = 1;
    if (b >= 0xF0 && i + 3 < name.size()) {
      cp = ((b & 0x07u) << 18) | ((name[i + 1] & 0x3Fu) << 12) | ((name[i + 2] & 0x3Fu) << 6) |
           (name[i + 3] & 0x3Fu);
      len = 4;
    } else if (b >= 0xE0 && i + 2 < name.size()) {
      cp = ((b & 0x0Fu) << 12) | ((name[i + 1] & 0x3Fu) << 6) | (name[i + 2] & 0x3Fu);
      len = 3;
    } else if (b >= 0xC0 && i + 1 < name.size()) {
      cp = ((b & 0x1Fu) << 6) | (name[i + 1] & 0x3Fu);
      len = 2;
    }
    const bool bad = cp < 0x20 || (cp >= 0x7F && cp <= 0x9F) || cp == 0xAD || cp == 0x61C ||
                     cp == 0x180E || (cp >= 0x200B && cp <= 0x200F) ||
                     (cp >= 0x202A && cp <= 0x202E) || (cp >= 0x2060 && cp <= 0x2069) ||
                     cp == 0xFEFF || (cp >= 0xFFF9 && cp <= 0xFFFB) || cp == 0xE0001;
    if (bad) {
      char buf[16];
      std::snprintf(buf, sizeof buf, "U+%04X", static_cast<unsigned>(cp));
      return buf;
    }
    i += len;
  }
  return "";
}

// study.name names the default output results/NAME.h5: it must stay a plain file name there
// (no '/', not "." or "..", no leading '.', none of the characters above).
void apply_study_name(const toml::node& n, const Cursor& c, Scenario& s) {
  s.name = read_text(n, c);
  if (s.name.empty()) c.fail("must not be empty");
  if (s.name.find('/') != std::string::npos || s.name.find('\\') != std::string::npos)
    c.fail("must be a plain file name (it names results/NAME.h5), found '/' or '\\' in it");
  if (s.name.front() == '.')
    c.fail("must not start with '.' (it names results/NAME.h5; '..' would leave results/)");
  if (s.name.size() > 200) c.fail("must be at most 200 bytes (it names results/NAME.h5)");
  const std::string bad = forbidden_name_character(s.name);
  if (!bad.empty())
    c.fail("contains the control or format character " + bad +
           " (invisible or reordering text); names used for paths may not");
}

void apply_load_table(const toml::node& n, const Cursor& c, Scenario& s) {
  s.loads.table_file = c.loc.resolve(c.at, read_text(n, c)).string();  // read in finish()
}

void apply_output_interval(const toml::node& n, const Cursor& c, Scenario& s) {
  const double v = checked(read_real(n, c), Bound{0.0, kMaxHorizon, true, false}, c);
  const double steps = v / kMetricGrid;
  const double k = std::round(steps);
  if (k < 1.0 || std::abs(steps - k) > 1e-9 * k)
    c.fail("must be a positive integer multiple of 0.001 s (the 1 ms metric grid), found " +
           num(v));
  s.output.interval = v;
}

/// output.channels: names from kChannelNames, each at most once; "t" is always stored.
void apply_output_channels(const toml::node& n, const Cursor& c, Scenario& s) {
  static const Choices<std::size_t> names = [] {
    Choices<std::size_t> v;
    for (std::size_t i = 0; i < kChannelNames.size(); ++i) v.push_back({kChannelNames[i], i});
    return v;
  }();
  const toml::array& a = read_array(n, c, "an array of channel names");
  unsigned mask = 1u;  // t
  for (std::size_t i = 0; i < a.size(); ++i) {
    const Cursor e = c.element(i, a.size());
    const std::size_t k = read_choice(a[i], e, names);
    if (k != 0 && (mask & (1u << k)))
      e.fail("'" + std::string(names[k].first) + "' is listed twice");
    mask |= 1u << k;
  }
  s.output.channels = mask;
}

ParameterRecord output_channels_value(const Scenario& s) {
  std::vector<std::string> names;
  for (std::size_t i = 0; i < kChannelNames.size(); ++i)
    if (s.output.channels & (1u << i)) names.emplace_back(kChannelNames[i]);
  return record_of(names);
}

/// plant.initial_slack: L_i(0) = l_i(0) + slack_i (scenario.hpp, PlantSpec).
void apply_initial_slack(const toml::node& n, const Cursor& c, Scenario& s) {
  s.plant.initial_slack = read_group(n, c, kAnyNumber);
  s.plant.initial_slack_set = true;
}

void apply_projection(const toml::node& n, const Cursor& c, Scenario& s) {
  s.controller.projection = read_flag(n, c);
  s.controller.projection_set = true;
}

/// robust_groups: names from the ParameterGroup table, each at most once.
void apply_robust_groups(const toml::node& n, const Cursor& c, Scenario& s) {
  static const Choices<ParameterGroup> groups = choices_of<ParameterGroup>();
  const toml::array& a = read_array(n, c, "an array of group names");
  std::array<bool, 4> robust{};
  for (std::size_t i = 0; i < a.size(); ++i) {
    const Cursor e = c.element(i, a.size());
    const auto g = static_cast<std::size_t>(read_choice(a[i], e, groups));
    if (robust[g]) e.fail("'" + std::string(groups[g].first) + "' is listed twice");
    robust[g] = true;
  }
  s.controller.robust_groups = robust;
}

ParameterRecord robust_groups_value(const Scenario& s) {
  std::vector<std::string> robust;
  for (std::size_t k = 0; k < kParameterGroups.size(); ++k)
    if (s.controller.robust_groups[k]) robust.emplace_back(enum_name(kParameterGroups[k]));
  return record_of(robust);
}

void apply_inertia(const toml::node& n, const Cursor& c, Scenario& s) {
  s.body.inertia = read_inertia(n, c);
}

/// The element keys of J0 (body.inertia_xx ... body.inertia_yz), applied after body.inertia:
/// each sets one entry (a product of inertia both of its symmetric entries). Whether the
/// resulting J0 is a rigid body's (positive definite, principal moments obeying the triangle
/// inequality) is checked in finish(), once every element is set.
struct InertiaElement {
  std::string_view key;
  int row, col;
};
constexpr std::array<InertiaElement, 6> kInertiaElements{{{"body.inertia_xx", 0, 0},
                                                          {"body.inertia_yy", 1, 1},
                                                          {"body.inertia_zz", 2, 2},
                                                          {"body.inertia_xy", 0, 1},
                                                          {"body.inertia_xz", 0, 2},
                                                          {"body.inertia_yz", 1, 2}}};

Field inertia_element(const InertiaElement& e) {
  const bool diagonal = e.row == e.col;
  const Bound bound = diagonal ? kPositive : kAnyNumber;
  const int r = e.row, k = e.col;
  Field f{e.key, Shape::real, [=](const toml::node& n, const Cursor& c, Scenario& s) {
            const double v = checked(read_real(n, c), bound, c);
            s.body.inertia(r, k) = v;
            s.body.inertia(k, r) = v;
          }};
  f.value = [=](const Scenario& s) { return record_of(s.body.inertia(r, k)); };
  f.range = diagonal ? "> 0 (J0: see body.inertia)" : "(J0: see body.inertia)";
  f.unit = "kg m^2";
  f.doc = diagonal ? "one diagonal entry of J0 (overrides body.inertia's)"
                   : "one product of inertia of J0, both symmetric entries";
  return f;
}

/// Why J0 cannot be a rigid body's inertia about its centre of mass, or "" if it can: it must
/// be positive definite, and its principal moments must obey the triangle inequality
/// J1 <= J2 + J3 (J2 + J3 - J1 = 2 * integral of x1^2 dm >= 0; equality is a flat plate, as
/// the paper's diag(0.225, 0.225, 0.45) is). Rounding of the eigenvalues is allowed for by a
/// relative 1e-12 of the trace.
std::string inertia_problem(const Mat3& j) {
  // The principal moments in increasing order: a diagonal J0's own entries (exactly, so the
  // flat plate's equality holds bit for bit), else the eigenvalues (Eigen sorts them).
  const bool diagonal = j(0, 1) == 0.0 && j(0, 2) == 0.0 && j(1, 2) == 0.0;
  Vec3 m = diagonal
               ? Vec3(j.diagonal())
               : Vec3(Eigen::SelfAdjointEigenSolver<Mat3>(j, Eigen::EigenvaluesOnly).eigenvalues());
  std::sort(m.data(), m.data() + 3);
  const std::string moments = num(m[0]) + ", " + num(m[1]) + ", " + num(m[2]) + " kg m^2";
  if (!(m[0] > 0.0))
    return "the inertia matrix is not positive definite (principal moments " + moments + ")";
  if (m[2] > m[0] + m[1] + 1e-12 * (m[0] + m[1] + m[2]))
    return "the inertia matrix breaks the triangle inequality of a rigid body's principal "
           "moments (J1 <= J2 + J3): principal moments " +
           moments + ", and " + num(m[2]) + " > " + num(m[0]) + " + " + num(m[1]);
  return "";
}

void apply_description(const toml::node& n, const Cursor& c, Scenario&) { read_text(n, c); }

/// Every key of a study file, in the order it is applied. Keys not listed are errors.
/// Adding a key is one entry here (docs/architecture.md, "Studies, field table, executors").
const std::vector<Field>& schema() {
  const Bound cadence{0.0, 5.0, true, false};
  const Bound unit_interval{0.0, 1.0, false, false};
  const Bound rtol{0.0, 1e-2, true, false};

  static const std::vector<Field> fields = {
      part("include", Shape::texts, false)
          .says("study files merged into this one (relative to it)"),

      table("study", false),
      custom(
          "study.name", Shape::text, apply_study_name,
          [](const Scenario& s) { return record_of(s.name); }, Need::always, false)
          .records("name")
          .admits("a plain file name: no / or \\, no leading ., no control or format characters")
          .says("the study's name (output file results/NAME.h5)"),
      custom("study.description", Shape::text, apply_description, nullptr, Need::optional, false)
          .says("free text"),

      custom("geometry", Shape::table, apply_geometry, nullptr)
          .says("rail layout: file = \"...\" or three [[geometry.rail]] (default MODEL.md §9)"),
      part("geometry.file", Shape::text).says("a TOML file of three [[rail]] tables"),
      part("geometry.rail", Shape::tables, false)
          .says("three rails, each origin, direction, travel, attachment"),
      part("geometry.rail.origin", Shape::vector, false)
          .typed("[3 numbers]")
          .in("m")
          .says("rail origin r_i0 (world frame)"),
      part("geometry.rail.direction", Shape::vector, false)
          .typed("[3 numbers]")
          .admits("unit vector (within 1e-5 of unit length; normalised)")
          .says("rail direction s_i"),
      part("geometry.rail.travel", Shape::vector, false)
          .typed("[2 numbers]")
          .in("m")
          .admits("[min, max], min < max")
          .says("trolley travel lambda_i"),
      part("geometry.rail.attachment", Shape::vector, false)
          .typed("[3 numbers]")
          .in("m")
          .says("attachment p_i in the body frame"),

      table("body"),
      real("body.mass", kPositive, WIRESIM_MEMBER(body.mass))
          .in("kg")
          .records("body/mass")
          .says("body mass m"),
      custom("body.inertia", Shape::inertia, apply_inertia, value_of(WIRESIM_MEMBER(body.inertia)))
          .in("kg m^2")
          .admits("SPD, triangle inequality")
          .records("body/inertia")
          .says("J0, body-frame inertia"),
      inertia_element(kInertiaElements[0]),
      inertia_element(kInertiaElements[1]),
      inertia_element(kInertiaElements[2]),
      inertia_element(kInertiaElements[3]),
      inertia_element(kInertiaElements[4]),
      inertia_element(kInertiaElements[5]),

      table("reference"),
      vector<6>("reference.start", kAnyNumber, WIRESIM_MEMBER(reference.start), Need::required)
          .in("m, rad")
          .records("reference/start")
          .says("q1 = (x, y, z, roll, pitch, yaw)"),
      vector<6>("reference.goal", kAnyNumber, WIRESIM_MEMBER(reference.goal), Need::required)
          .in("m, rad")
          .records("reference/goal")
          .says("q2"),
      real("reference.duration", kPositive, WIRESIM_MEMBER(reference.duration))
          .in("s")
          .records("reference/duration")
          .says("T_f of the quintic"),

      table("loads"),
      choice("loads.model", WIRESIM_MEMBER(loads.model))
          .records("loads/model")
          .says("load model (MODEL.md §8)"),
      real("loads.body_weight", kPositive, WIRESIM_MEMBER(loads.body_weight))
          .in("N")
          .records("loads/body_weight")
          .says("W (gait, passive)"),
      real("loads.cadence", cadence, WIRESIM_MEMBER(loads.cadence))
          .in("1/s")
          .records("loads/cadence")
          .says("steps per second (gait, passive)"),
      real("loads.level", unit_interval, WIRESIM_MEMBER(loads.level))
          .records("loads/level")
          .says("gait-force level"),
      vector<3>("loads.foot_lever", kAnyNumber, WIRESIM_MEMBER(loads.foot_lever))
          .in("m")
          .records("loads/foot_lever")
          .says("walking frame (anterior, lateral, down)"),
      real("loads.support_fraction", kNonNegative, WIRESIM_MEMBER(loads.support_fraction))
          .says("gait vertical force centre, fraction of W (MODEL.md §11; the paper's 1.05)"),
      real("loads.support_amplitude", kNonNegative, WIRESIM_MEMBER(loads.support_amplitude))
          .says("gait vertical half-range at level 1, fraction of W (the paper's 0.35)"),
      vector<3>("loads.force_mean", kAnyNumber, WIRESIM_MEMBER(loads.force_mean))
          .in("N")
          .says("harmonic load f0 (f_d = f0 + f1 sin(omega t))"),
      vector<3>("loads.force_amplitude", kAnyNumber, WIRESIM_MEMBER(loads.force_amplitude))
          .in("N")
          .says("harmonic load f1"),
      vector<3>("loads.torque_mean", kAnyNumber, WIRESIM_MEMBER(loads.torque_mean))
          .in("N m")
          .says("harmonic load tau0 (tau_d = tau0 + tau1 sin(omega t))"),
      vector<3>("loads.torque_amplitude", kAnyNumber, WIRESIM_MEMBER(loads.torque_amplitude))
          .in("N m")
          .says("harmonic load tau1"),
      real("loads.frequency", kPositive, WIRESIM_MEMBER(loads.frequency))
          .in("rad/s")
          .says("harmonic load omega"),
      custom("loads.table", Shape::text, apply_load_table,
             [](const Scenario& s) { return record_of(s.loads.table_file); })
          .records("loads/table_file")
          .admits("a CSV file t,fx,fy,fz,tx,ty,tz")
          .says("load samples (model = \"table\")"),

      table("plant"),
      choice("plant.kind", WIRESIM_MEMBER(plant.kind))
          .says("ideal (MODEL.md §3-4) or elastic (the physical rig, §10)"),
      group3("plant.EA", kPositive, WIRESIM_MEMBER(plant.elastic.ea))
          .in("N")
          .says("rope stiffness EA_i (elastic plant)"),
      group3("plant.beta", kNonNegative, WIRESIM_MEMBER(plant.elastic.beta))
          .in("s")
          .says("stiffness-proportional rope damping beta_i"),
      real("plant.t_floor", kNonNegative, WIRESIM_MEMBER(plant.elastic.t_floor))
          .in("N")
          .says("pretension floor of the tension command"),
      real("plant.omega_t", kPositive, WIRESIM_MEMBER(plant.elastic.omega_t))
          .in("rad/s")
          .says("trolley servo bandwidth"),
      real("plant.omega_w", kPositive, WIRESIM_MEMBER(plant.elastic.omega_w))
          .in("rad/s")
          .says("winch servo bandwidth"),
      real("plant.zeta", kPositive, WIRESIM_MEMBER(plant.elastic.zeta))
          .says("servo damping ratio (both servos)"),
      flag("plant.trolley_feedforward", WIRESIM_MEMBER(plant.elastic.trolley_feedforward))
          .says("trolley velocity feedforward lambda_dot^ff along the reference"),
      flag("plant.winch_feedforward", WIRESIM_MEMBER(plant.elastic.winch_feedforward))
          .says("winch rate feedforward L_dot^ref"),
      real("plant.trolley_speed_limit", kNonNegative,
           WIRESIM_MEMBER(plant.elastic.trolley_speed_limit))
          .in("m/s")
          .says("|lambda_dot| limit (0: none)"),
      real("plant.trolley_accel_limit", kNonNegative,
           WIRESIM_MEMBER(plant.elastic.trolley_accel_limit))
          .in("m/s^2")
          .says("|lambda_ddot| limit (0: none)"),
      real("plant.winch_peak_tension", kNonNegative,
           WIRESIM_MEMBER(plant.elastic.winch_peak_tension))
          .in("N")
          .says("winch peak tension, t_i* <= this (0: none)"),
      flag("plant.servos_held", WIRESIM_MEMBER(plant.servos_held))
          .says("no control: the servos hold lambda(0), L(0); the commands reach no actuator"),
      custom("plant.initial_slack", Shape::group3, apply_initial_slack, nullptr, Need::optional,
             false)
          .in("m")
          .admits("any number (negative: stretched); unset: L(0) from the first tension command")
          .says("L_i(0) - l_i(0) at the start (elastic plant)"),

      table("controller"),
      choice("controller.kind", WIRESIM_MEMBER(controller.kind)).records("controller/kind"),
      choice("controller.layout", WIRESIM_MEMBER(controller.layout))
          .records("controller/layout")
          .says("parameter layout (MODEL.md §5)"),
      choice("controller.sgn", WIRESIM_MEMBER(controller.realisation))
          .records("controller/realisation")
          .says("realisation of k o sgn(s) (MODEL.md §7)"),
      axes6("controller.lambda", kPositive, WIRESIM_MEMBER(controller.lambda))
          .in("1/s")
          .records("controller/lambda")
          .tunable()
          .says("Lambda: scalar, [6] or { position, attitude }"),
      axes_part("controller.lambda.position", kPositive, WIRESIM_MEMBER(controller.lambda), 0)
          .in("1/s")
          .tunable(),
      axes_part("controller.lambda.attitude", kPositive, WIRESIM_MEMBER(controller.lambda), 3)
          .in("1/s")
          .tunable(),
      axes6("controller.kd", kNonNegative, WIRESIM_MEMBER(controller.kd))
          .in("N s/m, N m s/rad")
          .records("controller/kd")
          .tunable()
          .says("K_D"),
      axes_part("controller.kd.position", kNonNegative, WIRESIM_MEMBER(controller.kd), 0)
          .in("N s/m")
          .tunable(),
      axes_part("controller.kd.attitude", kNonNegative, WIRESIM_MEMBER(controller.kd), 3)
          .in("N m s/rad")
          .tunable(),
      axes6("controller.eta", kNonNegative, WIRESIM_MEMBER(controller.eta))
          .in("N, N m")
          .records("controller/eta")
          .tunable()
          .says("eta, robust margin"),
      axes_part("controller.eta.position", kNonNegative, WIRESIM_MEMBER(controller.eta), 0)
          .in("N")
          .tunable(),
      axes_part("controller.eta.attitude", kNonNegative, WIRESIM_MEMBER(controller.eta), 3)
          .in("N m")
          .tunable(),
      axes6("controller.boundary_layer", kPositive, WIRESIM_MEMBER(controller.boundary_layer))
          .in("m/s, rad/s")
          .records("controller/boundary_layer")
          .tunable()
          .says("phi (sgn = boundary_layer)"),
      axes_part("controller.boundary_layer.position", kPositive,
                WIRESIM_MEMBER(controller.boundary_layer), 0)
          .in("m/s")
          .tunable(),
      axes_part("controller.boundary_layer.attitude", kPositive,
                WIRESIM_MEMBER(controller.boundary_layer), 3)
          .in("rad/s")
          .tunable(),
      real("controller.sample_rate", kPositive, WIRESIM_MEMBER(controller.sample_rate))
          .in("Hz")
          .records("controller/sample_rate")
          .says("f_c (sgn = sampled)"),
      choice("controller.sample_switching", WIRESIM_MEMBER(controller.sample_switching))
          .records("controller/sample_switching")
          .says("switching function of the sampled robust law at each sample: sgn(s_k) or "
                "sat(s_k / phi) (sgn = sampled; boundary_layer also admitted with sgn = "
                "boundary_layer)"),
      choice("controller.computation_delay", WIRESIM_MEMBER(controller.computation_delay))
          .records("controller/computation_delay")
          .says("one_sample: u_k computed at t_k is applied from t_{k+1} (sgn = sampled only)"),
      axes6("controller.noise_pose", kNonNegative, WIRESIM_MEMBER(controller.noise_pose))
          .in("m, rad")
          .records("controller/noise_pose")
          .says("std dev of the noise on the measured pose: scalar, [6] or { position, "
                "attitude } (sgn = sampled only)"),
      axes_part("controller.noise_pose.position", kNonNegative,
                WIRESIM_MEMBER(controller.noise_pose), 0)
          .in("m"),
      axes_part("controller.noise_pose.attitude", kNonNegative,
                WIRESIM_MEMBER(controller.noise_pose), 3)
          .in("rad"),
      axes6("controller.noise_twist", kNonNegative, WIRESIM_MEMBER(controller.noise_twist))
          .in("m/s, rad/s")
          .records("controller/noise_twist")
          .says("std dev of the noise on the measured twist (v, omega) (sgn = sampled only)"),
      axes_part("controller.noise_twist.position", kNonNegative,
                WIRESIM_MEMBER(controller.noise_twist), 0)
          .in("m/s"),
      axes_part("controller.noise_twist.attitude", kNonNegative,
                WIRESIM_MEMBER(controller.noise_twist), 3)
          .in("rad/s"),
      integer("controller.noise_seed", 0, WIRESIM_MEMBER(controller.noise_seed))
          .records("controller/noise_seed")
          .says("seed of the measurement noise, keyed on (seed, Monte Carlo sample, k, "
                "component)"),
      real("controller.gain_smoothing", kNonNegative, WIRESIM_MEMBER(controller.gain_smoothing))
          .records("controller/gain_smoothing")
          .says("eps of sqrt(y^2 + eps^2) >= |y| in k_i"),
      real("controller.sliding_stabilisation", kNonNegative,
           WIRESIM_MEMBER(controller.sliding_stabilisation))
          .in("1/s")
          .records("controller/sliding_stabilisation")
          .says("alpha while sliding"),
      custom("controller.projection", Shape::flag, apply_projection,
             value_of(WIRESIM_MEMBER(controller.projection)))
          .records("controller/projection")
          .admits("true or false")
          .says("p_hat onto the physical box; unset: on for sgn = \"sampled\" only"),
      custom("controller.robust_groups", Shape::texts, apply_robust_groups, robust_groups_value)
          .records("controller/robust_groups")
          .admits("each one of: " + enum_choices<ParameterGroup>())
          .says("groups held robustly (the rest adapted)"),

      table("controller.adaptation_rate").says("Gamma^-1 per group"),
      real("controller.adaptation_rate.mass", kPositive,
           WIRESIM_MEMBER(controller.adaptation_rate.mass))
          .records("controller/adaptation_rate/mass")
          .tunable(),
      group3("controller.adaptation_rate.force", kPositive,
             WIRESIM_MEMBER(controller.adaptation_rate.force))
          .records("controller/adaptation_rate/force")
          .tunable(),
      group3("controller.adaptation_rate.torque", kPositive,
             WIRESIM_MEMBER(controller.adaptation_rate.torque))
          .records("controller/adaptation_rate/torque")
          .tunable(),
      real("controller.adaptation_rate.inertia", kPositive,
           WIRESIM_MEMBER(controller.adaptation_rate.inertia))
          .records("controller/adaptation_rate/inertia")
          .tunable(),

      table("controller.initial_estimate"),
      real("controller.initial_estimate.mass", kAnyNumber,
           WIRESIM_MEMBER(controller.initial_estimate.mass))
          .in("kg")
          .records("controller/initial_estimate/mass")
          .says("every mass entry of p_hat(0)"),
      group3("controller.initial_estimate.force", kAnyNumber,
             WIRESIM_MEMBER(controller.initial_estimate.force))
          .in("N")
          .records("controller/initial_estimate/force"),
      group3("controller.initial_estimate.torque", kAnyNumber,
             WIRESIM_MEMBER(controller.initial_estimate.torque))
          .in("N m")
          .records("controller/initial_estimate/torque"),
      // One axis each, so that a [[sample]] can draw it (p_hat(0) of f_d, tau_d; issue 13).
      axis_element("controller.initial_estimate.force_x",
                   WIRESIM_MEMBER(controller.initial_estimate.force), 0, "x entry of f_hat_d(0)")
          .in("N"),
      axis_element("controller.initial_estimate.force_y",
                   WIRESIM_MEMBER(controller.initial_estimate.force), 1, "y entry of f_hat_d(0)")
          .in("N"),
      axis_element("controller.initial_estimate.force_z",
                   WIRESIM_MEMBER(controller.initial_estimate.force), 2, "z entry of f_hat_d(0)")
          .in("N"),
      axis_element("controller.initial_estimate.torque_x",
                   WIRESIM_MEMBER(controller.initial_estimate.torque), 0, "x entry of tau_hat_d(0)")
          .in("N m"),
      axis_element("controller.initial_estimate.torque_y",
                   WIRESIM_MEMBER(controller.initial_estimate.torque), 1, "y entry of tau_hat_d(0)")
          .in("N m"),
      axis_element("controller.initial_estimate.torque_z",
                   WIRESIM_MEMBER(controller.initial_estimate.torque), 2, "z entry of tau_hat_d(0)")
          .in("N m"),
      real("controller.initial_estimate.inertia_fraction", kPositive,
           WIRESIM_MEMBER(controller.initial_estimate.inertia))
          .records("controller/initial_estimate/inertia")
          .says("J0 estimate as a fraction of the true J0"),

      table("controller.robust_bounds"),
      choice("controller.robust_bounds.source", WIRESIM_MEMBER(controller.bounds_source))
          .records("controller/bounds_source")
          .says("nominals and bounds (MODEL.md §6)"),
      table("controller.robust_bounds.nominal"),
      real("controller.robust_bounds.nominal.mass", kAnyNumber,
           WIRESIM_MEMBER(controller.nominal.mass))
          .in("kg")
          .records("controller/nominal/mass"),
      group3("controller.robust_bounds.nominal.force", kAnyNumber,
             WIRESIM_MEMBER(controller.nominal.force))
          .in("N")
          .records("controller/nominal/force"),
      group3("controller.robust_bounds.nominal.torque", kAnyNumber,
             WIRESIM_MEMBER(controller.nominal.torque))
          .in("N m")
          .records("controller/nominal/torque"),
      real("controller.robust_bounds.nominal.inertia", kAnyNumber,
           WIRESIM_MEMBER(controller.nominal.inertia))
          .in("kg m^2")
          .records("controller/nominal/inertia"),
      table("controller.robust_bounds.bound"),
      real("controller.robust_bounds.bound.mass", kNonNegative,
           WIRESIM_MEMBER(controller.bound.mass))
          .in("kg")
          .records("controller/bound/mass"),
      group3("controller.robust_bounds.bound.force", kNonNegative,
             WIRESIM_MEMBER(controller.bound.force))
          .in("N")
          .records("controller/bound/force"),
      group3("controller.robust_bounds.bound.torque", kNonNegative,
             WIRESIM_MEMBER(controller.bound.torque))
          .in("N m")
          .records("controller/bound/torque"),
      real("controller.robust_bounds.bound.inertia", kNonNegative,
           WIRESIM_MEMBER(controller.bound.inertia))
          .in("kg m^2")
          .records("controller/bound/inertia"),

      table("solver"),
      choice("solver.method", WIRESIM_MEMBER(solver.method))
          .records("solver/method")
          .says("integrator: auto (erk for sgn = sampled, else bdf), bdf, adams (CVODE), erk, dirk "
                "(ARKODE)"),
      choice("solver.linear_solver", WIRESIM_MEMBER(solver.linear_solver))
          .records("solver/linear_solver")
          .says("CVODE's Newton linear solver: auto (eigen on the elastic plant, else sundials), "
                "sundials (SUNLinSol_Dense), eigen (Eigen's partial-pivoting LU), schur (the "
                "adapted estimates eliminated first, SUNDIALS' LU on the rest)"),
      choice("solver.wire_solve", WIRESIM_MEMBER(solver.wire_solve))
          .records("solver/wire_solve")
          .says("the wire distribution B u = [w; 0]: reduced (the force balance eliminates T3, "
                "a 6 x 6 LU), full (the 9 x 9 LU of B)"),
      real("solver.rtol", rtol, WIRESIM_MEMBER(solver.rtol)).records("solver/rtol"),
      real("solver.atol", kPositive, WIRESIM_MEMBER(solver.atol)).records("solver/atol"),
      // At least one step of the 1 ms metric grid (issue 10: duration = horizon = 1e-6 ran "ok"
      // with t_end = 0); at most kMaxHorizon (the grid index stays exact).
      real("solver.horizon", Bound{kMetricGrid, kMaxHorizon}, WIRESIM_MEMBER(solver.horizon))
          .in("s")
          .records("solver/horizon")
          .admits("in [0.001, 1e12], >= reference.duration, stored series <= 1 GiB"),
      integer("solver.max_steps", 1, WIRESIM_MEMBER(solver.max_steps)).records("solver/max_steps"),
      real("solver.max_step", kNonNegative, WIRESIM_MEMBER(solver.max_step))
          .in("s")
          .records("solver/max_step")
          .says("0 = no limit"),
      flag("solver.sliding", WIRESIM_MEMBER(solver.sliding))
          .records("solver/sliding")
          .says("Filippov sliding"),
      real("solver.sliding_tolerance", kPositive, WIRESIM_MEMBER(solver.sliding_tolerance))
          .in("m/s, rad/s")
          .records("solver/sliding_tolerance"),
      integer("solver.max_events_at_instant", 1, WIRESIM_MEMBER(solver.max_events_at_instant))
          .records("solver/max_events_at_instant"),
      real("solver.chattering_window", kPositive, WIRESIM_MEMBER(solver.chattering_window))
          .in("s")
          .records("solver/chattering_window"),
      integer("solver.chattering_events", 1, WIRESIM_MEMBER(solver.chattering_events))
          .records("solver/chattering_events"),

      table("output"),
      custom("output.interval", Shape::real, apply_output_interval,
             value_of(WIRESIM_MEMBER(output.interval)))
          .in("s")
          .records("output/interval")
          .admits("a positive multiple of 0.001, <= solver.horizon (<= 1e12)")
          .says("stored time-series grid (sweeps: 0.02 unless set)"),
      custom("output.channels", Shape::texts, apply_output_channels, output_channels_value)
          .admits(
              "names from: t, q, q_d, e, s, p_hat, u, tension, trolley, length, sigma, k, cond_B")
          .says("stored channels (sweeps: t, e, tension, trolley unless set)"),

      table("initial"),
      vector<6>("initial.pose_offset", kAnyNumber, WIRESIM_MEMBER(initial.pose_offset))
          .in("m, rad")
          .records("initial/pose_offset")
          .says("q(0) - q_d(0)"),
      vector<6>("initial.twist", kAnyNumber, WIRESIM_MEMBER(initial.twist))
          .in("m/s, rad/s")
          .records("initial/twist")
          .says("nu(0) = (v, omega)"),

      part("sweep", Shape::tables, false).says("sweep axes: key or keys, values or range"),
      part("sweep.key", Shape::text, false),
      part("sweep.keys", Shape::texts, false),
      part("sweep.values", Shape::any, false),
      part("sweep.range", Shape::vector, false).admits("[start, stop, count]"),

      // Monte Carlo (docs/monte-carlo.md): read by read_monte_carlo(), not applied.
      table("monte_carlo", false).says("Monte Carlo: samples, seed, latin_hypercube, confidence"),
      part("monte_carlo.samples", Shape::integer, false).admits(">= 1").says("samples N"),
      part("monte_carlo.seed", Shape::integer, false).admits(">= 0").says("study seed"),
      part("monte_carlo.latin_hypercube", Shape::flag, false).says("stratified draws"),
      part("monte_carlo.confidence", Shape::real, false)
          .admits("in (0, 1)")
          .says("level of the Wilson and Clopper-Pearson intervals (default 0.95)"),
      part("sample", Shape::tables, false).says("a distribution over one numeric study key"),
      part("sample.key", Shape::text, false),
      part("sample.distribution", Shape::text, false)
          .admits("one of: uniform, normal, lognormal, truncated_normal"),
      part("sample.mean", Shape::real, false),
      part("sample.sd", Shape::real, false).admits("> 0"),
      part("sample.low", Shape::real, false),
      part("sample.high", Shape::real, false),
  };
  return fields;
}

#undef WIRESIM_MEMBER

const Field* find_field(std::string_view key) {
  for (const Field& f : schema())
    if (f.key == key) return &f;
  return nullptr;
}

bool is_sweepable(const Field& f) {
  return f.sweepable && f.shape != Shape::table && f.shape != Shape::tables;
}

/// /parameters values that no single key sets: the resolved geometry, the load table's
/// samples, the projection box and the pitch guard (Scenario members without a study key).
void derived_records(const RunSpec& spec, std::vector<ParameterRecord>& out) {
  const Scenario& s = spec.scenario;
  auto add = [&](std::string group, std::string name, ParameterRecord r, bool dataset = false) {
    r.group = std::move(group);
    r.name = std::move(name);
    r.dataset = dataset;
    out.push_back(std::move(r));
  };
  add("", "pitch_guard", record_of(s.pitch_guard));
  std::vector<std::string> swept;
  for (const auto& [key, value] : spec.swept) swept.push_back(key + "=" + value);
  add("", "swept", record_of(swept));
  {
    std::array<double, 9> origin{}, direction{}, attachments{};
    std::array<double, 6> travel{};
    for (int i = 0; i < 3; ++i)
      for (int k = 0; k < 3; ++k) {
        origin[3 * i + k] = s.geometry.rails[i].origin[k];
        direction[3 * i + k] = s.geometry.rails[i].direction[k];
        attachments[3 * i + k] = s.geometry.attachments[i][k];
      }
    for (int i = 0; i < 3; ++i) {
      travel[2 * i] = s.geometry.rails[i].travel_min;
      travel[2 * i + 1] = s.geometry.rails[i].travel_max;
    }
    add("geometry", "rail_origin", reals_of(origin.data(), {3, 3}), true);
    add("geometry", "rail_direction", reals_of(direction.data(), {3, 3}), true);
    add("geometry", "rail_travel", reals_of(travel.data(), {3, 2}), true);
    add("geometry", "attachments", reals_of(attachments.data(), {3, 3}), true);
  }
  if (!s.loads.table.empty()) {
    std::vector<double> rows;
    for (const auto& r : s.loads.table) {
      rows.push_back(r.t);
      rows.insert(rows.end(), r.force.data(), r.force.data() + 3);
      rows.insert(rows.end(), r.torque.data(), r.torque.data() + 3);
    }
    add("loads", "table", reals_of(rows.data(), {s.loads.table.size(), 7}), true);
  }
  const ControllerSpec& c = s.controller;
  add("controller", "projection_set", record_of(c.projection_set));
  add("controller", "projection_mass_min", record_of(c.projection_mass_min));
  add("controller", "projection_mass_max", record_of(c.projection_mass_max));
  add("controller", "projection_inertia_max", record_of(c.projection_inertia_max));
}

// ---------------------------------------------------------------------------------------------
// Unknown keys
// ---------------------------------------------------------------------------------------------

/// The nearest valid key to an unknown one, by edit distance among the keys valid at its level
/// (a typo) and among all full dotted names (a typo, or a key put in the wrong table: there the
/// distance is that of the last segments plus one, so '[body] duration' finds
/// 'reference.duration'). Ties go to the key at the same level. `rest` extends the unknown key
/// into an unknown table (".kd" for "[controler] kd = ...").
std::string suggestion(std::string_view display_parent, std::string_view schema_parent,
                       std::string_view segment, std::string_view rest,
                       const std::function<bool(const Field&)>& allowed) {
  std::string best;
  std::size_t best_distance = std::numeric_limits<std::size_t>::max();
  for (const Field& f : schema()) {
    if (!allowed(f) || parent_of(f.key) != schema_parent) continue;
    const std::size_t d = edit_distance(segment, leaf_of(f.key));
    if (d < best_distance) {
      best_distance = d;
      const bool extends = find_field(std::string(f.key) + std::string(rest)) != nullptr;
      best = join(display_parent, leaf_of(f.key)) + (extends ? std::string(rest) : "");
    }
  }
  const std::string full = join(schema_name(display_parent), segment) + std::string(rest);
  for (const Field& f : schema()) {
    if (!allowed(f)) continue;
    const std::size_t d =
        std::min(edit_distance(full, f.key), edit_distance(segment, leaf_of(f.key)) + 1);
    if (d < best_distance) {
      best_distance = d;
      best = std::string(f.key);
    }
  }
  return best;
}

struct UnknownKey {
  std::string parent;   ///< display path of the enclosing table
  std::string segment;  ///< the unknown key at that level
  const toml::node* node;
};

void collect_unknown(const toml::table& t, const std::string& at, std::vector<UnknownKey>& out) {
  for (const auto& [k, v] : t) {
    const std::string path = join(at, k.str());
    const Field* f = find_field(schema_name(path));
    if (!f) {
      out.push_back({at, std::string(k.str()), &v});
      continue;
    }
    if (const auto* sub = v.as_table();
        sub && (f->shape == Shape::table || f->shape == Shape::axes6))
      collect_unknown(*sub, path, out);
    if (const auto* a = v.as_array(); a && f->shape == Shape::tables)
      for (std::size_t i = 0; i < a->size(); ++i)
        if (const auto* e = (*a)[i].as_table()) collect_unknown(*e, indexed(path, i), out);
  }
}

/// The first key of a table in document order.
std::optional<std::pair<std::string, const toml::node*>> first_key(const toml::table& t) {
  std::optional<std::pair<std::string, const toml::node*>> first;
  toml::source_position pos{};
  for (const auto& [k, v] : t) {
    const auto& b = k.source().begin;
    if (!first || b.line < pos.line || (b.line == pos.line && b.column < pos.column)) {
      first.emplace(std::string(k.str()), &v);
      pos = b;
    }
  }
  return first;
}

/// Throws for the first unknown key (in document order) of `t`, whose path is `at`.
void check_keys(const toml::table& t, const std::string& at, const Locator& loc) {
  std::vector<UnknownKey> unknown;
  collect_unknown(t, at, unknown);
  if (unknown.empty()) return;
  auto line_of = [&](const UnknownKey& u) {
    const Locator::Place p = loc.at(join(u.parent, u.segment));
    return p.region ? std::pair(p.region->begin.line, p.region->begin.column)
                    : std::pair<toml::source_index, toml::source_index>(0, 0);
  };
  const UnknownKey& u = *std::min_element(
      unknown.begin(), unknown.end(),
      [&](const UnknownKey& a, const UnknownKey& b) { return line_of(a) < line_of(b); });
  // An unknown table is named by its first key: "[controler] kd = ..." is 'controler.kd'.
  std::string rest;
  for (const toml::node* n = u.node; n && n->is_table();) {
    const auto first = first_key(*n->as_table());
    if (!first) break;
    rest += "." + first->first;
    n = first->second;
  }
  const std::string full_key = join(u.parent, u.segment) + rest;
  const std::string key = shown(full_key);  // a 1 MB key is named by its start
  std::string hint = suggestion(u.parent, schema_name(u.parent), u.segment, rest,
                                [](const Field&) { return true; });
  // A key put in the wrong table (issue 10: '[gait] level'): its name is a key of another
  // table. Suggest that key, and name every table that has a key of this name.
  const std::string_view leaf = leaf_of(full_key);
  std::string tables;
  std::string first;
  for (const Field& f : schema())
    if (leaf_of(f.key) == leaf && f.key.find('.') != std::string_view::npos && f.apply != nullptr) {
      if (first.empty()) first = std::string(f.key);
      tables += (tables.empty() ? "[" : ", [") + parent_of(f.key) + "]";
    }
  std::string where;
  if (!first.empty() && schema_name(full_key) != first) {
    if (leaf_of(hint) != leaf) hint = first;
    where = " ('" + std::string(leaf) + "' is a key of " + tables + ")";
  }
  loc.fail(full_key, join(u.parent, u.segment),
           "unknown key '" + key + "'; did you mean '" + hint + "'?" + where);
}

// ---------------------------------------------------------------------------------------------
// Documents, includes and rail files
// ---------------------------------------------------------------------------------------------

toml::table parse_document(const std::string& text, const std::string& path) {
  try {
    return toml::parse(std::string_view(text), std::string_view(path));
  } catch (const toml::parse_error& e) {
    throw StudyError(path, static_cast<int>(e.source().begin.line),
                     static_cast<int>(e.source().begin.column), "", std::string(e.description()));
  }
}

std::string place_text(const Locator& loc, std::string_view path) {
  const Locator::Place p = loc.at(path);
  std::string out = loc.file_of(p);
  if (p.region)
    out +=
        ":" + std::to_string(p.region->begin.line) + ":" + std::to_string(p.region->begin.column);
  return out;
}

/// Merges an included document into `dst`; a key set in both is an error naming both places.
void merge(toml::table& dst, toml::table& src, const std::string& at, const Locator& dst_loc,
           const Locator& src_loc) {
  for (auto&& [k, v] : src) {
    const std::string path = join(at, k.str());
    toml::node* d = dst.get(k.str());
    if (!d) {
      dst.insert(k, std::move(v));
    } else if (d->is_table() && v.is_table()) {
      merge(*d->as_table(), *v.as_table(), path, dst_loc, src_loc);
    } else {
      dst_loc.fail(path, path, "set both here and in " + place_text(src_loc, path));
    }
  }
}

/// Refuses an array longer than the run limit anywhere in a freshly parsed document, before
/// anything is built from it (issue 10, defect 4: a 10^7-element `values` list took 5 GB before
/// the 100,000-run limit was checked). No array of a valid study is that long.
void check_array_sizes(const toml::node& node, const std::string& path, const std::string& file) {
  if (const toml::table* t = node.as_table()) {
    for (const auto& [k, v] : *t)
      if (v.is_table() || v.is_array()) check_array_sizes(v, join(path, k.str()), file);
  } else if (const toml::array* a = node.as_array()) {
    if (a->size() > kMaxRuns) {
      const auto& b = a->source().begin;
      throw StudyError(file, static_cast<int>(b.line), static_cast<int>(b.column), shown(path),
                       "an array of " + std::to_string(a->size()) + " values: more than " +
                           std::to_string(kMaxRuns) +
                           ", the limit on the runs of a study (a sweep axis or the product of "
                           "the axes)");
    }
    for (std::size_t i = 0; i < a->size(); ++i)
      if ((*a)[i].is_table() || (*a)[i].is_array())
        check_array_sizes((*a)[i], indexed(path, i), file);
  }
}

/// Parses a document and, recursively, its includes (relative to it), merged into one table.
/// `sources` receives the positions of every key, each in its own file.
/// `included`: every file included so far in this study (canonical path -> where), so that a
/// file included twice is named as such (issue 10, defect 8: it said "set both here and in
/// d.toml:2:1" about the same line).
toml::table read_document(const std::string& text, const std::string& path, Sources& sources,
                          std::vector<std::string>& chain,
                          std::map<std::string, std::string>& included) {
  toml::table doc = parse_document(text, path);
  check_array_sizes(doc, "", path);
  for (const auto& entry : sources_of(doc, path)) sources.insert(entry);
  const toml::node* include = doc.get("include");
  if (!include) return doc;

  const Locator loc(sources, path);  // sees this file and, as they merge, its includes
  const Cursor c{loc, nullptr, "include", "include", ""};
  std::vector<std::pair<std::string, std::string>> names;  // (file name, path locating it)
  if (include->is_string()) {
    names.emplace_back(read_text(*include, c), "include");
  } else {
    const toml::array& a = read_array(*include, c, "a file name or an array of file names");
    for (std::size_t i = 0; i < a.size(); ++i)
      names.emplace_back(read_text(a[i], c.element(i, a.size())), indexed("include", i));
  }
  for (const auto& [name, at] : names) {
    const fs::path file = loc.resolve(at, name);
    const std::string display = file.string();
    std::error_code ec;
    const std::string id = fs::weakly_canonical(file, ec).string();
    if (std::find(chain.begin(), chain.end(), id) != chain.end())
      loc.fail("include", at,
               "'" + name + "' includes itself (directly or through other includes)");
    if (chain.size() >= static_cast<std::size_t>(kMaxIncludeDepth))
      loc.fail("include", at,
               "includes are nested more than " + std::to_string(kMaxIncludeDepth) + " deep");
    if (const auto it = included.find(id); it != included.end())
      loc.fail("include", at,
               "'" + name + "' (" + display + ") is included twice: it is already included at " +
                   it->second + "; include each file once");
    included.emplace(id, place_text(loc, at));
    std::string why;
    const auto included_text = read_text_file(file, &why);
    if (!included_text)
      loc.fail("include", at, "cannot read '" + name + "' (" + display + "): " + why);
    chain.push_back(id);
    Sources included_sources;
    toml::table part = read_document(*included_text, display, included_sources, chain, included);
    chain.pop_back();
    part.erase("include");
    merge(doc, part, "", loc, Locator(included_sources, display));
    for (const auto& entry : included_sources) sources.insert(entry);  // keeps the first position
  }
  doc.erase("include");
  return doc;
}

/// Three [[rail]]-style tables, at `c` ("geometry.rail" in a study, "rail" in a rail file).
Geometry read_rails(const toml::node& n, const Cursor& c) {
  const toml::array& a = read_array(n, c, "an array of tables ([[rail]])");
  if (a.size() != 3) c.fail("expected exactly 3 rails, found " + std::to_string(a.size()));
  Geometry g;
  for (std::size_t i = 0; i < 3; ++i) {
    const Cursor rc{c.loc, c.ctx, indexed(c.key, i), indexed(c.at, i), ""};
    const toml::table* t = a[i].as_table();
    if (!t) wrong_type(a[i], rc, "a table ([[rail]])");
    auto need = [&](std::string_view name) -> const toml::node& {
      if (const toml::node* v = t->get(name)) return *v;
      missing(rc, name, "(every rail needs origin, direction, travel and attachment)");
    };
    Rail& rail = g.rails[i];
    rail.origin = read_vector<3>(need("origin"), rc.member("origin"), kAnyNumber);
    rail.direction = read_unit_vector(need("direction"), rc.member("direction"));
    std::tie(rail.travel_min, rail.travel_max) = read_interval(need("travel"), rc.member("travel"));
    g.attachments[i] = read_vector<3>(need("attachment"), rc.member("attachment"), kAnyNumber);
  }
  return g;
}

Geometry read_rail_document(const std::string& display, const std::string& text, const Cursor& c);

/// geometry.file: a TOML file holding exactly three [[rail]] tables. An error inside it names
/// the rail file and its line, and then the study's geometry.file key and line (a /proc file or
/// an empty file gave a message without them; issue 10, defect 8).
Geometry read_rail_file(const std::string& name, const Cursor& c) {
  const fs::path file = c.loc.resolve(c.at, name);
  const std::string display = file.string();
  if (const auto it = c.ctx->rail_files.find(display); it != c.ctx->rail_files.end())
    return it->second;
  std::string why;
  const auto text = read_text_file(file, &why);
  if (!text) c.fail("cannot read the rail file '" + name + "' (" + display + "): " + why);
  try {
    Geometry g = read_rail_document(display, *text, c);
    c.ctx->rail_files.emplace(display, g);
    return g;
  } catch (const StudyError& e) {
    const std::string prefix =
        format_error(e.file(), e.line(), e.column(), e.key(), "");  // "FILE:L:C: key 'k': "
    const std::string what = std::string(e.what()).substr(prefix.size());
    throw StudyError(
        e.file(), e.line(), e.column(), e.key(),
        what + " (in the rail file named by geometry.file at " + place_text(c.loc, c.at) + ")");
  }
}

Geometry read_rail_document(const std::string& display, const std::string& text, const Cursor& c) {
  toml::table doc = parse_document(text, display);
  const Sources sources = sources_of(doc, display);
  const Locator loc(sources, display);
  for (const auto& [k, v] : doc)
    if (k.str() != "rail")
      loc.fail(
          k.str(), k.str(),
          "unknown key '" + std::string(k.str()) + "'; a rail file holds only [[rail]] tables");
  const toml::node* rails = doc.get("rail");
  const Cursor root{loc, c.ctx, "", "", ""};
  if (!rails) missing(root, "rail", "(a rail file holds three [[rail]] tables)");
  if (const auto* a = rails->as_array()) {
    const auto is_rail_key = [](const Field& f) { return parent_of(f.key) == "geometry.rail"; };
    for (std::size_t i = 0; i < a->size(); ++i) {
      const auto* t = (*a)[i].as_table();
      if (!t) continue;  // read_rails reports it
      for (const auto& [k, v] : *t) {
        if (find_field("geometry.rail." + std::string(k.str()))) continue;
        const std::string parent = indexed("rail", i);
        const std::string key = join(parent, k.str());
        const std::string hint = suggestion(parent, "geometry.rail", k.str(), "", is_rail_key);
        loc.fail(key, key, "unknown key '" + key + "'; did you mean '" + hint + "'?");
      }
    }
  }
  return read_rails(*rails, Cursor{loc, c.ctx, "rail", "rail", ""});
}

// ---------------------------------------------------------------------------------------------
// One run's scenario
// ---------------------------------------------------------------------------------------------

/// Checks that relate several keys, and reads files named by the study.
void finish(const toml::table& root, const Locator& loc, Context& ctx, Scenario& s) {
  // The horizon must cover the manoeuvre; blame whichever of the two keys the study set.
  if (s.solver.horizon < s.reference.duration) {
    const bool horizon_set = static_cast<bool>(root.at_path("solver.horizon"));
    const std::string what = "the horizon (" + num(s.solver.horizon) +
                             " s) must be >= reference.duration (" + num(s.reference.duration) +
                             " s)";
    if (horizon_set) loc.fail("solver.horizon", "solver.horizon", what);
    loc.fail("reference.duration", "reference.duration", what + "; set solver.horizon");
  }
  // The stored grid must fit in the run (issue 10: an interval of 9e15 s overflowed the grid
  // index and silently gave a 1 ms grid).
  if (s.output.interval > s.solver.horizon) {
    const std::string what = "the output interval (" + num(s.output.interval) +
                             " s) must be <= solver.horizon (" + num(s.solver.horizon) + " s)";
    if (root.at_path("output.interval")) loc.fail("output.interval", "output.interval", what);
    loc.fail("solver.horizon", "solver.horizon", what);
  }

  // J0 must be a rigid body's (MODEL.md §3; issue 13: a drawn J0 that breaks the triangle
  // inequality is an invalid run). Blame the element key of the largest diagonal entry if the
  // study sets it (for a diagonal J0, the moment that is too large), else the first element key
  // the study sets, else body.inertia; name every key that set J0.
  if (const std::string why = inertia_problem(s.body.inertia); !why.empty()) {
    std::string blamed, keys;
    int largest = 0;
    for (int i = 1; i < 3; ++i)
      if (s.body.inertia(i, i) > s.body.inertia(largest, largest)) largest = i;
    for (const InertiaElement& e : kInertiaElements)
      if (root.at_path(e.key)) {
        if (blamed.empty() || (e.row == largest && e.col == largest)) blamed = e.key;
        keys += (keys.empty() ? "" : ", ") + std::string(e.key);
      }
    if (blamed.empty()) loc.fail("body.inertia", "body.inertia", why);
    if (root.at_path("body.inertia")) keys = "body.inertia, " + keys;
    loc.fail(blamed, blamed, why + "; J0 set by " + keys);
  }

  // Roll-pitch-yaw is singular at pitch = +-90 deg (MODEL.md §1). The quintic's pitch is
  // monotone between start and goal, so checking both ends (and the perturbed start) suffices.
  auto guard = [&](double pitch, const char* key, const char* what) {
    if (std::abs(pitch) < s.pitch_guard) return;
    char deg[32];
    std::snprintf(deg, sizeof deg, "%.1f", pitch * 180.0 / 3.14159265358979323846);
    char limit[32];
    std::snprintf(limit, sizeof limit, "%.0f", s.pitch_guard * 180.0 / 3.14159265358979323846);
    loc.fail(key, key,
             std::string(what) + " pitch " + num(pitch) + " rad (" + deg +
                 " deg) is at or beyond "
                 "the pitch guard |pitch| < " +
                 limit +
                 " deg: roll-pitch-yaw angles are singular at "
                 "+-90 deg pitch (MODEL.md §1)");
  };
  guard(s.reference.start[4], "reference.start", "the start");
  guard(s.reference.goal[4], "reference.goal", "the goal");
  guard(s.reference.start[4] + s.initial.pose_offset[4], "initial.pose_offset",
        "the initial (start + pose_offset)");

  // Angles in degrees (issue 10: a roll of 45 "ran ok" with a min tension of -791,487 N). A
  // roll beyond +-pi is refused: no attitude of a body hung from three wires rolls past a half
  // turn. A yaw beyond +-pi is only warned about: a real turn can pass 180 deg.
  auto angles = [&](double roll, double yaw, const char* key, const char* what) {
    auto deg_to_rad = [](double deg) {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%.6g", deg * kPi / 180.0);
      return std::string(buf);
    };
    if (std::abs(roll) > kPi)
      loc.fail(key, key,
               std::string(what) + " roll " + num(roll) +
                   " rad is beyond +-pi (180 deg): angles are in radians; were degrees meant? (" +
                   num(roll) + " deg is " + deg_to_rad(roll) + " rad)");
    if (std::abs(yaw) > kPi)
      ctx.warn(loc, key, key,
               std::string(what) + " yaw " + num(yaw) +
                   " rad is beyond +-pi (180 deg): fine for a turn past half a revolution, but "
                   "angles are in radians; were degrees meant? (" +
                   num(yaw) + " deg is " + deg_to_rad(yaw) + " rad)");
  };
  angles(s.reference.start[3], s.reference.start[5], "reference.start", "the start");
  angles(s.reference.goal[3], s.reference.goal[5], "reference.goal", "the goal");
  angles(s.reference.start[3] + s.initial.pose_offset[3],
         s.reference.start[5] + s.initial.pose_offset[5], "initial.pose_offset",
         "the initial (start + pose_offset)");

  // A body weight given in kg (issue 10: "80"): the gait and passive loads scale with W in N.
  auto weight_text = [](double kg) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.4g", kg * 9.81);
    return std::string(buf);
  };
  if ((s.loads.model == LoadModel::gait || s.loads.model == LoadModel::passive) &&
      s.loads.body_weight < 100.0)
    ctx.warn(loc, "loads.body_weight", "loads.body_weight",
             "body weight " + num(s.loads.body_weight) +
                 " N is below 100 N: the weight is in newtons; was a mass in kg meant? (" +
                 num(s.loads.body_weight) + " kg weighs " + weight_text(s.loads.body_weight) +
                 " N)");

  // The stored series must fit in memory (issue 10: horizon = 2147483647 ended in
  // std::bad_alloc). Samples on the output grid x values per sample x 8 bytes; the widths are
  // the channels' (results.hpp; p_hat at its largest layout, 18; the elastic plant adds 6
  // channels of 3, and `energy` with plant.servos_held).
  {
    static constexpr std::array<int, 13> kWidth{1, 6, 6, 6, 6, 18, 9, 3, 3, 3, 6, 6, 1};
    static_assert(kWidth.size() == kChannelNames.size());
    int width = s.plant.kind == PlantKind::elastic ? 18 + (s.plant.servos_held ? 1 : 0) : 0;
    for (std::size_t i = 0; i < kWidth.size(); ++i)
      if (i == 0 || (s.output.channels >> i) & 1u) width += kWidth[i];
    const double samples = std::floor(s.solver.horizon / s.output.interval + 1e-9) + 1.0;
    const double bytes = samples * width * 8.0;
    if (bytes > kMaxSeriesBytes) {
      char buf[160];
      std::snprintf(buf, sizeof buf,
                    "the stored series would take %.3g GiB (%.4g samples every %s s x %d values x "
                    "8 bytes), more than the limit of %.3g GiB per run",
                    bytes / kGiB, samples, num(s.output.interval).c_str(), width,
                    kMaxSeriesBytes / kGiB);
      loc.fail("solver.horizon", "solver.horizon",
               std::string(buf) +
                   "; shorten solver.horizon, raise output.interval or store fewer "
                   "output.channels");
    }
  }

  // The computation delay and the measurement noise are the sampled controller's (docs/model.md,
  // "The sampled controller on the rig"): a continuous controller has no samples.
  if (s.controller.realisation != SwitchRealisation::sampled) {
    const std::string why =
        " is the sampled controller's: it needs controller.sgn = \"sampled\" (found \"" +
        std::string(enum_name(s.controller.realisation)) + "\")";
    if (s.controller.computation_delay != ComputationDelay::none)
      loc.fail("controller.computation_delay", "controller.computation_delay",
               "a computation delay" + why);
    for (const char* key : {"controller.noise_pose", "controller.noise_twist"}) {
      const Vec6& sd = std::string_view(key) == "controller.noise_pose" ? s.controller.noise_pose
                                                                        : s.controller.noise_twist;
      if ((sd.array() != 0.0).any()) loc.fail(key, key, "measurement noise" + why);
    }
    if (s.controller.noise_seed != 0)  // the defaults are accepted (`key = default` is no key)
      loc.fail("controller.noise_seed", "controller.noise_seed", "the noise seed" + why);
  }

  // The sampled controller's switching function (issue 12): sat(s_k / phi) at the samples is
  // the sampled boundary layer; with the exact sgn (filippov) it contradicts controller.sgn.
  // With sgn = "boundary_layer" it says what that realisation does anyway (sat(s / phi)), so a
  // study that sweeps controller.sgn over boundary_layer and sampled can set it once.
  if (s.controller.sample_switching == SampleSwitching::boundary_layer &&
      s.controller.realisation == SwitchRealisation::filippov)
    loc.fail("controller.sample_switching", "controller.sample_switching",
             "sample_switching = \"boundary_layer\" (sat(s_k / phi) at the controller samples) "
             "contradicts controller.sgn = \"filippov\" (the exact sgn); use sgn = \"sampled\" "
             "for a sampled boundary layer or sgn = \"boundary_layer\" for a continuous one");

  if (s.loads.model == LoadModel::table) {
    if (s.loads.table_file.empty())
      loc.fail(
          "loads.table", "loads",
          "missing required key 'loads.table': model 'table' needs a CSV file of load samples");
    auto it = ctx.load_tables.find(s.loads.table_file);
    if (it == ctx.load_tables.end()) {
      try {
        it = ctx.load_tables.emplace(s.loads.table_file, read_load_table(s.loads.table_file)).first;
      } catch (const std::exception& e) {
        loc.fail("loads.table", "loads.table",
                 std::string("cannot use the load table: ") + e.what());
      }
    }
    s.loads.table = it->second;
  }
}

/// The one function that turns a study table into a Scenario; every key is validated here.
Scenario build_scenario(const toml::table& root, const Locator& loc, Context& ctx) {
  check_keys(root, "", loc);
  Scenario s = paper_scenario();
  for (const Field& f : schema()) {
    const Cursor c{loc, &ctx, std::string(f.key), std::string(f.key), ""};
    const toml::node* n = root.at_path(f.key).node();
    if (!n) {
      if (f.need == Need::optional) continue;
      const std::string parent = parent_of(f.key);
      const toml::node* table = parent.empty() ? &root : root.at_path(parent).node();
      // An absent table keeps its defaults, also when a sweep creates it to set one key.
      if (f.need == Need::required && (!table || loc.created_by_sweep(parent))) continue;
      loc.fail(f.key, table ? parent : "", "missing required key '" + std::string(f.key) + "'");
    }
    if (f.shape == Shape::table && !n->is_table()) wrong_type(*n, c, "a table");
    if (f.apply) f.apply(*n, c, s);
  }
  finish(root, loc, ctx, s);
  return s;
}

// ---------------------------------------------------------------------------------------------
// Sweeps
// ---------------------------------------------------------------------------------------------

/// One swept key's value in one point of an axis.
struct Setting {
  std::string key;
  const toml::node* value;
  std::string at;  ///< path of the value in the study (its source)
};

struct Axis {
  std::string name;  ///< "sweep[0]"
  std::vector<std::string> keys;
  std::vector<std::vector<Setting>> points;  ///< points[j][k]: value of keys[k] at point j
};

struct Sweeps {
  std::vector<Axis> axes;
  std::vector<std::unique_ptr<toml::node>> generated;  ///< values made from `range`
};

/// A sweep key must be a schema key that holds a value, not swept twice.
void check_sweep_key(const std::string& key, const Cursor& c, const std::vector<Axis>& axes,
                     const std::vector<std::string>& zipped) {
  const Field* f = key.find('[') == std::string::npos ? find_field(key) : nullptr;
  // A key with an index ("geometry.rail[0].origin") exists in a study but names one element
  // of an array of tables: say that it cannot be swept rather than that it is not a key.
  if (const Field* g = find_field(schema_name(key)); !f && g && key.find('[') != std::string::npos)
    c.fail(
        "'" + shown(key) + "' cannot be swept: it is '" + std::string(g->key) +
        "' in one table of an array of tables, which a sweep does not set" +
        (covers("geometry.rail", g->key) ? "; sweep geometry.file over rail files instead" : ""));
  if (!f) {
    const std::string hint = suggestion("", "", key, "", is_sweepable);
    c.fail("'" + shown(key) + "' is not a study key; did you mean '" + hint + "'?");
  }
  if (!is_sweepable(*f))
    c.fail("'" + key +
           "' cannot be swept: a sweep sets a key holding a value (number, string, "
           "boolean or array) outside [study], include, [[geometry.rail]] and [[sweep]]");
  for (const Axis& a : axes)
    for (const std::string& k : a.keys)
      if (covers(k, key) || covers(key, k))
        c.fail("'" + key + "' is already swept by " + a.name + (k == key ? "" : " ('" + k + "')"));
  for (const std::string& k : zipped)
    if (covers(k, key) || covers(key, k))
      c.fail(k == key ? "'" + key + "' is listed twice" : "'" + key + "' overlaps '" + k + "'");
}

Sweeps read_sweeps(const toml::table& root, const Locator& loc) {
  Sweeps out;
  const toml::node* node = root.get("sweep");
  if (!node) return out;
  const Cursor top{loc, nullptr, "sweep", "sweep", ""};
  const toml::array& entries = read_array(*node, top, "an array of tables ([[sweep]])");
  for (std::size_t i = 0; i < entries.size(); ++i) {
    Axis axis;
    axis.name = indexed("sweep", i);
    const Cursor c{loc, nullptr, axis.name, axis.name, ""};
    const toml::table* e = entries[i].as_table();
    if (!e) wrong_type(entries[i], c, "a table ([[sweep]])");

    const toml::node* key = e->get("key");
    const toml::node* keys = e->get("keys");
    if (key && keys)
      c.member("keys").fail("give either 'key' (one key) or 'keys' (a zipped axis), not both");
    if (!key && !keys) missing(c, "key", "(or 'keys' for a zipped axis)");
    if (key) {
      const Cursor kc = c.member("key");
      axis.keys.push_back(read_text(*key, kc));
      check_sweep_key(axis.keys.back(), kc, out.axes, {});
    } else {
      const Cursor kc = c.member("keys");
      const toml::array& a = read_array(*keys, kc, "an array of keys");
      if (a.empty()) kc.fail("is empty: a zipped axis needs at least one key");
      for (std::size_t k = 0; k < a.size(); ++k) {
        const Cursor ec = kc.element(k, a.size());
        std::string name = read_text(a[k], ec);
        check_sweep_key(name, ec, out.axes, axis.keys);
        axis.keys.push_back(std::move(name));
      }
    }

    const toml::node* values = e->get("values");
    const toml::node* range = e->get("range");
    if (values && range) c.member("range").fail("give either 'values' or 'range', not both");
    if (!values && !range) missing(c, "values", "(or 'range = [start, stop, count]')");
    if (values) {
      const Cursor vc = c.member("values");
      const toml::array& a = read_array(*values, vc, "an array of values");
      if (a.empty()) vc.fail("is empty: a sweep axis needs at least one value");
      if (a.size() > kMaxRuns)
        vc.fail("has " + std::to_string(a.size()) + " values: more than the limit of " +
                std::to_string(kMaxRuns) + " runs");
      for (std::size_t j = 0; j < a.size(); ++j) {
        const std::string at = indexed(vc.at, j);
        if (!keys) {
          axis.points.push_back({{axis.keys[0], &a[j], at}});
          continue;
        }
        const Cursor tc = vc.element(j, a.size());
        const toml::array* tuple = a[j].as_array();
        if (!tuple) wrong_type(a[j], tc, "a tuple (an array with one value per key)");
        if (tuple->size() != axis.keys.size())
          tc.fail("the tuple has " + plural(tuple->size(), "value", "values") + "; expected " +
                  std::to_string(axis.keys.size()) + " (one per key)");
        std::vector<Setting> point;
        for (std::size_t k = 0; k < tuple->size(); ++k)
          point.push_back({axis.keys[k], &(*tuple)[k], indexed(at, k)});
        axis.points.push_back(std::move(point));
      }
    } else {
      const Cursor rc = c.member("range");
      if (keys) rc.fail("a range sweeps one key; give a zipped axis as 'values' tuples");
      const toml::array& a = read_array(*range, rc, "an array [start, stop, count]");
      if (a.size() != 3)
        rc.fail("expected [start, stop, count], found " + plural(a.size(), "value", "values"));
      const double start = read_real(a[0], rc.element(0, 3));
      const double stop = read_real(a[1], rc.element(1, 3));
      const long long count = read_integer(a[2], rc.element(2, 3));
      if (count < 1)
        rc.element(2, 3).fail("the count must be >= 1, found " + std::to_string(count));
      if (static_cast<unsigned long long>(count) > kMaxRuns)
        rc.element(2, 3).fail("the count must be <= " + std::to_string(kMaxRuns));
      // Integer endpoints give integer values where the steps allow (for integer keys).
      const bool integral =
          a[0].is_integer() && a[1].is_integer() &&
          (count == 1 || (a[1].as_integer()->get() - a[0].as_integer()->get()) % (count - 1) == 0);
      for (long long j = 0; j < count; ++j) {
        const double v = count == 1       ? start
                         : j == count - 1 ? stop
                                          : start + (stop - start) * static_cast<double>(j) /
                                                        static_cast<double>(count - 1);
        if (integral)
          out.generated.push_back(std::make_unique<toml::value<int64_t>>(std::llround(v)));
        else
          out.generated.push_back(std::make_unique<toml::value<double>>(v));
        axis.points.push_back({{axis.keys[0], out.generated.back().get(), rc.at}});
      }
    }
    out.axes.push_back(std::move(axis));
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Monte Carlo: [monte_carlo] and [[sample]] (docs/monte-carlo.md)
// ---------------------------------------------------------------------------------------------

struct Samples {
  MonteCarloSpec spec;
  std::vector<std::string> at;  ///< the source path of each [[sample]] table ("sample[2]")
};

/// A sampled key: a sweepable key holding one real number (a scalar axes6/group3 value sets
/// every axis), neither swept nor sampled twice.
void check_sample_key(const std::string& key, const Cursor& c, const Sweeps& sweeps,
                      const MonteCarloSpec& spec) {
  const Field* f = key.find('[') == std::string::npos ? find_field(key) : nullptr;
  if (!f) {
    const std::string hint = suggestion("", "", key, "", is_sweepable);
    c.fail("'" + shown(key) + "' is not a study key; did you mean '" + hint + "'?");
  }
  if (!is_sweepable(*f))
    c.fail("'" + key + "' cannot be sampled: only a key a [[sweep]] could set can be sampled");
  if (f->shape == Shape::integer)
    c.fail("'" + key + "' holds an integer; a [[sample]] draws real numbers");
  if (f->shape == Shape::inertia)
    c.fail("'" + key +
           "' is a matrix; a [[sample]] draws one real number per run: sample its entries "
           "body.inertia_xx, _yy, _zz, _xy, _xz, _yz");
  if (f->shape != Shape::real && f->shape != Shape::axes6 && f->shape != Shape::group3)
    c.fail("'" + key + "' does not hold a number; a [[sample]] draws one real number per run");
  for (const Axis& a : sweeps.axes)
    for (const std::string& k : a.keys)
      if (covers(k, key) || covers(key, k))
        c.fail("'" + key + "' is swept by " + a.name +
               "; a key is either swept or sampled, not both");
  for (const auto& k : spec.keys)
    if (covers(k.key, key) || covers(key, k.key))
      c.fail(k.key == key ? "'" + key + "' is sampled twice"
                          : "'" + key + "' overlaps the sampled key '" + k.key + "'");
}

Samples read_monte_carlo(const toml::table& root, const Locator& loc, const Sweeps& sweeps) {
  Samples out;
  const toml::node* mc = root.get("monte_carlo");
  const toml::node* node = root.get("sample");
  if (!mc && !node) return out;
  const Cursor top{loc, nullptr, "monte_carlo", "monte_carlo", ""};
  if (!node) top.fail("has no [[sample]] tables: give at least one distribution to sample");
  if (!mc)
    loc.fail("monte_carlo", "sample",
             "[[sample]] tables need a [monte_carlo] table with 'samples' and 'seed'");
  const toml::table* t = mc->as_table();
  if (!t) wrong_type(*mc, top, "a table ([monte_carlo])");
  MonteCarloSpec& spec = out.spec;
  spec.enabled = true;
  const toml::node* n = t->get("samples");
  if (!n) missing(top, "samples", "(the number of samples N, >= 1)");
  const long long samples = read_integer(*n, top.member("samples"));
  if (samples < 1 || static_cast<unsigned long long>(samples) > kMaxRuns)
    top.member("samples").fail("must be in [1, " + std::to_string(kMaxRuns) + "], found " +
                               std::to_string(samples));
  spec.samples = static_cast<std::uint32_t>(samples);
  n = t->get("seed");
  if (!n) missing(top, "seed", "(the study seed, an integer >= 0: the draws are keyed on it)");
  const long long seed = read_integer(*n, top.member("seed"));
  if (seed < 0) top.member("seed").fail("must be >= 0, found " + std::to_string(seed));
  spec.seed = static_cast<std::uint64_t>(seed);
  if ((n = t->get("latin_hypercube")))
    spec.latin_hypercube = read_flag(*n, top.member("latin_hypercube"));
  if ((n = t->get("confidence"))) {
    const Cursor cc = top.member("confidence");
    spec.confidence = read_real(*n, cc);
    if (!(spec.confidence > 0.0 && spec.confidence < 1.0))
      cc.fail("must be in (0, 1), found " + num(spec.confidence));
  }

  const Cursor stop{loc, nullptr, "sample", "sample", ""};
  const toml::array& entries = read_array(*node, stop, "an array of tables ([[sample]])");
  for (std::size_t i = 0; i < entries.size(); ++i) {
    const std::string name = indexed("sample", i);
    const Cursor c{loc, nullptr, name, name, ""};
    const toml::table* e = entries[i].as_table();
    if (!e) wrong_type(entries[i], c, "a table ([[sample]])");
    const toml::node* key = e->get("key");
    if (!key) missing(c, "key", "(the study key to sample, e.g. \"body.mass\")");
    sampling::SampledKey sk;
    sk.key = read_text(*key, c.member("key"));
    check_sample_key(sk.key, c.member("key"), sweeps, spec);
    const toml::node* dist = e->get("distribution");
    if (!dist) missing(c, "distribution", "(uniform, normal, lognormal or truncated_normal)");
    const std::string dname = read_text(*dist, c.member("distribution"));
    sampling::Distribution& d = sk.distribution;
    if (!sampling::distribution_from_name(dname, d.kind))
      c.member("distribution")
          .fail("unknown distribution '" + dname +
                "'; one of: uniform, normal, lognormal, truncated_normal");
    // The parameters each distribution takes; any other is refused.
    using K = sampling::DistributionKind;
    const bool normal_like = d.kind != K::uniform;
    const bool bounded = d.kind == K::uniform || d.kind == K::truncated_normal;
    const std::pair<const char*, bool> params[] = {
        {"mean", normal_like}, {"sd", normal_like}, {"low", bounded}, {"high", bounded}};
    for (const auto& [p, takes] : params) {
      const toml::node* v = e->get(p);
      if (!takes && v)
        c.member(p).fail(
            "is not a parameter of a " + dname + " distribution (it takes " +
            (normal_like ? (bounded ? "mean, sd, low, high" : "mean, sd") : "low, high") + ")");
      if (takes && !v) {
        if (d.kind == K::truncated_normal && (std::string(p) == "low" || std::string(p) == "high"))
          continue;  // an unbounded side: -inf or +inf
        missing(c, p,
                std::string("(") + dname + " takes " +
                    (normal_like ? (bounded ? "mean, sd, low, high" : "mean, sd of ln X")
                                 : "low, high") +
                    ")");
      }
    }
    auto real_of = [&](const char* p, double fallback) {
      const toml::node* v = e->get(p);
      if (!v) return fallback;
      const Cursor pc = c.member(p);
      if (const auto* f = v->as_floating_point();
          f && std::isinf(f->get()) && bounded && d.kind == K::truncated_normal)
        return f->get();  // low = -inf, high = inf: one-sided truncation
      return read_real(*v, pc);
    };
    d.mean = real_of("mean", 0.0);
    d.sd = real_of("sd", 1.0);
    d.low = real_of("low", d.kind == K::truncated_normal ? -kInf : 0.0);
    d.high = real_of("high", d.kind == K::truncated_normal ? kInf : 1.0);
    if (const std::string why = sampling::check(d); !why.empty()) c.fail(why);
    spec.keys.push_back(std::move(sk));
    out.at.push_back(name);
  }
  if (spec.keys.empty()) stop.fail("is empty: give at least one [[sample]] table");
  return out;
}

/// Writes `value` at the dotted `key` of `t`, creating tables; returns the tables created.
std::vector<std::string> write_at(toml::table& t, const std::string& key, const toml::node& value,
                                  const Locator& loc, const std::string& at) {
  std::vector<std::string> created;
  toml::table* table = &t;
  std::string path;
  std::string_view rest = key;
  for (auto dot = rest.find('.'); dot != std::string_view::npos; dot = rest.find('.')) {
    const std::string segment(rest.substr(0, dot));
    rest.remove_prefix(dot + 1);
    path = join(path, segment);
    toml::node* n = table->get(segment);
    if (!n) {
      n = &table->insert(segment, toml::table{}).first->second;
      created.push_back(path);
    }
    if (!n->is_table())
      loc.fail(key, at,
               "cannot sweep '" + key + "': '" + path + "' is " + std::string(type_name(*n)) +
                   " in the study, not a table");
    table = n->as_table();
  }
  table->insert_or_assign(std::string(rest), value);
  return created;
}

std::string run_id(std::size_t index) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "run-%05zu", index);
  return buf;
}

// ---------------------------------------------------------------------------------------------
// The embedded default study (MODEL.md §9): the paper's scenario, both controllers.
// ---------------------------------------------------------------------------------------------

constexpr const char* kDefaultStudy =
    R"toml(# The paper's scenario (MODEL.md §9), both controllers: the embedded default study.
# Units are SI: m, rad, s, kg, N, N m. Same content as studies/paper.toml, except that the
# rail layout is the built-in default (no [geometry] table: data/paper_rails.toml's layout).

[study]
name = "paper"
description = "Paper scenario (MODEL.md §9): adaptive vs robust-adaptive under the paper's loads"

[body]
mass = 10.0                          # kg
inertia = [0.225, 0.225, 0.45]       # J0 diagonal, kg m^2

[reference]
start = [0.5, 1.0, 1.0, 0.0, 0.0, 0.0]   # q1 = (x, y, z, roll, pitch, yaw): m, rad
goal = [5.0, 6.0, 1.0, 0.1, 0.3, 0.7]    # q2
duration = 8.0                           # T_f, s

[loads]
model = "paper"              # f_d = (250, 25, 1050 + 350 sin(pi t)) N, tau_d = (250, 25, 0) N m
body_weight = 1000.0         # W, N
cadence = 1.0                # steps per second (gait, passive)
level = 1.0                  # gait-force level, [0, 1]
foot_lever = [0.0, 0.3, 1.0] # m, walking frame (anterior, lateral, down)
# table = "loads.csv"        # model = "table" only: CSV t,fx,fy,fz,tx,ty,tz (s, N, N m)

[controller]
kind = "adaptive"            # adaptive | robust (swept below)
layout = "paper18"           # paper18 | minimal13
sgn = "filippov"             # filippov | boundary_layer | sampled
lambda = 10.0                # Lambda, 1/s (all six axes)
kd = { position = 2000.0, attitude = 50.0 }    # K_D: N s/m, N m s/rad
eta = { position = 5.0, attitude = 1.0 }       # eta: N, N m
boundary_layer = 0.01        # phi: m/s, rad/s (boundary_layer only)
sample_rate = 1000.0         # f_c, Hz (sampled only)
gain_smoothing = 1e-3        # eps of sqrt(y^2 + eps^2) >= |y| in k_i
sliding_stabilisation = 20.0 # alpha, 1/s
robust_groups = ["mass", "force", "torque"]    # held robust; inertia adapted
# projection = true          # p_hat onto the physical box; unset: on for sgn = "sampled" only

[controller.adaptation_rate] # Gamma^-1 per group
mass = 1e3
force = 1e5
torque = 2e3
inertia = 10.0

[controller.initial_estimate]
mass = 8.0                   # kg, every mass entry
force = [25.0, 0.0, 1050.0]  # N
torque = [25.0, 0.0, 0.0]    # N m
inertia_fraction = 0.5       # J0 estimate = 0.5 * true J0

[controller.robust_bounds]
source = "explicit"          # explicit | envelope
nominal = { mass = 8.0, force = [25.0, 0.0, 1050.0], torque = [25.0, 0.0, 0.0] }    # kg, N, N m
bound = { mass = 3.0, force = [225.0, 25.0, 350.0], torque = [225.0, 25.0, 25.0] }  # kg, N, N m

[solver]
method = "bdf"               # bdf | adams
rtol = 1e-6
atol = 1e-9
horizon = 10.0               # s
max_steps = 500000
max_step = 0.0               # s, 0 = no limit
sliding = true
sliding_tolerance = 1e-8     # m/s, rad/s
max_events_at_instant = 20
chattering_window = 0.05     # s
chattering_events = 200

[output]
interval = 0.01              # s, a multiple of the 1 ms metric grid

[initial]
pose_offset = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # q(0) - q_d(0): m, rad
twist = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]         # nu(0) = (v, omega): m/s, rad/s

[[sweep]]
key = "controller.kind"
values = ["adaptive", "robust"]
)toml";

}  // namespace

// ---------------------------------------------------------------------------------------------
// Public interface
// ---------------------------------------------------------------------------------------------

int Study::line_of(const std::string& key) const {
  std::string k = key;
  while (!k.empty()) {
    if (const auto it = key_lines.find(k); it != key_lines.end()) return it->second;
    k = parent_of(k);
  }
  return 0;
}

const char* default_study_text() { return kDefaultStudy; }

std::string toml_float_text(double v) { return float_text(v); }

std::string nearest_key(std::string_view key, const std::vector<std::string>& candidates) {
  constexpr std::size_t kMaxCompared = 256;  // an absurdly long key is compared by its start
  const std::string_view k = key.substr(0, kMaxCompared);
  std::string best;
  std::size_t best_distance = std::numeric_limits<std::size_t>::max();
  for (const std::string& c : candidates) {
    const std::size_t d = edit_distance(k, c);
    if (d < best_distance) best_distance = d, best = c;
  }
  return best;
}

std::string read_study_text(const std::string& path) {
  std::string why;
  const auto text = read_text_file(path, &why);
  if (!text) throw StudyError(path, 0, 0, "", "cannot read the study file: " + why);
  return *text;
}

Study load_study(const std::string& path) { return load_study_text(read_study_text(path), path); }

Study load_study_text(const std::string& text, const std::string& path) {
  Study study;
  study.path = path;
  study.text = text;

  Sources sources;
  std::vector<std::string> chain;
  if (path != kEmbeddedPath) {
    std::error_code ec;
    chain.push_back(fs::weakly_canonical(path, ec).string());
  }
  std::map<std::string, std::string> included;
  const toml::table root = read_document(text, path, sources, chain, included);
  const Locator loc(sources, path);
  check_keys(root, "", loc);
  const Sweeps sweeps = read_sweeps(root, loc);  // points into `root`, which stays intact
  const Samples samples = read_monte_carlo(root, loc, sweeps);
  toml::table base = root;
  base.erase("sweep");
  base.erase("sample");
  base.erase("monte_carlo");

  for (const auto& [key, region] : sources)
    if (!key.empty() && region.path && *region.path == path) {
      const int line = static_cast<int>(region.begin.line);
      study.key_lines.emplace(key, line);
      const std::string name = schema_name(key);  // "geometry.rail": its first table
      if (const auto [it, added] = study.key_lines.emplace(name, line); !added)
        it->second = std::min(it->second, line);
    }

  Context ctx;
  study.base = build_scenario(base, loc, ctx);
  study.name = study.base.name;

  std::size_t count = 1;
  for (const Axis& axis : sweeps.axes) {
    for (const std::string& key : axis.keys) {
      study.swept_keys.push_back(key);
      study.key_lines.emplace(key, study.line_of(axis.name));
    }
    if (axis.points.size() > kMaxRuns / count)
      loc.fail(axis.name, axis.name,
               "the sweep has more than " + std::to_string(kMaxRuns) +
                   " runs (the Cartesian product of its axes)");
    count *= axis.points.size();
  }
  const std::size_t points = count;
  study.monte_carlo = samples.spec;
  study.monte_carlo.points = static_cast<int>(points);
  if (samples.spec.enabled) {
    for (std::size_t k = 0; k < samples.spec.keys.size(); ++k) {
      study.swept_keys.push_back(samples.spec.keys[k].key);  // a /summary column each
      study.key_lines.emplace(samples.spec.keys[k].key, study.line_of(samples.at[k]));
    }
    if (samples.spec.samples > kMaxRuns / count)
      loc.fail(
          "monte_carlo.samples", "monte_carlo.samples",
          "the study has more than " + std::to_string(kMaxRuns) + " runs (sweep points x samples)");
    count *= samples.spec.samples;
  }
  const std::size_t per_point = samples.spec.enabled ? samples.spec.samples : 1;
  const sampling::Sampler sampler =
      samples.spec.enabled ? sampling::Sampler(samples.spec.seed, samples.spec.samples,
                                               samples.spec.latin_hypercube, samples.spec.keys)
                           : sampling::Sampler();

  // A sweep stores a coarse grid (50 Hz) and the compact channel set unless the study says
  // otherwise (set in the file, an include, or by an axis).
  if (count > 1) {
    if (!base.contains("output")) base.insert("output", toml::table{});
    toml::table& out = *base["output"].as_table();
    if (!out.contains("interval")) out.insert("interval", 0.02);
    if (!out.contains("channels")) {
      toml::array names;
      for (std::size_t i = 0; i < kChannelNames.size(); ++i)
        if (kSweepChannels & (1u << i)) names.push_back(kChannelNames[i]);
      out.insert("channels", names);
    }
  }

  study.runs.reserve(count);
  for (std::size_t r = 0; r < count; ++r) {
    RunSpec run;
    run.index = static_cast<int>(r);
    run.id = run_id(r);
    // Monte Carlo: the samples of one sweep point are contiguous (run = point x N + j).
    run.point = static_cast<int>(r / per_point);
    toml::table table = base;  // copy: toml++ drops source regions, `sources` keeps them
    Locator run_loc(sources, path);
    // Cartesian index: the first axis varies slowest.
    std::vector<std::size_t> point(sweeps.axes.size());
    for (std::size_t a = sweeps.axes.size(), rest = r / per_point; a-- > 0;) {
      point[a] = rest % sweeps.axes[a].points.size();
      rest /= sweeps.axes[a].points.size();
    }
    for (std::size_t a = 0; a < sweeps.axes.size(); ++a) {
      const Axis& axis = sweeps.axes[a];
      const std::string note = "swept by " + axis.name + ": value " +
                               ordinal(point[a], axis.points.size()) + ", " + run.id;
      for (const Setting& set : axis.points[point[a]]) {
        const Locator::Place where = loc.at(set.at);
        const toml::source_region region = where.region ? *where.region : toml::source_region{};
        for (const std::string& created : write_at(table, set.key, *set.value, loc, set.at))
          run_loc.inject({created, region, note, true});
        run_loc.inject({set.key, region, note});
        run.swept.emplace_back(set.key, value_text(*set.value));
      }
    }
    if (samples.spec.enabled) {
      // The sweep point's table plus this sample's draws, checked like any value of the file.
      // A draw the loader refuses makes an invalid run with the loader's reason (never a redraw).
      run.sample = static_cast<int>(r % per_point);
      toml::table point_table = table;
      Locator point_loc = run_loc;
      for (std::size_t k = 0; k < samples.spec.keys.size(); ++k) {
        const std::string& key = samples.spec.keys[k].key;
        const double v = sampler.draw(static_cast<std::uint32_t>(run.sample), k);
        run.draws.push_back(v);
        run.swept.emplace_back(key, toml_float_text(v));
        const toml::value<double> node(v);  // copied into the table
        const std::string note =
            "drawn by " + samples.at[k] + ": sample " + std::to_string(run.sample) + ", " + run.id;
        const Locator::Place where = loc.at(samples.at[k]);
        const toml::source_region region = where.region ? *where.region : toml::source_region{};
        for (const std::string& created : write_at(table, key, node, loc, samples.at[k]))
          run_loc.inject({created, region, note, true});
        run_loc.inject({key, region, note});
      }
      try {
        run.scenario = build_scenario(table, run_loc, ctx);
      } catch (const StudyError& e) {
        run.invalid = e.what();
        run.scenario = build_scenario(point_table, point_loc, ctx);
      }
      // The measurement noise of sample j: the same at every sweep point (common random
      // numbers), independent between samples (docs/model.md).
      run.scenario.controller.noise_stream = run.sample;
    } else {
      run.scenario = sweeps.axes.empty() ? study.base : build_scenario(table, run_loc, ctx);
    }
    run.scenario.name = count == 1 ? study.name : study.name + "/" + run.id;
    study.runs.push_back(std::move(run));
  }
  study.warnings = std::move(ctx.warnings);
  return study;
}

// ---------------------------------------------------------------------------------------------
// The field table, public (fields.hpp)
// ---------------------------------------------------------------------------------------------

namespace {

std::string_view shape_text(Shape shape) {
  switch (shape) {
    case Shape::table:
      return "table";
    case Shape::tables:
      return "array of tables";
    case Shape::real:
      return "number";
    case Shape::integer:
      return "integer";
    case Shape::flag:
      return "boolean";
    case Shape::text:
      return "string";
    case Shape::texts:
      return "array of strings";
    case Shape::vector:
      return "array of numbers";
    case Shape::axes6:
      return "number, [6] or { position, attitude }";
    case Shape::group3:
      return "number or [3]";
    case Shape::inertia:
      return "[3] or 3x3";
    case Shape::any:
      return "array";
  }
  return "";
}

FieldInfo info_of(const Field& f, const Scenario& defaults) {
  FieldInfo i;
  i.key = std::string(f.key);
  i.type = std::string(shape_text(f.shape));
  if (f.shape == Shape::vector && f.value) {
    const ParameterRecord r = f.value(defaults);
    i.type = "[" + std::to_string(r.reals.size()) + " numbers]";
  }
  if (!f.type.empty()) i.type = std::string(f.type);
  i.unit = std::string(f.unit);
  i.range = f.range;
  if (f.value) {
    const ParameterRecord r = f.value(defaults);
    // A gain equal on every axis it covers reads as the scalar a study would write.
    const bool scalar_form =
        f.shape == Shape::real || f.shape == Shape::axes6 || f.shape == Shape::group3;
    const bool uniform =
        r.kind == ParameterRecord::Kind::reals && !r.reals.empty() &&
        std::all_of(r.reals.begin(), r.reals.end(), [&](double x) { return x == r.reals[0]; });
    i.default_value = scalar_form && uniform ? float_text(r.reals[0]) : toml_text(r);
  }
  if (!f.value) i.default_value = f.default_text;
  i.sweepable = is_sweepable(f);
  i.required = f.need != Need::optional;
  i.gain = f.gain;
  i.description = std::string(f.doc);
  return i;
}

const Field& field_or_throw(std::string_view key) {
  const Field* f = find_field(key);
  if (!f) throw std::invalid_argument("'" + std::string(key) + "' is not a study key");
  return *f;
}

// The tuning file's keys (`wiresim tune`, docs/tuning.md), declared with the study keys' Field
// builder: the tuner (src/tuner.cpp, load_tune_text) reads them and refuses any other key with
// file, key and line (tune_table_keys); `wiresim keys tune` lists them. Defaults are TuneSpec's
// and TuneObjective's (tuner.hpp). A tuning file is no study: none of them can be swept.
const std::vector<Field>& tune_schema() {
  static const std::vector<Field> fields = [] {
    const TuneSpec d;
    const TuneObjective o;
    auto key = [](std::string_view k, Shape sh, Need n = Need::optional) {
      return Field{k, sh, nullptr, n, false};
    };
    std::vector<Field> f;
    f.push_back(key("tune", Shape::table, Need::always).says("the tuning file's one table"));
    f.push_back(key("tune.name", Shape::text, Need::required)
                    .admits("not empty")
                    .says("the tuning's name (default outputs NAME_gains.toml, NAME_tune.h5)"));
    f.push_back(key("tune.description", Shape::text).says("free text"));
    f.push_back(key("tune.study", Shape::text, Need::required)
                    .admits("a study file (relative to the tuning file)")
                    .says("the training study: one residual block per run"));
    f.push_back(key("tune.validation", Shape::text, Need::required)
                    .admits("a study file (relative to the tuning file)")
                    .says("held-out scenarios, evaluated before and after only"));
    f.push_back(key("tune.rtol", Shape::real)
                    .admits("in (0, 1e-2]")
                    .defaults(float_text(d.rtol))
                    .says("integrator rtol while tuning (atol = rtol * 1e-3)"));
    f.push_back(key("tune.relative_step", Shape::real)
                    .admits("in (0, 1)")
                    .defaults(float_text(d.relative_step))
                    .says("Ceres' central-difference relative step"));
    f.push_back(key("tune.check_step", Shape::real)
                    .admits("in (0, 1)")
                    .defaults(float_text(d.check_step))
                    .says("the second step of the gradient comparison"));
    f.push_back(key("tune.max_iterations", Shape::integer)
                    .admits("integer in [0, 10000]")
                    .defaults(std::to_string(d.max_iterations))
                    .says("Ceres iterations"));
    f.push_back(key("tune.function_tolerance", Shape::real)
                    .admits("> 0")
                    .defaults(float_text(d.function_tolerance))
                    .says("Ceres: stop when |dF| / F < this"));
    f.push_back(key("tune.gradient_tolerance", Shape::real)
                    .admits("> 0")
                    .defaults(float_text(d.gradient_tolerance))
                    .says("Ceres: stop when max |projected gradient| < this"));
    f.push_back(key("tune.parameter_tolerance", Shape::real)
                    .admits("> 0")
                    .defaults(float_text(d.parameter_tolerance))
                    .says("Ceres: stop when |dx| < this (|x| + this)"));
    f.push_back(
        key("tune.gradient", Shape::text)
            .admits("one of: central, sensitivities")
            .defaults(d.gradient == TuneGradient::central ? "\"central\"" : "\"sensitivities\"")
            .says("central differences, or exact (CVODES forward sensitivities)"));
    f.push_back(key("tune.sensitivity_error_control", Shape::flag)
                    .admits("true or false")
                    .defaults(d.sensitivity_error_control ? "true" : "false")
                    .says("the sensitivities in CVODES' local error test"));
    f.push_back(key("tune.sampled_validation", Shape::text)
                    .admits("a study file (relative to the tuning file)")
                    .says("a second held-out study (e.g. sampled), reported apart"));
    f.push_back(key("tune.initial_trust_region_radius", Shape::real)
                    .admits("> 0")
                    .defaults(float_text(d.initial_trust_region_radius))
                    .says("Ceres' initial Levenberg-Marquardt radius"));
    f.push_back(key("tune.bounds_line_search", Shape::flag)
                    .admits("true or false")
                    .defaults(d.bounds_line_search ? "true" : "false")
                    .says("Ceres' projected line search on every step of a bounded problem"));
    f.push_back(key("tune.output", Shape::text)
                    .defaults("\"NAME_gains.toml\"")
                    .says("TOML fragment with the tuned gains (relative to the tuning file)"));
    f.push_back(key("tune.results", Shape::text)
                    .defaults("\"results/NAME_tune.h5\"")
                    .says("HDF5 report (relative to the tuning file)"));
    f.push_back(key("tune.objective", Shape::table).says("what the residuals measure"));
    f.push_back(key("tune.objective.kind", Shape::text)
                    .admits("one of: tracking, trajectory")
                    .defaults(o.kind == ObjectiveKind::tracking ? "\"tracking\"" : "\"trajectory\"")
                    .says("errors against q_d, or against a stored reference trajectory"));
    f.push_back(key("tune.objective.position_weight", Shape::real)
                    .in("1/m")
                    .admits(">= 0")
                    .defaults(float_text(o.position_weight))
                    .says("w_x"));
    f.push_back(key("tune.objective.attitude_weight", Shape::real)
                    .in("1/rad")
                    .admits(">= 0")
                    .defaults(float_text(o.attitude_weight))
                    .says("w_theta"));
    f.push_back(key("tune.objective.sample_interval", Shape::real)
                    .in("s")
                    .admits("> 0, a multiple of every run's output.interval")
                    .defaults(float_text(o.sample_interval))
                    .says("the residuals' time grid"));
    f.push_back(key("tune.objective.tension_max", Shape::real)
                    .in("N")
                    .admits("> tension_min (inf: none)")
                    .defaults(float_text(o.tension_max))
                    .says("tension above this is penalised"));
    f.push_back(key("tune.objective.tension_min", Shape::real)
                    .in("N")
                    .admits("< tension_max (-inf: none)")
                    .defaults(float_text(o.tension_min))
                    .says("tension below this is penalised"));
    f.push_back(key("tune.objective.tension_weight", Shape::real)
                    .in("1/N")
                    .admits(">= 0")
                    .defaults(float_text(o.tension_weight))
                    .says("w_t, on the tension bounds' excess"));
    f.push_back(key("tune.objective.effort_weight", Shape::real)
                    .in("1/N")
                    .admits(">= 0")
                    .defaults(float_text(o.effort_weight))
                    .says("w_u, on the norm of the three wire tensions"));
    f.push_back(key("tune.objective.failure_penalty", Shape::real)
                    .admits("> 0")
                    .defaults(float_text(o.failure_penalty))
                    .says("a failed run's residual norm"));
    f.push_back(key("tune.objective.stability_weight", Shape::real)
                    .in("s")
                    .admits(">= 0 (0: off)")
                    .defaults(float_text(o.stability_weight))
                    .says("penalty on max Re(eig) at t = 0 above -stability_margin"));
    f.push_back(key("tune.objective.stability_margin", Shape::real)
                    .in("1/s")
                    .admits(">= 0")
                    .defaults(float_text(o.stability_margin))
                    .says("the stability penalty's margin"));
    f.push_back(key("tune.variable", Shape::tables, Need::required)
                    .says("the decision variables, one [[tune.variable]] each"));
    f.push_back(key("tune.variable.key", Shape::text, Need::required)
                    .admits("a tunable gain (wiresim keys: the controller's gains)")
                    .says("the gain tuned"));
    f.push_back(key("tune.variable.lower", Shape::real, Need::required)
                    .admits("finite; > 0 with log")
                    .says("lower bound of the gain"));
    f.push_back(key("tune.variable.upper", Shape::real, Need::required)
                    .admits("finite, > lower")
                    .says("upper bound of the gain"));
    f.push_back(key("tune.variable.log", Shape::flag)
                    .admits("true or false")
                    .defaults("false")
                    .says("optimise log(gain)"));
    f.push_back(key("tune.variable.start", Shape::real)
                    .admits("in [lower, upper]")
                    .says("the starting gain (default: the training study's value)"));
    f.push_back(key("tune.variable.reference", Shape::real)
                    .says("the gain of the reference trajectory (objective kind trajectory)"));
    return f;
  }();
  return fields;
}

}  // namespace

std::vector<FieldInfo> tune_fields(std::string_view prefix) {
  const Scenario defaults = paper_scenario();
  std::vector<FieldInfo> out;
  for (const Field& f : tune_schema())
    if (prefix.empty() || covers(prefix, f.key)) out.push_back(info_of(f, defaults));
  return out;
}

std::vector<std::string> tune_table_keys(std::string_view table) {
  std::vector<std::string> out;
  for (const Field& f : tune_schema())
    if (parent_of(f.key) == table) out.emplace_back(leaf_of(f.key));
  return out;
}

std::vector<FieldInfo> study_fields(std::string_view prefix) {
  const Scenario defaults = paper_scenario();
  std::vector<FieldInfo> out;
  for (const Field& f : schema())
    if (prefix.empty() || covers(prefix, f.key)) out.push_back(info_of(f, defaults));
  return out;
}

FieldInfo study_field(std::string_view key) {
  return info_of(field_or_throw(key), paper_scenario());
}

std::vector<double> field_values(const Scenario& scenario, std::string_view key) {
  const Field& f = field_or_throw(key);
  if (f.value) {
    const ParameterRecord r = f.value(scenario);
    switch (r.kind) {
      case ParameterRecord::Kind::real:
      case ParameterRecord::Kind::reals:
        return r.reals;
      case ParameterRecord::Kind::int32:
      case ParameterRecord::Kind::int64:
        return {static_cast<double>(r.integer)};
      default:
        break;
    }
  }
  throw std::invalid_argument("'" + std::string(key) + "' holds no numbers");
}

void set_field(Scenario& scenario, std::string_view key, double value) {
  const Field& f = field_or_throw(key);
  const Sources none;
  const Locator loc(none, "<scenario>");
  Context ctx;
  const std::string k(key);
  if (!f.apply) {  // an axis part (controller.kd.position) is read by its parent
    const Field* parent = find_field(parent_of(key));
    if (!parent || parent->shape != Shape::axes6 || f.shape != Shape::real)
      throw std::invalid_argument("'" + k + "' holds no single number");
    toml::table t;
    t.insert(std::string(leaf_of(key)), value);
    const std::string p(parent->key);
    parent->apply(t, Cursor{loc, &ctx, p, p, ""}, scenario);
    return;
  }
  const Cursor c{loc, &ctx, k, k, ""};
  switch (f.shape) {
    case Shape::real:
    case Shape::axes6:
    case Shape::group3:
      f.apply(toml::value<double>(value), c, scenario);
      return;
    case Shape::integer:
      if (value != std::floor(value) || !(std::abs(value) < 9e15))
        throw std::invalid_argument("'" + k + "' holds an integer, not " + num(value));
      f.apply(toml::value<int64_t>(static_cast<int64_t>(value)), c, scenario);
      return;
    default:
      throw std::invalid_argument("'" + k + "' holds no single number");
  }
}

ParameterVector::ParameterVector(std::vector<std::string> keys) : keys_(std::move(keys)) {
  const Scenario probe = paper_scenario();
  for (const std::string& k : keys_) (void)field_values(probe, k);  // throws for a bad key
}

std::vector<double> ParameterVector::get(const Scenario& scenario) const {
  std::vector<double> out;
  for (const std::string& k : keys_) {
    const std::vector<double> v = field_values(scenario, k);
    for (double x : v)
      if (x != v[0]) throw std::invalid_argument("'" + k + "' differs between the axes it covers");
    out.push_back(v.at(0));
  }
  return out;
}

void ParameterVector::set(Scenario& scenario, const std::vector<double>& values) const {
  if (values.size() != keys_.size())
    throw std::invalid_argument("a parameter vector of " + std::to_string(keys_.size()) +
                                " keys was given " + std::to_string(values.size()) + " values");
  for (std::size_t i = 0; i < keys_.size(); ++i) set_field(scenario, keys_[i], values[i]);
}

std::vector<ParameterRecord> parameter_records(const RunSpec& run) {
  std::vector<ParameterRecord> out;
  for (const Field& f : schema()) {
    if (f.record_name.empty() || !f.value) continue;
    ParameterRecord r = f.value(run.scenario);
    r.group = f.record_group;
    r.name = f.record_name;
    out.push_back(std::move(r));
  }
  derived_records(run, out);
  return out;
}

}  // namespace wiresim
