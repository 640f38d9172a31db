#include "wiresim/rotation.hpp"

#include <cmath>

namespace wiresim {

Mat3 skew(const Vec3& a) {
  Mat3 s;
  s << 0.0, -a.z(), a.y(),  //
      a.z(), 0.0, -a.x(),   //
      -a.y(), a.x(), 0.0;
  return s;
}

EulerTrig::EulerTrig(const Vec3& theta)
    : cf(std::cos(theta.x())),
      sf(std::sin(theta.x())),
      ct(std::cos(theta.y())),
      st(std::sin(theta.y())),
      cp(std::cos(theta.z())),
      sp(std::sin(theta.z())) {}

Mat3 rotation_matrix(const EulerTrig& tr) {
  const double cf = tr.cf, sf = tr.sf, ct = tr.ct, st = tr.st, cp = tr.cp, sp = tr.sp;
  Mat3 r;
  r << cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf,  //
      sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf,   //
      -st, ct * sf, ct * cf;
  return r;
}

Mat3 euler_rate_matrix(const EulerTrig& tr) {
  const double ct = tr.ct, st = tr.st, cp = tr.cp, sp = tr.sp;
  Mat3 e;
  e << cp * ct, -sp, 0.0,  //
      sp * ct, cp, 0.0,    //
      -st, 0.0, 1.0;
  return e;
}

Mat3 euler_rate_matrix_derivative(const EulerTrig& tr, const Vec3& theta_dot) {
  const double ct = tr.ct, st = tr.st, cp = tr.cp, sp = tr.sp;
  const double dt = theta_dot.y(), dp = theta_dot.z();
  Mat3 e;
  e << -sp * dp * ct - cp * st * dt, -cp * dp, 0.0,  //
      cp * dp * ct - sp * st * dt, -sp * dp, 0.0,    //
      -ct * dt, 0.0, 0.0;
  return e;
}

Vec3 euler_rates(const EulerTrig& tr, const Vec3& omega) {
  const double ct = tr.ct, st = tr.st, cp = tr.cp, sp = tr.sp;
  const double a = cp * omega.x() + sp * omega.y();
  const double b = -sp * omega.x() + cp * omega.y();
  const double phi_dot = a / ct;
  return {phi_dot, b, omega.z() + st * phi_dot};
}

// The theta forms: the same arithmetic on the same sines and cosines (EulerTrig), so the same
// bits as before EulerTrig existed.
Mat3 rotation_matrix(const Vec3& theta) { return rotation_matrix(EulerTrig(theta)); }

Mat3 euler_rate_matrix(const Vec3& theta) { return euler_rate_matrix(EulerTrig(theta)); }

Mat3 euler_rate_matrix_derivative(const Vec3& theta, const Vec3& theta_dot) {
  return euler_rate_matrix_derivative(EulerTrig(theta), theta_dot);
}

// Solve E theta_dot = omega. Rows 1-2 give the psi-rotated (c_th theta_dot_phi, theta_dot_th);
// row 3 then gives theta_dot_psi.
Vec3 euler_rates(const Vec3& theta, const Vec3& omega) {
  return euler_rates(EulerTrig(theta), omega);
}

}  // namespace wiresim
