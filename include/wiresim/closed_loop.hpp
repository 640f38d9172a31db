// The closed-loop system of one run as a const model, apart from the integrator that advances
// it (in the shape of Drake's systems: a const system, a mutable context, witness functions):
// plant (plant.hpp; the ideal one is MODEL.md §3-4), controller (§6), wire distribution (§4),
// and the switching modes of §7 (frozen between events, kept in the context, re-decided at
// events by the switching unit, switching.hpp). The simulator that advances it is
// simulator.hpp.
//
// State y (state_layout.hpp) = [q (6), nu (6), plant states, p_hat_E (n_a, continuous
// adaptation only)].
#pragma once

#include <Eigen/LU>
#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include "wiresim/controller.hpp"
#include "wiresim/evaluation.hpp"
#include "wiresim/gain_parameters.hpp"
#include "wiresim/geometry.hpp"
#include "wiresim/ideal_plant.hpp"
#include "wiresim/plant.hpp"
#include "wiresim/results.hpp"
#include "wiresim/rotation.hpp"
#include "wiresim/sampling.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/state_layout.hpp"
#include "wiresim/switching.hpp"
#include "wiresim/witness.hpp"

namespace wiresim {

/// The mutable part of a run (Drake's context): modes, held samples, discrete estimates.
template <class Plant>
struct LoopContext {
  SwitchingModes modes;
  ParamVec p_hat;                      ///< sampled controller: its discrete estimates p_hat_k
  Vec9 held_u = Vec9::Zero();          ///< sampled controller: tension vectors u_k held since t_k
  typename Plant::Input held_input{};  ///< sampled controller: the plant inputs derived from u_k
  typename Plant::Modes plant_modes{};
  long next_sample = 0;  ///< sampled controller: the index k of the next sample
  /// Sampled controller with a computation delay of one sample: the command computed at the
  /// last sample, applied (moved to held_*) at the next one.
  Vec9 pending_u = Vec9::Zero();
  typename Plant::Input pending_input{};
  Vec6 pending_sigma = Vec6::Zero();
};

template <class Plant>
class ClosedLoop {
 public:
  using PlantType = Plant;
  using Context = LoopContext<Plant>;
  static_assert(6 + Plant::kWitnesses + 1 <= kMaxWitnesses,
                "raise kMaxWitnesses (witness.hpp) for this plant");

  explicit ClosedLoop(const Scenario& s) : ClosedLoop(s, Plant(s)) {}
  ClosedLoop(const Scenario& s, Plant plant)
      : s_(s),
        plant_(std::move(plant)),
        load_(s.loads, walking_frame(s.reference.start, s.reference.goal)),
        law_(make_control_law(s, load_)) {
    // `sampled` applies to either law (a controller board); filippov / boundary_layer only
    // concern the robust term.
    realisation_ = s.controller.realisation;
    sampled_ = realisation_ == SwitchRealisation::sampled;
    sample_layer_ = sampled_ && s.controller.sample_switching == SampleSwitching::boundary_layer;
    rule_.realisation = realisation_;
    rule_.active = law_.kind == ControllerKind::robust && !sampled_;
    // Filippov sliding is the exact sgn's motion only on a plant of relative degree one.
    rule_.sliding = s.solver.sliding && Plant::kFilippovSliding;
    rule_.tolerance = s.solver.sliding_tolerance;
    rule_.phi = law_.phi;
    adapt_in_state_ = !sampled_;
    layout_ = StateLayout::make(Plant::kName, Plant::kStates, adapt_in_state_ ? law_.n_adapted : 0);
    projection_ = s.controller.projection_set ? s.controller.projection : sampled_;
    // The sampled controller on the rig (docs/model.md): computation delay, measurement noise.
    delay_ = s.controller.computation_delay == ComputationDelay::one_sample;
    noise_sd_ << s.controller.noise_pose, s.controller.noise_twist;
    noisy_ = (noise_sd_.array() != 0.0).any();
    if ((delay_ || noisy_) && !sampled_)
      throw std::invalid_argument(
          "controller.computation_delay and controller.noise_* need sgn = \"sampled\" (a "
          "continuous controller has no samples to delay or to measure at)");
    if (s.controller.sample_switching == SampleSwitching::boundary_layer &&
        realisation_ == SwitchRealisation::filippov)
      throw std::invalid_argument(
          "controller.sample_switching = \"boundary_layer\" contradicts controller.sgn = "
          "\"filippov\" (the exact sgn)");
    if ((noise_sd_.array() < 0.0).any() || !noise_sd_.allFinite())
      throw std::invalid_argument("controller.noise_*: standard deviations must be finite, >= 0");
    noise_ = sampling::noise_stream(static_cast<std::uint64_t>(s.controller.noise_seed),
                                    static_cast<std::uint64_t>(s.controller.noise_stream));
  }

