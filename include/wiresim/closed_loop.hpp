// The closed-loop system of one run as a model, apart from the integrator that advances it
// (in the shape of Drake's systems: derivatives and witness functions here, the simulator in
// simulation.cpp): plant (MODEL.md §3), controller (§6), wire distribution (§4), and the
// switching modes of §7 (frozen between events; re-decided at events by decide_modes).
// State y = [q (6), nu (6), p_hat_E (n_a, continuous adaptation only)].
#pragma once

#include <Eigen/LU>
#include <algorithm>
#include <cmath>

#include "wiresim/controller.hpp"
#include "wiresim/geometry.hpp"
#include "wiresim/results.hpp"
#include "wiresim/rotation.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/simulation.hpp"  // solve_switching_lcp

namespace wiresim {

// Root function slots.
constexpr int kRootComponents = 0;    // 0..5: switching surfaces / sliding exits / layer corners
constexpr int kRootTension = 6;       // 6..8: signed tension of wire i
constexpr int kRootTrolleyLow = 9;    // 9..11: lambda_i - lambda_min
constexpr int kRootTrolleyHigh = 12;  // 12..14: lambda_max - lambda_i
constexpr int kRootPitch = 15;        // pitch guard - |pitch|
constexpr int kRoots = 16;

struct Evaluation {
  TrackingState ts;
  ControlOutput ctrl;
  Vec6 sigma;   ///< switching values used (sgn, sigma_eq, sat)
  Vec6 wrench;  ///< wrench applied to the body
  Vec6 nu_dot;
  Vec9 u;  ///< commanded tension vectors
  Wrench load;
  WireFrame frame;  ///< with_tensions (and sampled): the wires at this pose
  Mat9 b;           ///< with_tensions: the distribution matrix B at this pose
};

class ClosedLoop {
 public:
  explicit ClosedLoop(const Scenario& s)
      : s_(s),
        load_(s.loads, walking_frame(s.reference.start, s.reference.goal)),
        law_(make_control_law(s, load_)),
        j0_inv_(s.body.inertia.inverse()) {
    // `sampled` applies to either law (a controller board); filippov / boundary_layer only
    // concern the robust term.
    realisation_ = s.controller.realisation;
    sampled_ = realisation_ == SwitchRealisation::sampled;
    switching_ = law_.kind == ControllerKind::robust && !sampled_;
    adapt_in_state_ = !sampled_;
    n_state_ = 12 + (adapt_in_state_ ? law_.n_adapted : 0);
    p_hat_.resize(law_.n_adapted);
    for (int a = 0; a < law_.n_adapted; ++a) p_hat_(a) = law_.initial(law_.adapted[a]);
    sigma_.setZero();
    held_u_.setZero();
    projection_ = s.controller.projection_set ? s.controller.projection : sampled_;
  }

  int state_size() const { return n_state_; }
  const Scenario& scenario() const { return s_; }
  const ControlLaw& law() const { return law_; }
  const Load& load() const { return load_; }
  bool switching() const { return switching_; }
  bool sampled() const { return sampled_; }
  SwitchRealisation realisation() const { return realisation_; }

  void initial_state(double* y) const {
    const ReferencePoint ref = reference_at(s_.reference, 0.0);
    const Vec6 q = ref.q + s_.initial.pose_offset;
    for (int i = 0; i < 6; ++i) {
      y[i] = q(i);
      y[6 + i] = s_.initial.twist(i);
    }
    if (adapt_in_state_)
      for (int a = 0; a < law_.n_adapted; ++a) y[12 + a] = p_hat_(a);
  }

  ParamVec adapted_estimates(const double* y) const {
    if (!adapt_in_state_) return p_hat_;
    ParamVec p(law_.n_adapted);
    for (int a = 0; a < law_.n_adapted; ++a) p(a) = y[12 + a];
    return p;
  }

  // M^{-1} diag(k) with the true parameters (the simulator knows them).
  Mat6 inverse_mass_times_gain(const Mat3& rot, const Vec6& k) const {
    Mat6 minv = Mat6::Zero();
    minv.topLeftCorner<3, 3>() = Mat3::Identity() / s_.body.mass;
    minv.bottomRightCorner<3, 3>() = rot * j0_inv_ * rot.transpose();
    return minv * k.asDiagonal();
  }

