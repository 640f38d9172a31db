// Tunable gains as the parameters p of forward sensitivities (issue 12, docs/tuning.md): a
// tuning key (controller.lambda[.position|.attitude], controller.kd..., controller.eta...,
// controller.boundary_layer..., controller.adaptation_rate.{mass,force,torque,inertia})
// resolved to the entries of the ControlLaw (controller.hpp) it sets, so that the closed loop's
// right-hand side can be evaluated at perturbed gains without rebuilding the scenario.
#pragma once

#include <stdexcept>
#include <string>

#include "wiresim/controller.hpp"
#include "wiresim/regressor.hpp"

namespace wiresim {

struct GainParameter {
  /// `initial_length`: not a gain but an initial state, L_i(0) (the unstretched length of
  /// wire `wire` at t = 0, elastic plant; key initial.wire_length.1|2|3): s(0) = e_{L_i}.
  enum class Kind { lambda, kd, eta, phi, rate, initial_length };
  Kind kind = Kind::kd;
  int wire = 0;                                 ///< initial_length: the wire (0-based)
  unsigned axes = 0x3f;                         ///< lambda/kd/eta/phi: the axes set (bit i)
  ParameterGroup group = ParameterGroup::mass;  ///< rate: the group whose entries are set
  std::string key;
};

/// The gain a tuning key names; std::invalid_argument for any other key.
inline GainParameter gain_parameter(const std::string& key) {
  GainParameter g;
  g.key = key;
  const std::string init = "initial.wire_length.";
  if (key.rfind(init, 0) == 0) {
    const std::string w = key.substr(init.size());
    if (w != "1" && w != "2" && w != "3")
      throw std::invalid_argument("'" + key + "': the wire is 1, 2 or 3");
    g.kind = GainParameter::Kind::initial_length;
    g.wire = w[0] - '1';
    return g;
  }
  const std::string pre = "controller.";
  if (key.rfind(pre, 0) != 0) throw std::invalid_argument("'" + key + "' is not a tunable gain");
  std::string rest = key.substr(pre.size());
  const std::string rate = "adaptation_rate.";
  if (rest.rfind(rate, 0) == 0) {
    const std::string grp = rest.substr(rate.size());
    g.kind = GainParameter::Kind::rate;
    if (grp == "mass")
      g.group = ParameterGroup::mass;
    else if (grp == "force")
      g.group = ParameterGroup::force;
    else if (grp == "torque")
      g.group = ParameterGroup::torque;
    else if (grp == "inertia")
      g.group = ParameterGroup::inertia;
    else
      throw std::invalid_argument("'" + key + "' is not a tunable gain");
    return g;
  }
  std::string name = rest, axis;
  if (const auto dot = rest.find('.'); dot != std::string::npos) {
    name = rest.substr(0, dot);
    axis = rest.substr(dot + 1);
  }
  if (axis.empty())
    g.axes = 0x3f;
  else if (axis == "position")
    g.axes = 0x07;
  else if (axis == "attitude")
    g.axes = 0x38;
  else
    throw std::invalid_argument("'" + key + "' is not a tunable gain");
  if (name == "lambda")
    g.kind = GainParameter::Kind::lambda;
  else if (name == "kd")
    g.kind = GainParameter::Kind::kd;
  else if (name == "eta")
    g.kind = GainParameter::Kind::eta;
  else if (name == "boundary_layer")
    g.kind = GainParameter::Kind::phi;
  else
    throw std::invalid_argument("'" + key + "' is not a tunable gain");
  return g;
}

namespace detail {
inline Vec6* gain_vector(ControlLaw& law, GainParameter::Kind k) {
  switch (k) {
    case GainParameter::Kind::lambda:
      return &law.lambda;
    case GainParameter::Kind::kd:
      return &law.kd;
    case GainParameter::Kind::eta:
      return &law.eta;
    case GainParameter::Kind::phi:
      return &law.phi;
    case GainParameter::Kind::rate:
    case GainParameter::Kind::initial_length:
      return nullptr;
  }
  return nullptr;
}
}  // namespace detail

/// Sets every law entry the key names to v (no allocation: called inside right-hand sides).
/// An initial state (Kind::initial_length) sets nothing: f does not depend on it.
inline void set_gain(ControlLaw& law, const GainParameter& g, double v) {
  if (g.kind == GainParameter::Kind::initial_length) return;
  if (g.kind == GainParameter::Kind::rate) {
    for (int j = 0; j < law.n_params; ++j)
      if (parameter_group(law.layout, j) == g.group) law.rate(j) = v;
    return;
  }
  Vec6& vec = *detail::gain_vector(law, g.kind);
  for (int i = 0; i < 6; ++i)
    if (g.axes & (1u << i)) vec(i) = v;
}

/// The law's value of the key (its first entry); throws if the entries the key names differ
/// (a key that sets several entries is one parameter only if they are equal). An initial state
/// is not the law's: 0 here (the simulator reads it from the initial state).
inline double gain_value(const ControlLaw& law, const GainParameter& g) {
  if (g.kind == GainParameter::Kind::initial_length) return 0.0;
  double v = 0.0;
  bool first = true;
  auto take = [&](double x) {
    if (first) {
      v = x;
      first = false;
    } else if (x != v) {
      throw std::invalid_argument("the entries '" + g.key +
                                  "' sets differ: one sensitivity parameter needs equal entries");
    }
  };
  if (g.kind == GainParameter::Kind::rate) {
    for (int j = 0; j < law.n_params; ++j)
      if (parameter_group(law.layout, j) == g.group) take(law.rate(j));
  } else {
    ControlLaw& l = const_cast<ControlLaw&>(law);
    const Vec6& vec = *detail::gain_vector(l, g.kind);
    for (int i = 0; i < 6; ++i)
      if (g.axes & (1u << i)) take(vec(i));
  }
  if (first) throw std::invalid_argument("'" + g.key + "' sets no entry of this controller");
  return v;
}

}  // namespace wiresim