  const StateLayout& layout() const { return layout_; }
  int state_size() const { return layout_.size(); }
  int witness_count() const { return 6 + Plant::kWitnesses + 1; }
  const Scenario& scenario() const { return s_; }
  const Plant& plant() const { return plant_; }
  const ControlLaw& law() const { return law_; }
  const Load& load() const { return load_; }
  bool switching() const { return rule_.active; }
  bool sampled() const { return sampled_; }
  bool delayed() const { return delay_; }
  bool noisy() const { return noisy_; }
  SwitchRealisation realisation() const { return realisation_; }
  const SwitchingRule& switching_rule() const { return rule_; }

  /// Forward sensitivities only (simulator.hpp): the one non-const member. Sets a tuned gain
  /// in the law (and the boundary layer the switching rule reads); allocates nothing.
  void set_gain(const GainParameter& g, double v) {
    wiresim::set_gain(law_, g, v);
    if (g.kind == GainParameter::Kind::phi) rule_.phi = law_.phi;
  }

  /// A fresh context: no modes decided, estimates at their initial values.
  Context make_context() const {
    Context c;
    c.p_hat.resize(law_.n_adapted);
    for (int a = 0; a < law_.n_adapted; ++a) c.p_hat(a) = law_.initial(law_.adapted[a]);
    c.modes.sigma.setZero();
    c.held_u.setZero();
    return c;
  }

  /// The body at the reference start plus the study's offset and twist, the estimates at
  /// their initial values; the plant's slice zero until initialise_plant.
  void initial_state(const Context& c, double* y) const {
    const ReferencePoint ref = reference_at(s_.reference, 0.0);
    const Vec6 q = ref.q + s_.initial.pose_offset;
    for (int i = 0; i < 6; ++i) {
      y[layout_.pose.offset + i] = q(i);
      y[layout_.twist.offset + i] = s_.initial.twist(i);
    }
    for (int i = 0; i < layout_.plant.size; ++i) y[layout_.plant.offset + i] = 0.0;
    for (int a = 0; a < layout_.estimates.size; ++a) y[layout_.estimates.offset + a] = c.p_hat(a);
  }

  /// The plant's initial state and modes from the controller's first commands (after the
  /// initial switching modes and the first sample are decided): MODEL.md §10, trolleys and
  /// winches at rest there.
  void initialise_plant(Context& c, double* y) const {
    if constexpr (Plant::kStates > 0) {
      const Evaluation ev = evaluate(c, 0.0, y, true);
      plant_.initial_state(plant_args(c, ev, 0.0, y, true), c.plant_modes,
                           y + layout_.plant.offset);
    } else {
      (void)c, (void)y;
    }
  }

  ParamVec adapted_estimates(const Context& c, const double* y) const {
    if (!adapt_in_state_) return c.p_hat;
    ParamVec p(law_.n_adapted);
    for (int a = 0; a < law_.n_adapted; ++a) p(a) = y[layout_.estimates.offset + a];
    return p;
  }