  /// Everything at (t, y). `with_tensions`: also u = B^{-1}[w; 0] (output, roots).
  Evaluation evaluate(double t, const double* y, bool with_tensions) const {
    Evaluation ev;
    const Eigen::Map<const Vec6> q(y), nu(y + 6);
    ev.load = load_.at(t);
    ev.ts = tracking_state(s_.reference, law_.lambda, t, q, nu);
    if (sampled_) {
      // Zero-order hold of the tension vectors commanded at the last sample.
      ev.frame = wire_frame(s_.geometry, q.head<3>(), ev.ts.rotation);
      if (with_tensions) ev.b = distribution_matrix(ev.frame);
      ev.u = held_u_;
      ev.wrench = applied_wrench(ev.frame, held_u_);
      ev.sigma = sigma_;
      ev.nu_dot = body_acceleration(s_.body, ev.ts.rotation, nu, ev.load, ev.wrench);
      ev.ctrl.k.setZero();
      return ev;
    }
    ev.ctrl = control_output(law_, ev.ts, nu.tail<3>(), adapted_estimates(y));
    ev.sigma.setZero();
    if (switching_) ev.sigma = switching_values(ev, nu);
    ev.wrench = ev.ctrl.w0 - ev.ctrl.k.cwiseProduct(ev.sigma);
    ev.nu_dot = body_acceleration(s_.body, ev.ts.rotation, nu, ev.load, ev.wrench);
    if (with_tensions) {
      ev.frame = wire_frame(s_.geometry, q.head<3>(), ev.ts.rotation);
      ev.b = distribution_matrix(ev.frame);
      ev.u = wire_tension_vectors(ev.b, ev.wrench);
    }
    return ev;
  }

  Vec9 tensions(const Eigen::Map<const Vec6>& q, const Mat3& rot, const Vec6& w) const {
    const WireFrame frame = wire_frame(s_.geometry, q.head<3>(), rot);
    return wire_tension_vectors(distribution_matrix(frame), w);
  }

  /// Switching values sigma for the frozen modes: +-1 off the surfaces, the equivalent value
  /// on the sliding set (ds_S/dt = -alpha s_S), sat(s/phi) inside a boundary layer.
  Vec6 switching_values(const Evaluation& ev, const Eigen::Map<const Vec6>& nu) const {
    Vec6 sg = sigma_;
    if (realisation_ == SwitchRealisation::boundary_layer) {
      for (int i = 0; i < 6; ++i)
        if (inside_ & (1u << i)) sg(i) = ev.ts.s(i) / law_.phi(i);
      return sg;
    }
    if (sliding_ == 0) return sg;
    // ds/dt = a - M^{-1} K sigma, a = M^{-1}(w0 - C nu - G) - nu_r_dot.
    const Vec6 nu_dot0 = body_acceleration(s_.body, ev.ts.rotation, nu, ev.load, ev.ctrl.w0);
    const Vec6 a = nu_dot0 - ev.ts.nu_r_dot;
    const Mat6 am = inverse_mass_times_gain(ev.ts.rotation, ev.ctrl.k);
    Mat6 m = Mat6::Identity();
    Vec6 r = sg;
    const double alpha = s_.controller.sliding_stabilisation;
    for (int i = 0; i < 6; ++i)
      if (sliding_ & (1u << i)) {
        m.row(i) = am.row(i);
        r(i) = a(i) + alpha * ev.ts.s(i);
      }
    return m.partialPivLu().solve(r);
  }

  void rhs(double t, const double* y, double* ydot) const {
    const Evaluation ev = evaluate(t, y, false);
    const Eigen::Map<const Vec6> nu(y + 6);
    const Vec3 theta_dot = euler_rates(Vec3(y[3], y[4], y[5]), nu.tail<3>());
    for (int i = 0; i < 3; ++i) {
      ydot[i] = nu(i);
      ydot[3 + i] = theta_dot(i);
    }
    for (int i = 0; i < 6; ++i) ydot[6 + i] = ev.nu_dot(i);
    if (adapt_in_state_)
      for (int a = 0; a < law_.n_adapted; ++a) ydot[12 + a] = ev.ctrl.p_hat_dot(a);
  }

