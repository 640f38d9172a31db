// The study field table (issue 8): one description per study key, in src/study.cpp `schema()`.
// Each entry declares its dotted key, shape, unit, admissible range, whether it can be swept,
// how it is read into a Scenario (the loader), how it is read back (field_values, defaults),
// and where /parameters records it (parameter_records, for the HDF5 writer). The loader, the
// HDF5 parameter writer, the tuner's decision variables and `wiresim keys` all go through it.
// docs/architecture.md, "Studies, field table, executors", explains how to add a key.
//
// This header names no TOML or HDF5 type: the table's readers live in the io library.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "wiresim/scenario.hpp"
#include "wiresim/study.hpp"

namespace wiresim {

/// A study key as the field table describes it (what `wiresim keys` prints).
struct FieldInfo {
  std::string key;            ///< dotted, without array indices ("geometry.rail.origin")
  std::string type;           ///< "number", "integer", "boolean", "string", "[6 numbers]", ...
  std::string unit;           ///< SI unit; "" for a dimensionless value or a table
  std::string range;          ///< admissible values ("> 0", "in [0, 1]", "one of: a, b"); "" any
  std::string default_value;  ///< in the embedded default scenario, as TOML text; "" none
  bool sweepable = false;     ///< whether a [[sweep]] may set it
  bool required = false;      ///< required when its table is given
  bool gain = false;          ///< a controller gain the tuner may vary (tunable_keys())
  std::string description;
};

/// Every study key in table order; with a prefix, the keys equal to it or under it
/// ("controller" lists controller and controller.*).
std::vector<FieldInfo> study_fields(std::string_view prefix = "");

/// The field table's entry for `key`; throws std::invalid_argument for an unknown key.
FieldInfo study_field(std::string_view key);

/// The tuning file's keys (`wiresim tune`, docs/tuning.md: tune.*), declared with the same
/// Field builder as the study keys (src/study.cpp); with a prefix, the keys equal to it or under
/// it. None is sweepable; array entries ([[tune.variable]]) are listed without index.
std::vector<FieldInfo> tune_fields(std::string_view prefix = "");

/// The keys a table of the tuning file may hold, as the tuner checks them (src/tuner.cpp: any
/// other key is an error with file, key, line and the nearest valid key): the last segment of
/// every declared key directly under `table` ("" for the root, "tune", "tune.objective",
/// "tune.variable").
std::vector<std::string> tune_table_keys(std::string_view table);

/// The numeric values a key covers in a scenario (controller.kd.position: 3 values; body.mass:
/// 1). Throws std::invalid_argument for a key that holds no numbers.
std::vector<double> field_values(const Scenario& scenario, std::string_view key);

/// Sets a numeric key on a scenario exactly as the loader would read `key = value` (the same
/// type and range checks; an axis part such as kd.position sets its three entries). Throws
/// StudyError (file "<scenario>") for a value the loader refuses and std::invalid_argument for
/// a key that holds no single number. Checks relating several keys (horizon >= duration) are
/// the loader's and are not repeated here.
void set_field(Scenario& scenario, std::string_view key, double value);

/// Named numeric study keys as one vector (the tuner's decision variables; a sensitivity
/// solver's parameters): get and set on a Scenario through the field table.
class ParameterVector {
 public:
  ParameterVector() = default;
  /// Throws std::invalid_argument for a key that holds no numbers.
  explicit ParameterVector(std::vector<std::string> keys);
  std::size_t size() const { return keys_.size(); }
  const std::vector<std::string>& keys() const { return keys_; }
  /// One value per key; throws std::invalid_argument if a key's components differ
  /// (kd.position with x != y).
  std::vector<double> get(const Scenario& scenario) const;
  /// Sets every key (set_field); `values` has one entry per key.
  void set(Scenario& scenario, const std::vector<double>& values) const;

 private:
  std::vector<std::string> keys_;
};

/// One value of a run's /parameters group, as the results file records it.
struct ParameterRecord {
  enum class Kind { real, int32, int64, flag, text, texts, reals };
  std::string group;  ///< "controller/adaptation_rate"; "" is /parameters itself
  std::string name;   ///< attribute (or dataset) name
  Kind kind = Kind::real;
  bool dataset = false;             ///< a dataset (matrices of the geometry, the load table)
  std::vector<double> reals;        ///< real: 1 value; reals: row-major data of shape `dims`
  std::vector<std::uint64_t> dims;  ///< shape of `reals` (Kind::reals)
  long long integer = 0;            ///< int32, int64
  bool flag = false;
  std::string text;
  std::vector<std::string> texts;
};

/// Everything /parameters holds for a run: the recorded study keys (from the field table) and
/// the values derived from them (geometry matrices, the load table, the swept keys).
std::vector<ParameterRecord> parameter_records(const RunSpec& run);

}  // namespace wiresim