  /// Everything at (t, y). `with_tensions`: also u = B^{-1}[w; 0] (output, roots);
  /// `condition` (with tensions): also cond(B) (WireSolver::condition_one_norm), from the same
  /// factorisation (solver.wire_solve).
  /// `with_acceleration` false: nu_dot and the wrench are not computed (zero; the witnesses and
  /// the observers read neither).
  Evaluation evaluate(const Context& c, double t, const double* y, bool with_tensions,
                      double* condition = nullptr, bool with_acceleration = true) const {
    Evaluation ev;
    const Eigen::Map<const Vec6> q(y + layout_.pose.offset), nu(y + layout_.twist.offset);
    begin_evaluation(t, q, nu, ev);
    if (sampled_) {
      // Zero-order hold of the tension vectors commanded at the last sample.
      ev.frame = wire_frame(s_.geometry, q.head<3>(), ev.ts.rotation);
      if (with_tensions && condition)
        *condition = wire_solver(ev).condition_one_norm();
      ev.u = c.held_u;
      ev.wrench = plant_.wire_wrench(plant_args(c, ev, t, y, true));
      ev.command = ev.wrench;
      ev.sigma = c.modes.sigma;
      ev.nu_dot = with_acceleration
                      ? body_acceleration(s_.body, ev.ts.rotation, nu, ev.load, ev.wrench)
                      : Vec6::Zero();
      ev.ctrl.k.setZero();
      return ev;
    }
    controller_command(c, y, nu, ev);
    const bool tensions = with_tensions || Plant::kCommandsInRhs;
    if (tensions) {
      ev.frame = wire_frame(s_.geometry, q.head<3>(), ev.ts.rotation);
      const WireSolver wires = wire_solver(ev);
      ev.u = wires.tensions(ev.command);
      if (with_tensions && condition) *condition = wires.condition_one_norm();
    }
    // The wrench is read by nu_dot alone (the witnesses and the observers read u, the commands
    // and the plant's own state): not formed without it (zero).
    if (with_acceleration) {
      ev.wrench = plant_.wire_wrench(plant_args(c, ev, t, y, tensions));
      ev.nu_dot = body_acceleration(s_.body, ev.ts.rotation, nu, ev.load, ev.wrench);
    } else {
      ev.wrench.setZero();
      ev.nu_dot.setZero();
    }
    return ev;
  }

  /// The start of evaluate(): the load and the tracking state.
  void begin_evaluation(double t, const Eigen::Map<const Vec6>& q,
                        const Eigen::Map<const Vec6>& nu, Evaluation& ev) const {
    ev.load = load_at(t);
    ev.ts = tracking_state(s_.reference, law_.lambda, t, q, nu);
  }
  /// The controller's part of evaluate() (continuous controllers): its output, the switching
  /// values and the commanded wrench, with ev.load and ev.ts already set.
  void controller_command(const Context& c, const double* y, const Eigen::Map<const Vec6>& nu,
                          Evaluation& ev) const {
    ev.ctrl = control_output(law_, ev.ts, nu.tail<3>(), adapted_estimates(c, y));
    ev.sigma.setZero();
    if (rule_.active) ev.sigma = switching_values(c, ev, nu);
    ev.command = ev.ctrl.w0 - ev.ctrl.k.cwiseProduct(ev.sigma);
  }

  /// The wire solve evaluate() factorises at an evaluation's frame.
  WireSolver wire_solver(const Evaluation& ev) const {
    return WireSolver(ev.frame, s_.solver.wire_solve);
  }
  /// evaluate(c, t, y, true) at a y that differs from `base`'s only in the estimates
  /// (continuous controllers; `wires`: wire_solver(base)): the tracking state, the
  /// load and the wires' frame and factorisation are base's, so only the controller's output,
  /// the command and u are formed again; the same bits as evaluate() for those (the plant's
  /// Jacobian, whose estimate columns perturb nothing else). The wrench and nu_dot are base's,
  /// not the perturbed ones: callers read the commands and the estimates' rates only.
  Evaluation evaluate_at_estimates(const Context& c, const Evaluation& base,
                                   const WireSolver& wires, const double* y) const {
    // On a plant whose wrench is the commands' (the ideal plant), base.wrench would be stale.
    static_assert(Plant::kCommandsInRhs,
                  "evaluate_at_estimates keeps base's wrench: only for a plant whose wrench comes "
                  "from its own state (kCommandsInRhs), not from the commands");
    if (sampled_)
      throw std::logic_error("evaluate_at_estimates: a sampled controller holds its commands");
    Evaluation ev = base;
    const Eigen::Map<const Vec6> nu(y + layout_.twist.offset);
    controller_command(c, y, nu, ev);
    ev.u = wires.tensions(ev.command);
    return ev;
  }

