// Adaptive (Slotine-Li) and robust-adaptive control laws, MODEL.md §6 (paper §4, corrected).
//
//   v_r = v_d - Lx e_x,   w_r = E(th)(th_d' - Lth e_th),   s = nu - nu_r
//   adaptive: w = Y p_hat - K_D s,                       dp_hat/dt = -Gamma^{-1} Y^T s
//   robust:   w = Y_R p_bar_R + Y_E p_hat_E - K_D s - k o sgn(s),
//             k_i = sum_j |Y_R,ij| P_j + eta_i,           dp_hat_E/dt = -Gamma_E^{-1} Y_E^T s
#pragma once

#include <array>

#include "wiresim/loads.hpp"
#include "wiresim/regressor.hpp"
#include "wiresim/rotation.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/trajectory.hpp"
#include "wiresim/types.hpp"

namespace wiresim {

/// A controller resolved against its scenario: which entries are adapted, the nominal and
/// bound of each robust entry, the rates, the gains. Built once per run.
struct ControlLaw {
  ControllerKind kind = ControllerKind::adaptive;
  ParameterLayout layout = ParameterLayout::paper18;
  int n_params = 18;
  int n_adapted = 0;
  std::array<int, kMaxParameters> adapted{};  ///< entry indices of p_E, in layout order
  int n_robust = 0;
  std::array<int, kMaxParameters> robust{};  ///< entry indices of p_R
  ParamVec nominal;                          ///< p used for robust entries (p_bar_R); full length
  ParamVec bound;                            ///< P_j for robust entries, 0 elsewhere; full length
  ParamVec rate;                             ///< Gamma^{-1} diagonal; full length
  ParamVec initial;                          ///< p_hat(0); full length
  ParamVec lower;                            ///< projection box (sampled realisation), full length
  ParamVec upper;
  Vec6 lambda, kd, eta, phi;
  double smoothing = 0.0;
};

/// Resolves the scenario's controller. For ControllerKind::adaptive every entry is adapted.
/// Robust bounds from the load envelope when the study asks (RobustBoundsSource::envelope):
/// p_bar = envelope centre, P = envelope half-width, for each force/torque entry (loads.hpp).
ControlLaw make_control_law(const Scenario& s, const Load& load);

/// Reference velocities and tracking quantities at one instant.
struct TrackingState {
  ReferencePoint ref;
  Vec6 e;          ///< q - q_d
  Vec6 nu_r;       ///< (v_r, w_r)
  Vec6 nu_r_dot;   ///< (v_r', w_r'), no acceleration feedback
  Vec6 s;          ///< nu - nu_r
  Mat3 rotation;   ///< R(theta)
  EulerTrig trig;  ///< cos, sin of theta (R, E and E^{-1} from it)
};

TrackingState tracking_state(const ReferenceSpec& reference, const Vec6& lambda, double t,
                             const Vec6& q, const Vec6& nu);

/// The control law's output before the switching term: w0 = Y p_used - K_D s, the switching
/// gains k (zero for the adaptive law), and dp_hat_E/dt.
struct ControlOutput {
  Vec6 w0;
  Vec6 k;
  ParamVec p_hat_dot;  ///< length n_adapted
};

/// `p_hat_e` holds the adapted entries (length n_adapted) in the order of law.adapted.
ControlOutput control_output(const ControlLaw& law, const TrackingState& ts, const Vec3& omega,
                             const ParamVec& p_hat_e);

/// The full parameter vector the controller uses: robust entries at their nominals,
/// adapted entries from p_hat_e.
ParamVec used_parameters(const ControlLaw& law, const ParamVec& p_hat_e);

/// |y| or its smooth bound sqrt(y^2 + eps^2) >= |y| (MODEL.md §7, gain kinks).
inline double smooth_abs(double y, double eps) {
  return eps > 0.0 ? std::sqrt(y * y + eps * eps) : std::abs(y);
}

}  // namespace wiresim
