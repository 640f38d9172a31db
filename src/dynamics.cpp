#include "wiresim/dynamics.hpp"

#include <Eigen/Cholesky>

#include "wiresim/rotation.hpp"

namespace wiresim {

Mat3 world_inertia(const Body& body, const Mat3& rotation) {
  return rotation * body.inertia * rotation.transpose();
}

Mat6 mass_matrix(const Body& body, const Mat3& rotation) {
  Mat6 m = Mat6::Zero();
  m.topLeftCorner<3, 3>() = body.mass * Mat3::Identity();
  m.bottomRightCorner<3, 3>() = world_inertia(body, rotation);
  return m;
}

Mat6 coriolis_matrix(const Body& body, const Mat3& rotation, const Vec3& omega) {
  Mat6 c = Mat6::Zero();
  c.bottomRightCorner<3, 3>() = skew(omega) * world_inertia(body, rotation);
  return c;
}

Vec6 gravity_load_vector(const Body& body, const Wrench& load) {
  Vec6 g;
  g << -body.mass * kGravity - load.force, -load.torque;
  return g;
}

Vec6 body_acceleration(const Body& body, const Mat3& rotation, const Vec6& nu, const Wrench& load,
                       const Vec6& wire_wrench) {
  const Mat3 j = world_inertia(body, rotation);
  const Vec3 omega = nu.tail<3>();
  Vec6 acc;
  acc.head<3>() = (wire_wrench.head<3>() + load.force) / body.mass + kGravity;
  acc.tail<3>() = j.ldlt().solve(wire_wrench.tail<3>() + load.torque - omega.cross(j * omega));
  return acc;
}

Vec6 inverse_dynamics(const Body& body, const Mat3& rotation, const Vec6& nu, const Vec6& nu_dot,
                      const Wrench& load) {
  return mass_matrix(body, rotation) * nu_dot + coriolis_matrix(body, rotation, nu.tail<3>()) * nu +
         gravity_load_vector(body, load);
}

}  // namespace wiresim