  /// The right-hand side's and the witnesses' evaluation inside a held segment (sampled
  /// realisation, MODEL.md §7: the controller acts at the samples only): the body under the
  /// held u_k needs R(theta), the wires' frame and the load, not the tracking state. The same
  /// arithmetic as evaluate() for what it computes (bit for bit); ts carries only the rotation
  /// (its other members are zero) and b is not computed (issue 11: about 2x fewer operations
  /// per right-hand side).
  Evaluation evaluate_held(const Context& c, double t, const double* y,
                           bool with_acceleration = true) const {
    Evaluation ev;
    const Eigen::Map<const Vec6> q(y + layout_.pose.offset), nu(y + layout_.twist.offset);
    ev.load = load_at(t);
    ev.ts.e.setZero();
    ev.ts.nu_r.setZero();
    ev.ts.nu_r_dot.setZero();
    ev.ts.s.setZero();
    ev.ts.trig = EulerTrig(Vec3(q.tail<3>()));
    ev.ts.rotation = rotation_matrix(ev.ts.trig);
    ev.frame = wire_frame(s_.geometry, q.head<3>(), ev.ts.rotation);
    ev.u = c.held_u;
    ev.wrench = plant_.wire_wrench(plant_args(c, ev, t, y, true));
    ev.command = ev.wrench;
    ev.sigma = c.modes.sigma;
    ev.nu_dot = with_acceleration
                    ? body_acceleration(s_.body, ev.ts.rotation, nu, ev.load, ev.wrench)
                    : Vec6::Zero();
    ev.ctrl.k.setZero();
    return ev;
  }

  /// The view of one evaluation a plant function reads.
  PlantArgs<Plant> plant_args(const Context& c, const Evaluation& ev, double t, const double* y,
                              bool have_tensions) const {
    PlantArgs<Plant> a;
    a.t = t;
    a.y = y;
    a.layout = &layout_;
    a.ts = &ev.ts;
    a.load = &ev.load;
    a.frame = (sampled_ || have_tensions) ? &ev.frame : nullptr;
    a.command = &ev.command;
    a.u = (sampled_ || have_tensions) ? &ev.u : nullptr;
    a.held = sampled_;
    a.input = &c.held_input;
    a.modes = &c.plant_modes;
    return a;
  }

  /// Switching values sigma for the frozen modes: +-1 off the surfaces, the equivalent value
  /// on the sliding set (ds_S/dt = -alpha s_S), sat(s/phi) inside a boundary layer.
  Vec6 switching_values(const Context& c, const Evaluation& ev,
                        const Eigen::Map<const Vec6>& nu) const {
    Vec6 sg = c.modes.sigma;
    if (realisation_ == SwitchRealisation::boundary_layer) {
      for (int i = 0; i < 6; ++i)
        if (c.modes.inside & (1u << i)) sg(i) = ev.ts.s(i) / law_.phi(i);
      return sg;
    }
    if (c.modes.sliding == 0) return sg;
    if constexpr (Plant::kFilippovSliding) {
      // ds/dt = a - A sigma (the plant's surface dynamics; ideal: A = M^{-1} K).
      const SurfaceDynamics d = plant_.surface_dynamics(ev.ts, nu, ev.load, ev.ctrl);
      Mat6 m = Mat6::Identity();
      Vec6 r = sg;
      const double alpha = s_.controller.sliding_stabilisation;
      for (int i = 0; i < 6; ++i)
        if (c.modes.sliding & (1u << i)) {
          m.row(i) = d.a_matrix.row(i);
          r(i) = d.a(i) + alpha * ev.ts.s(i);
        }
      return m.partialPivLu().solve(r);
    } else {
      return sg;
    }
  }

  /// dy/dt: qdot = (v, E^{-1} omega), nu_dot (§3), the plant's own states, dp_hat_E/dt (§6).
  void rhs(const Context& c, double t, const double* y, double* ydot) const {
    const Evaluation ev = sampled_ ? evaluate_held(c, t, y) : evaluate(c, t, y, false);
    const Eigen::Map<const Vec6> q(y + layout_.pose.offset), nu(y + layout_.twist.offset);
    const Vec3 theta_dot = euler_rates(ev.ts.trig, nu.tail<3>());  // E(theta)^{-1} omega
    for (int i = 0; i < 3; ++i) {
      ydot[layout_.pose.offset + i] = nu(i);
      ydot[layout_.pose.offset + 3 + i] = theta_dot(i);
    }
    for (int i = 0; i < 6; ++i) ydot[layout_.twist.offset + i] = ev.nu_dot(i);
    if constexpr (Plant::kStates > 0)
      plant_.derivatives(plant_args(c, ev, t, y, Plant::kCommandsInRhs),
                         ydot + layout_.plant.offset);
    for (int a = 0; a < layout_.estimates.size; ++a)
      ydot[layout_.estimates.offset + a] = ev.ctrl.p_hat_dot(a);
  }

