// Study files (TOML): a base scenario plus sweep axes, parsed and validated into run specs.
// Every error names the file, the key and the line (StudyError).
#pragma once

#include <map>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "wiresim/sampling.hpp"
#include "wiresim/scenario.hpp"

namespace wiresim {

/// A problem in a study file: "FILE:LINE:COL: key 'a.b': what is wrong".
class StudyError : public std::runtime_error {
 public:
  StudyError(std::string file, int line, int column, std::string key, const std::string& what);
  const std::string& file() const { return file_; }
  int line() const { return line_; }
  int column() const { return column_; }
  const std::string& key() const { return key_; }

 private:
  std::string file_;
  int line_;
  int column_;
  std::string key_;
};

/// One run of a study: its stable id, the values of the swept keys, the resolved scenario.
struct RunSpec {
  std::string id;  ///< "run-00042": Cartesian index
  int index = 0;
  /// (dotted key, value as text): the swept keys, then the drawn keys of a Monte Carlo study
  /// (shortest round-trip text of the drawn double).
  std::vector<std::pair<std::string, std::string>> swept;
  Scenario scenario;
  int point = 0;    ///< the sweep point (Cartesian index of the axes)
  int sample = -1;  ///< Monte Carlo: the sample index j (the same body at every point); -1 none
  std::vector<double> draws{};  ///< Monte Carlo: one value per sampled key, in [[sample]] order
  /// Monte Carlo: why the drawn scenario is invalid (the loader's message), "" if it is valid.
  /// Such a run is recorded with status invalid and this reason, never redrawn; its scenario
  /// is the sweep point's, without the draws.
  std::string invalid{};
};

/// The [monte_carlo] table and the [[sample]] tables of a study (docs/monte-carlo.md).
struct MonteCarloSpec {
  bool enabled = false;
  std::uint64_t seed = 0;
  std::uint32_t samples = 0;
  bool latin_hypercube = false;
  double confidence = 0.95;  ///< of the Wilson and Clopper-Pearson intervals
  std::vector<sampling::SampledKey> keys;
  int points = 1;  ///< sweep points; runs = points x samples, run index = point * samples + j
};

struct Study {
  std::string path;  ///< as given
  std::string text;  ///< the study file's text, verbatim (provenance)
  std::string name;
  Scenario base;
  std::vector<std::string> swept_keys;  ///< dotted keys of every sweep axis, in order
  std::vector<RunSpec> runs;            ///< Cartesian product of the axes (1 run if none)
  MonteCarloSpec monte_carlo;           ///< enabled: every sweep point x N samples
  /// Source line of every key and table that was set, by dotted key ("geometry", "body.mass").
  std::map<std::string, int> key_lines;
  /// Inputs that parse but look wrong ("FILE:LINE:COL: key 'k': ..."), each once: a yaw beyond
  /// +-pi, a body weight below 100 N under gait or passive loads (docs/study-format.md).
  std::vector<std::string> warnings;
  /// Line of a dotted key or, failing that, of its nearest enclosing table; 0 if unknown.
  int line_of(const std::string& key) const;
};

/// Parses and validates a study file. Throws StudyError.
Study load_study(const std::string& path);

/// Same, from text; `path` is used in messages and to resolve relative file names.
Study load_study_text(const std::string& text, const std::string& path);

/// The shortest text that reads back to `v`, spelled as a TOML float ("400.0", "1e-06"): how
/// the loader prints numbers and how the tuner writes its gains fragment.
std::string toml_float_text(double v);

/// The candidate nearest to `key` by edit distance (optimal string alignment), for "did you
/// mean" messages; the work is capped for very long keys. "" if there are no candidates.
std::string nearest_key(std::string_view key, const std::vector<std::string>& candidates);

/// The text of a study (or tuning) file; throws StudyError(path) if it cannot be read.
std::string read_study_text(const std::string& path);

/// The embedded default study (the paper's scenario, both controllers).
const char* default_study_text();

}  // namespace wiresim
