// The §11 rig's start for the elastic-plant tests: the controller's first commands at rest on
// the reference (s = 0, so the controller's wrench is Y p0 with its initial estimates).
#pragma once

#include <numbers>

#include "wiresim/elastic.hpp"
#include "wiresim/geometry.hpp"
#include "wiresim/regressor.hpp"
#include "wiresim/rotation.hpp"

namespace wiresim::test {

inline ReferenceSpec rig_reference() {
  ReferenceSpec r;
  r.start << 0.5, 1, 1, 0, 0, 0;
  r.goal << 5, 6, 1, 0.1, 0.3, 0.7;
  r.duration = 8.0;
  return r;
}

/// MODEL.md §11: estimates mass 8 kg per axis, J0 at 50 %, f_d and tau_d at their t = 0 value.
inline ParamVec rig_initial_estimates() {
  Body est;
  est.mass = 8.0;
  est.inertia = 0.5 * Body{}.inertia;
  Wrench w;
  w.force = Vec3(33.45, 37.16, 450.0);
  w.torque = Vec3(5.0, 5.0, 0.0);
  return parameter_vector(ParameterLayout::paper18, est, w);
}

struct RigStart {
  Geometry geometry = rig_geometry();
  Body body;
  ElasticParams params;
  Vec6 wrench;  ///< the controller's first wrench
  Vec9 u;
  std::array<WireCommand, 3> commands;
  ElasticState y0;  ///< at rest on q1, lambda(0) = lambda*(0), L(0) = L*(0)
};

inline RigStart rig_start(const ElasticParams& params = ElasticParams{}) {
  RigStart s;
  s.params = params;
  const ReferenceSpec ref = rig_reference();
  const Vec3 x = ref.start.head<3>();
  const Mat3 rot = rotation_matrix(ref.start.tail<3>());
  const Vec6 zero = Vec6::Zero();
  s.wrench =
      regressor(ParameterLayout::paper18, rot, Vec3::Zero(), zero, zero) * rig_initial_estimates();
  const WireFrame frame = wire_frame(s.geometry, x, rot);
  s.u = wire_tension_vectors(distribution_matrix(frame), s.wrench);
  s.commands = actuator_commands(s.geometry, frame, s.u, params);
  s.y0.setZero();
  s.y0.segment<3>(elastic_index::position) = x;
  s.y0.segment<3>(elastic_index::attitude) = ref.start.tail<3>();
  for (int i = 0; i < 3; ++i) {
    s.y0(elastic_index::trolley + i) = s.commands[i].trolley;
    const Vec3 a =
        s.geometry.rails[i].origin + s.commands[i].trolley * s.geometry.rails[i].direction;
    const double ell = (a - frame.attachment[i]).norm();
    s.y0(elastic_index::length + i) =
        winch_length_command(ell, params.ea(i), s.commands[i].tension);
  }
  return s;
}

}  // namespace wiresim::test