  // --- forward sensitivities on a plant with an exact part (Plant::kSensitivityJacobian) ------
  static constexpr bool kSensitivityJacobian = requires { Plant::kSensitivityJacobian; };

  /// The wire solve u0 = B0^{-1} [w0; 0] at a sensitivity RHS's nominal (t, y), kept for its
  /// 2N perturbed evaluations (sensitivity_commands).
  struct WireSolve {
    WireSolver solver;
    Vec9 u = Vec9::Zero();
  };

  /// The plant's commands on the given branch at a perturbed (t, y) near the nominal one of
  /// `nominal`, and the estimates' rates dp_hat/dt (the right-hand side's last rows; `rates`
  /// may be null) (simulator.hpp's sensitivity RHS, which differences them centrally).
  /// u = B^{-1} [w; 0] is taken to first order about the nominal solve,
  ///   u = u0 + B0^{-1} ([w; 0] - B u0),
  /// which differs from the exact solve by O(|y - y0|^2) terms even in the perturbation, so
  /// a central difference of the commands keeps its O(h^2) truncation: one LU of B per
  /// (t, y), kept with the nominal evaluation, instead of one per perturbed evaluation
  /// (docs/tuning.md, "The elastic plant"). The body's acceleration and the wires' actual
  /// wrench are not computed: the commands do not read them. Continuous controllers only
  /// (Simulator::make_gains refuses sensitivities of a sampled realisation).
  template <class Branch, class CommandVec>
  void sensitivity_commands(const Context& c, double t, const double* y, const Branch& b,
                            const WireSolve& nominal, CommandVec& cmd, double* rates) const {
    assert(!sampled_);
    Evaluation ev;
    const Eigen::Map<const Vec6> q(y + layout_.pose.offset), nu(y + layout_.twist.offset);
    begin_evaluation(t, q, nu, ev);
    controller_command(c, y, nu, ev);
    ev.frame = wire_frame(s_.geometry, q.head<3>(), ev.ts.rotation);
    Vec9 r;
    r << ev.command, Vec3::Zero();
    r.noalias() -= distribution_matrix(ev.frame) * nominal.u;
    ev.u = nominal.u + nominal.solver.solve(r);
    ev.wrench.setZero();
    ev.nu_dot.setZero();
    cmd = plant_.sensitivity_commands(plant_args(c, ev, t, y, true), b);
    if (rates)
      for (int a = 0; a < layout_.estimates.size; ++a) rates[a] = ev.ctrl.p_hat_dot(a);
  }
  /// The evaluation at (t, y) with the nominal gains, the branch of its commands and its wire
  /// solve: what the sensitivity RHS differentiates about (B factorised once more for it,
  /// besides evaluate()'s own solve). Continuous controllers only, as sensitivity_commands.
  template <class Branch>
  void sensitivity_nominal(const Context& c, double t, const double* y, Evaluation& ev, Branch& b,
                           WireSolve& ws) const {
    // evaluate() without tensions forms the frame and u only on a plant whose RHS needs them.
    static_assert(Plant::kCommandsInRhs, "sensitivity_nominal reads the frame and u");
    assert(!sampled_);
    ev = evaluate(c, t, y, false, nullptr, false);
    b = plant_.sensitivity_branch(plant_args(c, ev, t, y, true));
    ws.solver.compute(ev.frame, s_.solver.wire_solve);
    ws.u = ev.u;
  }
  /// f_y dy_k + f_u du_k of the plant's rows (0 .. Plant::kSensRows) at the nominal
  /// evaluation `ev` of (t, y), for n directions.
  template <class StateVec, class CommandVec>
  void sensitivity_directions(const Context& c, const Evaluation& ev, double t, const double* y,
                              int n, const StateVec* dy, const CommandVec* du,
                              StateVec* out) const {
    plant_.sensitivity_directions(plant_args(c, ev, t, y, true), n, dy, du, out);
  }

