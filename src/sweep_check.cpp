// Sweeps that change nothing (sweep_check.hpp).
#include "wiresim/sweep_check.hpp"

#include <algorithm>
#include <set>

#include "wiresim/enum_names.hpp"

namespace wiresim {

namespace {

bool is_key_or_under(const std::string& key, const std::string& table) {
  return key == table || (key.size() > table.size() && key.compare(0, table.size(), table) == 0 &&
                          key[table.size()] == '.');
}

std::string quoted(std::string_view name) {
  std::string q(1, '"');
  q.append(name);
  q += '"';
  return q;
}

}  // namespace

bool key_affects(const std::string& key, const Scenario& s, std::string& why) {
  const LoadModel model = s.loads.model;
  const bool walking = model == LoadModel::gait || model == LoadModel::passive;
  if (is_key_or_under(key, "loads.body_weight")) {
    // MODEL.md §8: W scales the gait and passive loads and is the material load's weight.
    if (walking || model == LoadModel::material) return true;
    why = "loads.model = " + quoted(enum_name(model)) +
          " does not use it (only gait, passive and material do)";
    return false;
  }
  if (is_key_or_under(key, "loads.cadence") || is_key_or_under(key, "loads.level") ||
      is_key_or_under(key, "loads.foot_lever")) {
    if (walking) return true;
    why =
        "loads.model = " + quoted(enum_name(model)) + " does not use it (only gait and passive do)";
    return false;
  }
  if (is_key_or_under(key, "controller.boundary_layer")) {
    // phi enters only sat(s / phi) of the robust term (closed_loop.hpp, switching_values).
    // and sat(s_k / phi) at the samples of a sampled one with sample_switching = boundary_layer.
    const bool layer = s.controller.realisation == SwitchRealisation::boundary_layer ||
                       (s.controller.realisation == SwitchRealisation::sampled &&
                        s.controller.sample_switching == SampleSwitching::boundary_layer);
    if (s.controller.kind == ControllerKind::robust && layer) return true;
    why = s.controller.kind != ControllerKind::robust
              ? "controller.kind = " + quoted(enum_name(s.controller.kind)) +
                    " has no switching term (phi is used only by robust with sgn = "
                    "\"boundary_layer\", or sgn = \"sampled\" with sample_switching = "
                    "\"boundary_layer\")"
              : "controller.sgn = " + quoted(enum_name(s.controller.realisation)) +
                    (s.controller.realisation == SwitchRealisation::sampled
                         ? " with sample_switching = \"sgn\""
                         : "") +
                    " does not use it (only sgn = \"boundary_layer\" or sample_switching = "
                    "\"boundary_layer\" does)";
    return false;
  }
  if (is_key_or_under(key, "controller.sample_switching")) {
    // Read only at the samples of the robust law (closed_loop.hpp, sample).
    if (s.controller.kind == ControllerKind::robust &&
        s.controller.realisation == SwitchRealisation::sampled)
      return true;
    why = s.controller.kind != ControllerKind::robust
              ? "controller.kind = " + quoted(enum_name(s.controller.kind)) +
                    " has no switching term (sample_switching is used only by robust with "
                    "sgn = \"sampled\")"
              : "controller.sgn = " + quoted(enum_name(s.controller.realisation)) +
                    " does not use it (only sgn = \"sampled\" does)";
    return false;
  }
  if (is_key_or_under(key, "controller.sample_rate")) {
    if (s.controller.realisation == SwitchRealisation::sampled) return true;
    why = "controller.sgn = " + quoted(enum_name(s.controller.realisation)) +
          " does not use it (only sgn = \"sampled\" does)";
    return false;
  }
  return true;
}

std::vector<std::string> ineffective_sweep_warnings(const Study& study) {
  // Every swept key, then every drawn key of a Monte Carlo study, in the order they appear.
  std::vector<std::string> keys = study.swept_keys;
  for (const RunSpec& r : study.runs)
    for (const auto& kv : r.swept)
      if (std::find(keys.begin(), keys.end(), kv.first) == keys.end()) keys.push_back(kv.first);
  std::vector<std::string> out;
  for (const std::string& key : keys) {
    const bool drawn =
        std::find(study.swept_keys.begin(), study.swept_keys.end(), key) == study.swept_keys.end();
    int inert = 0, total = 0;
    std::set<std::string> reasons;
    for (const RunSpec& r : study.runs) {
      const bool has = std::any_of(r.swept.begin(), r.swept.end(),
                                   [&](const auto& kv) { return kv.first == key; });
      if (!has) continue;
      ++total;
      std::string why;
      if (!key_affects(key, r.scenario, why)) {
        ++inert;
        reasons.insert(why);
      }
    }
    if (inert == 0) continue;
    std::string text;
    const int line = study.line_of(key);
    text += study.path + (line > 0 ? ":" + std::to_string(line) : std::string()) + ": ";
    text += std::string(drawn ? "the draws of '" : "the sweep of '") + key + "' change" +
            (drawn ? "" : "s") + " nothing";
    if (inert < total)
      text += " in " + std::to_string(inert) + " of " + std::to_string(total) + " runs";
    text += ": ";
    bool first = true;
    for (const std::string& why : reasons) {
      text += (first ? "" : "; ") + why;
      first = false;
    }
    text += "; every value is run, but the rows of runs that differ only in it will be identical";
    out.push_back(text);
  }
  return out;
}

}  // namespace wiresim
