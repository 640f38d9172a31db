// Attitude kinematics, MODEL.md §1: roll-pitch-yaw theta = (phi, vartheta, psi),
// R(theta) = Rz(psi) Ry(vartheta) Rx(phi) maps body to world, omega = E(theta) theta_dot.
#pragma once

#include "wiresim/types.hpp"

namespace wiresim {

/// cos and sin of the three angles, computed once for the functions below that take it (issue
/// 11: one evaluation of the closed loop needed them five to nine times); each function gives
/// the same bits from it as from theta.
struct EulerTrig {
  double cf = 1.0, sf = 0.0, ct = 1.0, st = 0.0, cp = 1.0, sp = 0.0;
  EulerTrig() = default;
  explicit EulerTrig(const Vec3& theta);
};

/// Cross-product matrix S(a): S(a) b = a x b (paper eq. 6).
Mat3 skew(const Vec3& a);

/// R(theta) = Rz(psi) Ry(vartheta) Rx(phi), body to world.
Mat3 rotation_matrix(const Vec3& theta);
Mat3 rotation_matrix(const EulerTrig& tr);

/// E(theta) with omega = E(theta) theta_dot (world-frame angular velocity).
/// E = [[c_psi c_th, -s_psi, 0], [s_psi c_th, c_psi, 0], [-s_th, 0, 1]]; det E = cos(vartheta).
Mat3 euler_rate_matrix(const Vec3& theta);
Mat3 euler_rate_matrix(const EulerTrig& tr);

/// dE/dt given theta and theta_dot.
Mat3 euler_rate_matrix_derivative(const Vec3& theta, const Vec3& theta_dot);
Mat3 euler_rate_matrix_derivative(const EulerTrig& tr, const Vec3& theta_dot);

/// theta_dot = E(theta)^{-1} omega, in closed form (valid for |vartheta| < 90 deg).
Vec3 euler_rates(const Vec3& theta, const Vec3& omega);
Vec3 euler_rates(const EulerTrig& tr, const Vec3& omega);

}  // namespace wiresim