  /// At a located root of witness `w` with the modes `before` and the state y after it:
  /// whether the plant's right-hand side jumps there without a mode change (the elastic
  /// plant's command poles); then `left` evaluates its left limit at y, and
  /// sensitivity_witness is the event's continuous witness.
  bool pole_crossing(const Context& before, const Witness& w, double t, const double* y,
                     Context& left) const {
    if constexpr (requires { &Plant::pole_crossing; }) {
      const Evaluation ev = evaluate(before, t, y, true);
      left = before;
      return plant_.pole_crossing(plant_args(before, ev, t, y, true), w, left.plant_modes);
    } else {
      (void)before, (void)w, (void)t, (void)y, (void)left;
      return false;
    }
  }
  double pole_witness(const Context& c, const Witness& w, double t, const double* y) const {
    if constexpr (requires { &Plant::pole_witness; }) {
      const Evaluation ev = evaluate(c, t, y, true);
      return plant_.pole_witness(plant_args(c, ev, t, y, true), w);
    } else {
      (void)c, (void)w, (void)t, (void)y;
      return 0.0;
    }
  }

  // --- witness functions ----------------------------------------------------------------------
  // Slots: 0..5 the switching components; then the plant's witnesses; last the pitch guard.
  int plant_witness_offset() const { return 6; }
  int pitch_witness() const { return 6 + Plant::kWitnesses; }

  /// The witnesses for the present modes, with their directions (MODEL.md §7: -sigma_i for
  /// g = s_i, the approach to 1 for g = 1 - |sigma_eq,i|, inwards for the layer corners).
  void declare_witnesses(const Context& c, WitnessSet& ws) const {
    static constexpr const char* kComponent[6] = {"s_1", "s_2", "s_3", "s_4", "s_5", "s_6"};
    ws.n = 0;
    for (int i = 0; i < 6; ++i) {
      const unsigned bit = 1u << i;
      int dir = 0;
      if (rule_.active) {
        if (realisation_ == SwitchRealisation::boundary_layer || (c.modes.sliding & bit))
          dir = -1;
        else
          dir = c.modes.sigma(i) > 0 ? -1 : 1;
      }
      ws.add({kComponent[i], WitnessKind::switching_surface, WitnessAction::decide_modes, i, dir});
    }
    plant_.declare_witnesses(c.plant_modes, ws);
    ws.add({"pitch guard", WitnessKind::pitch_guard, WitnessAction::stop, 0, -1});
  }

  void roots(const Context& c, double t, const double* y, double* g) const {
    // The witnesses read the tensions, the sliding values and the pose, never nu_dot.
    const Evaluation ev =
        sampled_ ? evaluate_held(c, t, y, false) : evaluate(c, t, y, true, nullptr, false);
    for (int i = 0; i < 6; ++i) g[i] = component_root(c, ev, i);
    plant_.witness_values(plant_args(c, ev, t, y, true), g + plant_witness_offset());
    g[pitch_witness()] = s_.pitch_guard - std::abs(y[layout_.pose.offset + 4]);
  }

  double component_root(const Context& c, const Evaluation& ev, int i) const {
    if (!rule_.active) return 1.0;
    const unsigned bit = 1u << i;
    const SwitchingModes& m = c.modes;
    if (realisation_ == SwitchRealisation::boundary_layer)
      return (m.inside & bit) ? law_.phi(i) - std::abs(ev.ts.s(i))
                              : m.sigma(i) * ev.ts.s(i) - law_.phi(i);
    if (m.sliding & bit) return 1.0 - std::abs(ev.sigma(i));
    // Plain switching (sliding off): a relay with hysteresis +-tol, since a crossing that
    // starts exactly on the surface is invisible to CVODE's root finding.
    if (!rule_.sliding) return ev.ts.s(i) + m.sigma(i) * rule_.tolerance;
    return ev.ts.s(i);
  }

  // --- modes and samples (the context changes only here) --------------------------------------