  void roots(double t, const double* y, double* g) const {
    const Evaluation ev = evaluate(t, y, true);
    for (int i = 0; i < 6; ++i) g[kRootComponents + i] = component_root(ev, i);
    const auto wires = solve_wires(s_.geometry, ev.frame, ev.u);
    for (int i = 0; i < 3; ++i) {
      const Rail& rail = s_.geometry.rails[i];
      const bool ok = wires[i].degeneracy == WireDegeneracy::none;
      g[kRootTension + i] = ok ? wires[i].signed_tension : 1.0;
      g[kRootTrolleyLow + i] = ok ? wires[i].trolley - rail.travel_min : 1.0;
      g[kRootTrolleyHigh + i] = ok ? rail.travel_max - wires[i].trolley : 1.0;
    }
    g[kRootPitch] = s_.pitch_guard - std::abs(y[4]);
  }

  double component_root(const Evaluation& ev, int i) const {
    if (!switching_ || sampled_) return 1.0;
    const unsigned bit = 1u << i;
    if (realisation_ == SwitchRealisation::boundary_layer)
      return (inside_ & bit) ? law_.phi(i) - std::abs(ev.ts.s(i))
                             : sigma_(i) * ev.ts.s(i) - law_.phi(i);
    if (sliding_ & bit) return 1.0 - std::abs(ev.sigma(i));
    // Plain switching (sliding off): a relay with hysteresis +-tol, since a crossing that
    // starts exactly on the surface is invisible to CVODE's root finding.
    if (!s_.solver.sliding) return ev.ts.s(i) + sigma_(i) * s_.solver.sliding_tolerance;
    return ev.ts.s(i);
  }

  void root_directions(int* dir) const {
    for (int i = 0; i < kRoots; ++i) dir[i] = 0;
    for (int i = 0; i < 6; ++i) {
      const unsigned bit = 1u << i;
      if (!switching_ || sampled_) continue;
      if (realisation_ == SwitchRealisation::boundary_layer || (sliding_ & bit))
        dir[i] = -1;
      else
        dir[i] = sigma_(i) > 0 ? -1 : 1;
    }
    dir[kRootPitch] = -1;
  }

  // --- modes ---------------------------------------------------------------------------------
  unsigned sliding() const { return sliding_; }
  unsigned inside() const { return inside_; }
  const Vec6& sigma() const { return sigma_; }

  struct ModeChange {
    int index;
    EventKind kind;
    double value;
  };

