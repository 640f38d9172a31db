#include "wiresim/trajectory.hpp"

#include <algorithm>

namespace wiresim {

namespace {
// s(tau) of the quintic, the same arithmetic for reference_at and reference_pose_at
double quintic(double tau, double tau2, double tau3) {
  return tau3 * (10.0 - 15.0 * tau + 6.0 * tau2);
}
}  // namespace

Vec6 reference_pose_at(const ReferenceSpec& spec, double t) {
  const double tau = std::clamp(t / spec.duration, 0.0, 1.0);
  const double tau2 = tau * tau, tau3 = tau2 * tau;
  return spec.start + quintic(tau, tau2, tau3) * (spec.goal - spec.start);
}

ReferencePoint reference_at(const ReferenceSpec& spec, double t) {
  const double tf = spec.duration;
  const double tau = std::clamp(t / tf, 0.0, 1.0);
  const double tau2 = tau * tau, tau3 = tau2 * tau;
  const double s = quintic(tau, tau2, tau3);
  const double ds = 30.0 * tau2 * (1.0 - 2.0 * tau + tau2) / tf;
  const double dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * tau2) / (tf * tf);
  const Vec6 delta = spec.goal - spec.start;
  ReferencePoint p;
  p.q = spec.start + s * delta;
  if (t > 0.0 && t < tf) {
    p.q_dot = ds * delta;
    p.q_ddot = dds * delta;
  }
  return p;
}

}  // namespace wiresim