  /// Re-decides the switching modes at (t, y) after the component roots in `fired` (bit
  /// mask); `initial`: at t = 0. Returns the number of changes written to `changes`.
  int decide_modes(Context& c, double t, const double* y, unsigned fired, bool initial,
                   ModeChange* changes) const {
    if (!rule_.active) return 0;
    const Eigen::Map<const Vec6> q(y + layout_.pose.offset), nu(y + layout_.twist.offset);
    const TrackingState ts = tracking_state(s_.reference, law_.lambda, t, q, nu);
    auto dynamics = [&]() -> SurfaceDynamics {
      if constexpr (Plant::kFilippovSliding) {
        const Wrench load = load_at(t);
        const ControlOutput ctrl = control_output(law_, ts, nu.tail<3>(), adapted_estimates(c, y));
        return plant_.surface_dynamics(ts, nu, load, ctrl);
      } else {
        return SurfaceDynamics{};  // never asked: rule_.sliding is off
      }
    };
    return wiresim::decide_modes(rule_, c.modes, ts.s, fired, initial, dynamics, changes);
  }

  /// What the sampled controller measures at sample k: the true pose and twist plus the
  /// measurement noise n_k,c = sd_c * N(0, 1)_(seed, stream, k, c) (sampling.hpp,
  /// noise_normal); c = 0..5 the pose q, 6..11 the twist nu. Only the controller reads it: the
  /// plant's state y is never changed. Allocates nothing.
  void measure(long k, const double* y, Vec6& q, Vec6& nu) const {
    for (int i = 0; i < 6; ++i) {
      q(i) = y[layout_.pose.offset + i];
      nu(i) = y[layout_.twist.offset + i];
    }
    if (!noisy_) return;
    const auto kk = static_cast<std::uint64_t>(k);
    for (int c = 0; c < 12; ++c) {
      if (noise_sd_(c) == 0.0) continue;
      const double n =
          noise_sd_(c) * sampling::noise_normal(noise_, kk, static_cast<std::uint32_t>(c));
      (c < 6 ? q(c) : nu(c - 6)) += n;
    }
  }

  /// Controller sample k at t_k (sampled realisation): from the measurement at t_k (measure),
  /// u_k = B^{-1}[w_k; 0] with sgn(s_k) (or sat(s_k / phi), controller.sample_switching) and the
  /// plant's held inputs from u_k, then p_hat_{k+1} = proj(p_hat_k + dt * dp_hat/dt). Without a
  /// computation delay the plant holds u_k from t_k; with one sample of delay it holds u_{k-1}
  /// during [t_k, t_{k+1}) (and u_0 during [t_0, t_1): the command before the start is the first
  /// one, so the plant still starts at the controller's first commands, MODEL.md §10). The
  /// estimator is not delayed. Returns the number of projection clips.
  int sample(Context& c, double t, const double* y, double dt) const {
    const long k = c.next_sample++;
    Vec6 q, nu;
    measure(k, y, q, nu);
    const TrackingState ts = tracking_state(s_.reference, law_.lambda, t, q, nu);
    const ControlOutput ctrl = control_output(law_, ts, nu.tail<3>(), c.p_hat);
    Vec6 sigma;
    if (sample_layer_)  // sat(s_k / phi): the sampled boundary layer (MODEL.md §7, issue 12)
      for (int i = 0; i < 6; ++i) sigma(i) = std::clamp(ts.s(i) / law_.phi(i), -1.0, 1.0);
    else
      for (int i = 0; i < 6; ++i) sigma(i) = ts.s(i) > 0 ? 1.0 : (ts.s(i) < 0 ? -1.0 : 0.0);
    const Vec6 w = ctrl.w0 - ctrl.k.cwiseProduct(sigma);
    Evaluation ev;
    ev.ts = ts;
    ev.load = load_at(t);
    ev.frame = wire_frame(s_.geometry, q.head<3>(), ts.rotation);
    ev.command = w;
    const Vec9 u = wire_solver(ev).tensions(w);
    ev.u = u;
    const typename Plant::Input input = plant_.hold(plant_args(c, ev, t, y, true), u);
    if (!delay_ || k == 0) {
      c.modes.sigma = sigma;
      c.held_u = u;
      c.held_input = input;
    } else {
      c.modes.sigma = c.pending_sigma;
      c.held_u = c.pending_u;
      c.held_input = c.pending_input;
    }
    if (delay_) {
      c.pending_sigma = sigma;
      c.pending_u = u;
      c.pending_input = input;
    }
    int clips = 0;
    for (int a = 0; a < law_.n_adapted; ++a) {
      const int j = law_.adapted[a];
      double v = c.p_hat(a) + dt * ctrl.p_hat_dot(a);
      if (projection_) {
        const double cl = std::clamp(v, law_.lower(j), law_.upper(j));
        if (cl != v) ++clips;
        v = cl;
      }
      c.p_hat(a) = v;
    }
    return clips;
  }

