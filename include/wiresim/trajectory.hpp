// Rest-to-rest quintic reference in each of the six pose coordinates (MODEL.md §5).
#pragma once

#include "wiresim/types.hpp"

namespace wiresim {

struct ReferenceSpec {
  Vec6 start = Vec6::Zero();  ///< q1 = (x, theta): m, rad
  Vec6 goal = Vec6::Zero();   ///< q2
  double duration = 8.0;      ///< T_f, s; q is held at q2 afterwards
};

/// q_d and its first two time derivatives.
struct ReferencePoint {
  Vec6 q = Vec6::Zero();
  Vec6 q_dot = Vec6::Zero();
  Vec6 q_ddot = Vec6::Zero();
};

/// q_d(t) = q1 + (q2 - q1) s(t/T_f), s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, held at q2 after T_f
/// (and at q1 before 0).
ReferencePoint reference_at(const ReferenceSpec& spec, double t);
/// reference_at(spec, t).q alone, the same bits (the metric grid reads only the pose).
Vec6 reference_pose_at(const ReferenceSpec& spec, double t);

}  // namespace wiresim