  /// Re-decides the modes at (t, y) after the component roots in `fired` (bit mask). Returns
  /// the changes. `initial`: decide every component at t = 0.
  int decide_modes(double t, const double* y, unsigned fired, bool initial, ModeChange* changes) {
    int n = 0;
    const Eigen::Map<const Vec6> nu(y + 6);
    if (!switching_ || sampled_) return 0;
    const TrackingState ts =
        tracking_state(s_.reference, law_.lambda, t, Eigen::Map<const Vec6>(y), nu);
    if (realisation_ == SwitchRealisation::boundary_layer) {
      for (int i = 0; i < 6; ++i) {
        const unsigned bit = 1u << i;
        const bool was = inside_ & bit;
        // A corner root toggles the mode; at t = 0 the mode is where s lies.
        const bool in = initial ? std::abs(ts.s(i)) < law_.phi(i) : !was;
        if (initial || (fired & bit)) {
          if (in) {
            inside_ |= bit;
          } else {
            inside_ &= ~bit;
            sigma_(i) = ts.s(i) >= 0 ? 1.0 : -1.0;
          }
          if (!initial && in != was) changes[n++] = {i, EventKind::boundary_layer, ts.s(i)};
        }
      }
      return n;
    }
    const double tol = s_.solver.sliding_tolerance;
    unsigned candidates = fired | sliding_;
    for (int i = 0; i < 6; ++i)
      if (std::abs(ts.s(i)) <= tol) candidates |= 1u << i;
    if (initial)
      for (int i = 0; i < 6; ++i)
        if (!(candidates & (1u << i))) sigma_(i) = ts.s(i) > 0 ? 1.0 : -1.0;
    const Vec6 old_sigma = sigma_;
    const unsigned old_sliding = sliding_;
    if (!s_.solver.sliding) {
      // Plain switching: a crossing flips the mode (chatters; for comparison only).
      for (int i = 0; i < 6; ++i)
        if (fired & (1u << i)) sigma_(i) = -sigma_(i);
      if (initial)
        for (int i = 0; i < 6; ++i)
          if (candidates & (1u << i)) sigma_(i) = 1.0;
      sliding_ = 0;
    } else {
      Evaluation ev;
      ev.load = load_.at(t);
      ev.ts = ts;
      ev.ctrl = control_output(law_, ts, nu.tail<3>(), adapted_estimates(y));
      const Vec6 nu_dot0 = body_acceleration(s_.body, ts.rotation, nu, ev.load, ev.ctrl.w0);
      const Vec6 a = nu_dot0 - ts.nu_r_dot;
      const Mat6 am = inverse_mass_times_gain(ts.rotation, ev.ctrl.k);
      Vec6 sg = sigma_;
      const unsigned set = solve_switching_lcp(am, a, candidates, sg);
      if (set == kLcpNoSolution) return 0;  // keep the modes: no event is invented
      sliding_ = set;
      sigma_ = sg;
      for (int i = 0; i < 6; ++i)
        if (!(sliding_ & (1u << i))) sigma_(i) = sigma_(i) >= 0 ? 1.0 : -1.0;
    }
    for (int i = 0; i < 6; ++i) {
      const unsigned bit = 1u << i;
      const bool was = old_sliding & bit, now = sliding_ & bit;
      if (now && (!was || initial))
        changes[n++] = {i, EventKind::sliding_entry, sigma_(i)};
      else if (was && !now)
        changes[n++] = {i, EventKind::sliding_exit, sigma_(i)};
      else if (!now && (fired & bit) && sigma_(i) != old_sigma(i))
        changes[n++] = {i, EventKind::surface_crossing, sigma_(i)};
      else if (!now && !was && initial)
        continue;  // starts off its surface
    }
    return n;
  }

  /// Controller sample at t_k (sampled realisation): u_k = B^{-1}[w_k; 0] with sgn(s_k), then
  /// p_hat_{k+1} = proj(p_hat_k + dt * dp_hat/dt). Returns the number of projection clips.
  int sample(double t, const double* y, double dt) {
    const Eigen::Map<const Vec6> q(y), nu(y + 6);
    const TrackingState ts = tracking_state(s_.reference, law_.lambda, t, q, nu);
    const ControlOutput ctrl = control_output(law_, ts, nu.tail<3>(), p_hat_);
    for (int i = 0; i < 6; ++i) sigma_(i) = ts.s(i) > 0 ? 1.0 : (ts.s(i) < 0 ? -1.0 : 0.0);
    const Vec6 w = ctrl.w0 - ctrl.k.cwiseProduct(sigma_);
    held_u_ = tensions(q, ts.rotation, w);
    int clips = 0;
    for (int a = 0; a < law_.n_adapted; ++a) {
      const int j = law_.adapted[a];
      double v = p_hat_(a) + dt * ctrl.p_hat_dot(a);
      if (projection_) {
        const double c = std::clamp(v, law_.lower(j), law_.upper(j));
        if (c != v) ++clips;
        v = c;
      }
      p_hat_(a) = v;
    }
    return clips;
  }

 private:
  const Scenario& s_;
  Load load_;
  ControlLaw law_;
  Mat3 j0_inv_;
  SwitchRealisation realisation_ = SwitchRealisation::filippov;
  bool switching_ = false, sampled_ = false, adapt_in_state_ = true, projection_ = false;
  int n_state_ = 12;
  ParamVec p_hat_;        // sampled: the controller's discrete estimates
  Vec6 sigma_;            // frozen switching modes (+-1), or held sgn (sampled)
  unsigned sliding_ = 0;  // Filippov sliding set
  unsigned inside_ = 0;   // boundary-layer: components with |s_i| < phi_i
  Vec9 held_u_;
};

}  // namespace wiresim