  /// A plant-mode witness fired (WitnessAction::plant_mode): the plant changes its modes,
  /// records its events and may reset its states. Returns whether a state was reset.
  bool plant_event(Context& c, const Witness& w, int root_sign, double t, double* y,
                   EventLog& events) const {
    const Evaluation ev = evaluate(c, t, y, true);
    return plant_.on_witness(plant_args(c, ev, t, y, true), w, root_sign, c.plant_modes,
                             y + layout_.plant.offset, events);
  }

  /// Before every restart (mode change, controller sample, stop time): the plant re-checks its
  /// modes against the new commands (a trolley at its stop leaves when its servo pulls back).
  /// Returns whether a state was reset.
  bool plant_restart(Context& c, double t, double* y, EventLog& events) const {
    if constexpr (Plant::kStates > 0) {
      const Evaluation ev = evaluate(c, t, y, true);
      return plant_.on_restart(plant_args(c, ev, t, y, true), c.plant_modes,
                               y + layout_.plant.offset, events);
    } else {
      (void)c, (void)t, (void)y, (void)events;
      return false;
    }
  }

  /// The wires as the plant has them at an evaluation made with tensions.
  std::array<WireState, 3> wires(const Context& c, const Evaluation& ev, double t,
                                 const double* y) const {
    return plant_.wires(plant_args(c, ev, t, y, true));
  }

  // --- what the integrator needs beyond the RHS and the roots --------------------------------

  /// Per-state absolute tolerances; returns false when every entry is `atol` (scalar atol).
  bool absolute_tolerances(double atol, double* out) const {
    for (int i = 0; i < state_size(); ++i) out[i] = atol;
    if constexpr (Plant::kStates > 0) {
      plant_.absolute_tolerances(atol, out + layout_.plant.offset);
      return true;
    }
    return false;
  }

  /// Known times where the right-hand side is not smooth (besides controller samples).
  std::vector<double> stop_times() const {
    std::vector<double> t;
    plant_.stop_times(s_.solver.horizon, t);
    std::sort(t.begin(), t.end());
    return t;
  }

  static constexpr bool kExactJacobian = Plant::kExactJacobian;
  /// df/dy, column-major n x n (only for plants with kExactJacobian).
  void jacobian(const Context& c, double t, const double* y, double* jac) const {
    if constexpr (Plant::kExactJacobian) {
      plant_.jacobian(*this, c, t, y, jac);
    } else {
      (void)c, (void)t, (void)y, (void)jac;
    }
  }

 private:
  const Scenario& s_;
  Plant plant_;
  /// The load at t, from a one-entry cache: the load is a function of t alone, and CVODE
  /// evaluates at one t many times (the Newton iterations of a step, the root functions at its
  /// end, the difference-quotient Jacobian's columns), so most evaluations find it there. The
  /// same value, so the same bits. A ClosedLoop belongs to one run, on one thread.
  const Wrench& load_at(double t) const {
    if (t != load_t_) {
      load_value_ = load_.at(t);
      load_t_ = t;
    }
    return load_value_;
  }

  Load load_;
  mutable double load_t_ = std::numeric_limits<double>::quiet_NaN();  // NaN: nothing cached
  mutable Wrench load_value_;
  ControlLaw law_;
  StateLayout layout_;
  SwitchingRule rule_;
  SwitchRealisation realisation_ = SwitchRealisation::filippov;
  bool sampled_ = false, adapt_in_state_ = true, projection_ = false;
  bool sample_layer_ = false;  ///< sampled with sat(s_k / phi) instead of sgn(s_k)
  bool delay_ = false, noisy_ = false;
  Eigen::Matrix<double, 12, 1> noise_sd_ = Eigen::Matrix<double, 12, 1>::Zero();
  sampling::PhiloxKey noise_{};
};

/// `ClosedLoop sys(scenario)` is the ideal plant's closed loop.
ClosedLoop(const Scenario&)->ClosedLoop<IdealPlant>;

}  // namespace wiresim
