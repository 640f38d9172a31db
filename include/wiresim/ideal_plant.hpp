// The ideal plant (MODEL.md §3-4): the wires apply exactly the tension vectors the controller
// commands, u = B^{-1}[w; 0], so the body feels the commanded wrench w. It has no states of its
// own. It can pull with a negative tension and park a trolley beyond its rail end; it only
// reports those moments (witnesses on the signed tension and on the travel limits, §4).
#pragma once

#include <vector>

#include "wiresim/plant.hpp"

namespace wiresim {

class IdealPlant {
 public:
  static constexpr const char* kName = "ideal";
  static constexpr int kStates = 0;
  static constexpr int kWitnesses = 9;  // signed tension, trolley low, trolley high (per wire)
  static constexpr bool kFilippovSliding = true;
  static constexpr bool kCommandsInRhs = false;
  static constexpr bool kExactJacobian = false;
  struct Modes {};
  struct Input {};  // a sampled controller holds u_k itself: the plant's input is u

  explicit IdealPlant(const Scenario& s) : s_(&s), j0_inv_(s.body.inertia.inverse()) {}

  Input hold(const PlantArgs<IdealPlant>&, const Vec9&) const { return {}; }
  void initial_state(const PlantArgs<IdealPlant>&, Modes&, double*) const {}

  /// The wrench on the body: exactly w (B u = [w; 0]); with held u_k, [sum T_i; sum r_i x T_i]
  /// at the present pose (eq. 5, top rows).
  Vec6 wire_wrench(const PlantArgs<IdealPlant>& a) const {
    return a.held ? applied_wrench(*a.frame, *a.u) : *a.command;
  }
  void derivatives(const PlantArgs<IdealPlant>&, double*) const {}

  void declare_witnesses(const Modes&, WitnessSet& ws) const {
    static constexpr const char* kTension[3] = {"tension 1", "tension 2", "tension 3"};
    static constexpr const char* kLow[3] = {"trolley 1 min", "trolley 2 min", "trolley 3 min"};
    static constexpr const char* kHigh[3] = {"trolley 1 max", "trolley 2 max", "trolley 3 max"};
    for (int i = 0; i < 3; ++i)
      ws.add({kTension[i], WitnessKind::wire_tension, WitnessAction::report, i, 0});
    for (int i = 0; i < 3; ++i)
      ws.add({kLow[i], WitnessKind::trolley_min, WitnessAction::report, i, 0});
    for (int i = 0; i < 3; ++i)
      ws.add({kHigh[i], WitnessKind::trolley_max, WitnessAction::report, i, 0});
  }

  /// Signed tension of wire i (it would push below 0) and the trolley's distance to each end
  /// of its travel, from the commanded u (§4); a degenerate wire reports 1 (no root).
  void witness_values(const PlantArgs<IdealPlant>& a, double* g) const {
    const auto w = wires(a);
    for (int i = 0; i < 3; ++i) {
      const Rail& rail = s_->geometry.rails[i];
      const bool ok = w[i].degeneracy == WireDegeneracy::none;
      g[i] = ok ? w[i].signed_tension : 1.0;
      g[3 + i] = ok ? w[i].trolley - rail.travel_min : 1.0;
      g[6 + i] = ok ? rail.travel_max - w[i].trolley : 1.0;
    }
  }
  bool on_witness(const PlantArgs<IdealPlant>&, const Witness&, int, Modes&, double*,
                  EventLog&) const {
    return false;
  }
  bool on_restart(const PlantArgs<IdealPlant>&, Modes&, double*, EventLog&) const { return false; }

  /// Summary figures of its own (none: the wire and trolley figures of Assumptions are the
  /// ideal plant's).
  struct Report {};
  void observe(const PlantArgs<IdealPlant>&, Observation, Report&) const {}
  void finish(const Report&, RunSummary&) const {}

  /// The wires the commanded tension vectors imply (§4's in-plane solve).
  std::array<WireState, 3> wires(const PlantArgs<IdealPlant>& a) const {
    return solve_wires(s_->geometry, *a.frame, *a.u);
  }

  /// ds/dt = a - M^{-1} K sigma with a = M^{-1}(w0 - C nu - G) - nu_r_dot (MODEL.md §7): the
  /// simulator knows the true parameters.
  SurfaceDynamics surface_dynamics(const TrackingState& ts, const Vec6& nu, const Wrench& load,
                                   const ControlOutput& ctrl) const {
    SurfaceDynamics d;
    const Vec6 nu_dot0 = body_acceleration(s_->body, ts.rotation, nu, load, ctrl.w0);
    d.a = nu_dot0 - ts.nu_r_dot;
    d.a_matrix = inverse_mass_times_gain(ts.rotation, ctrl.k);
    return d;
  }

  /// M^{-1} diag(k) with the true parameters.
  Mat6 inverse_mass_times_gain(const Mat3& rot, const Vec6& k) const {
    Mat6 minv = Mat6::Zero();
    minv.topLeftCorner<3, 3>() = Mat3::Identity() / s_->body.mass;
    minv.bottomRightCorner<3, 3>() = rot * j0_inv_ * rot.transpose();
    return minv * k.asDiagonal();
  }

  int channels(const ChannelSpec*& specs) const {
    specs = nullptr;
    return 0;
  }
  void record(const PlantArgs<IdealPlant>&, double*) const {}
  void absolute_tolerances(double, double*) const {}
  void stop_times(double, std::vector<double>&) const {}

 private:
  const Scenario* s_;
  Mat3 j0_inv_;
};

}  // namespace wiresim
