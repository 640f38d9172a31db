// Rigid-body dynamics of the suspended body, MODEL.md §3 (paper eqs. 1-2, 7-10, corrected):
//   M(theta) nu_dot + C(theta, omega) nu + G = w,
//   M = diag(m I, J), C = diag(0, S(omega) J), G = [-m g - f_d; -tau_d], J = R J0 R^T.
#pragma once

#include "wiresim/types.hpp"

namespace wiresim {

/// Mass and body-frame inertia J0 about the centre of mass.
struct Body {
  double mass = 10.0;                                    ///< m, kg
  Mat3 inertia = Vec3(0.225, 0.225, 0.45).asDiagonal();  ///< J0, kg m^2
};

/// External load on the body at one instant (world frame).
struct Wrench {
  Vec3 force = Vec3::Zero();   ///< f_d, N
  Vec3 torque = Vec3::Zero();  ///< tau_d, N m
};

/// World-frame inertia J = R J0 R^T (eq. 30).
Mat3 world_inertia(const Body& body, const Mat3& rotation);

Mat6 mass_matrix(const Body& body, const Mat3& rotation);
Mat6 coriolis_matrix(const Body& body, const Mat3& rotation, const Vec3& omega);
Vec6 gravity_load_vector(const Body& body, const Wrench& load);

/// nu_dot = M^{-1} (w - C nu - G) for the body under wrench w = [sum T_i; sum r_i x T_i].
/// nu = (v, omega).
Vec6 body_acceleration(const Body& body, const Mat3& rotation, const Vec6& nu, const Wrench& load,
                       const Vec6& wire_wrench);

/// Wire wrench that produces acceleration nu_dot: M nu_dot + C nu + G (inverse dynamics).
Vec6 inverse_dynamics(const Body& body, const Mat3& rotation, const Vec6& nu, const Vec6& nu_dot,
                      const Wrench& load);

}  // namespace wiresim
