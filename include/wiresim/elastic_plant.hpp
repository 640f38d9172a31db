// The elastic plant (MODEL.md §10) behind the plant seam (plant.hpp): the physics of
// elastic.hpp (ropes, servos, stops, limits) with the controller's commands as its inputs.
//
// Slice "plant" (12 states): lambda (3), lambda_dot (3), L (3), L_dot (3). With the body's pose
// and twist before it, y[0..23] is exactly elastic.hpp's ElasticState.
//
// Witnesses (33, in this order): per wire the stretch e_i and the force f_i L_i/EA_i (6); per
// trolley the seven of trolley_witness (21); per wire the unrealisable witness of its command
// (3), the clip witness signed tension - t_floor (3), and per winch L_i - kMinWireLength (3):
// a wire wound in to 1 cm ends the run (status plant_limit, stop_reason()).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "wiresim/controller.hpp"
#include "wiresim/elastic.hpp"
#include "wiresim/evaluation.hpp"
#include "wiresim/plant.hpp"
#include "wiresim/results.hpp"

namespace wiresim {

/// Design checks of MODEL.md §11 for `wiresim check`: the closed loop linearised at t = 0 with
/// time and p_hat frozen (the Jacobian of elastic_plant's jacobian(), estimate rows and columns
/// dropped), with the servos (states q, nu, lambda, lambda_dot, L, L_dot) and with the servos
/// held (lambda, L frozen too: the body block). "Stable" means max Re <= 1e-6 rho (rho the
/// spectral radius): the structural zeros from p_hat are removed by freezing it.
struct ElasticStability {
  double max_real_servos = 0.0, radius_servos = 0.0;
  double max_real_held = 0.0, radius_held = 0.0;
  std::string mode_servos, mode_held;  ///< the states that dominate the most unstable mode
  double max_alignment = 0.0;          ///< largest |n_hat_i . s_i| at t = 0
  int alignment_wire = 0;
  bool stable_servos() const { return max_real_servos <= 1e-6 * radius_servos; }
  bool stable_held() const { return max_real_held <= 1e-6 * radius_held; }
};

/// The scenario's start on the elastic plant (whatever its plant.kind). A sampled controller is
/// linearised as its continuous law (a boundary layer for the robust one).
ElasticStability elastic_stability_at_start(const Scenario& s);

class ElasticPlant {
 public:
  static constexpr const char* kName = "elastic";
  static constexpr int kStates = 12;
  static constexpr int kWireSlots = 0, kTrolleySlots = 6, kUnrealisableSlots = 27, kClipSlots = 30;
  static constexpr int kLengthSlots = 33;
  static constexpr int kWitnesses = 36;
  /// The shortest unstretched wire L_i the rig has (m; chosen, docs/model.md): the rope's
  /// stiffness EA/L_i grows without bound as the winch winds its wire in, and at L_i = 0 the
  /// right-hand side divides by zero. A run that gets there has lost the body.
  static constexpr double kMinWireLength = 0.01;
  static constexpr bool kFilippovSliding = false;
  static constexpr bool kCommandsInRhs = true;
  static constexpr bool kExactJacobian = true;

  struct Modes {
    ElasticModes plant;
    std::array<bool, 3> unrealisable{};
    std::array<bool, 3> clipped{};
    int wound_in = -1;              ///< the winch that reached kMinWireLength, -1 none
    double wound_in_tension = 0.0;  ///< its commanded tension t_i* then, N
    double wound_in_span = 0.0;     ///< its wire length l_i then (attachment to trolley), m
    /// Forward sensitivities only (simulator.hpp): evaluate wire i's commands on the other side
    /// of its pole (the signed tension's sign flipped), i.e. the right-hand side's left limit
    /// just after a pole crossing. Never set in a run's own context.
    std::array<bool, 3> other_side{};
    /// plant.servos_held: the servos' targets lambda_i(0), L_i(0), set at t = 0.
    Vec3 held_trolley = Vec3::Zero();
    Vec3 held_length = Vec3::Zero();
  };
  /// What a sampled controller holds: lambda*, t* (and the commands' flags).
  struct Input {
    ElasticCommandVec command = ElasticCommandVec::Zero();
    std::array<WireCommand, 3> wires{};
  };
  struct Report {
    Vec3 min_tension = Vec3::Constant(1e300), max_tension = Vec3::Constant(-1e300);
    Vec3 slack_time = Vec3::Zero(), stop_time = Vec3::Zero(), clipped_time = Vec3::Zero();
    std::array<int, 3> slack_events{}, arrivals{}, clipped_intervals{}, unrealisable_intervals{};
    double last_t = 0.0;
    ElasticModes last_modes;
    std::array<bool, 3> last_clipped{}, last_unrealisable{};
    bool started = false;
  };

  explicit ElasticPlant(const Scenario& s);

  const ElasticParams& params() const { return p_; }
  const TrolleyFeedforward& feedforward() const { return ff_; }

  Input hold(const PlantArgs<ElasticPlant>& a, const Vec9& u_k) const {
    Input in;
    in.wires = actuator_commands(s_->geometry, *a.frame, u_k, p_);
    in.command = command_vector(in.wires);
    return in;
  }

  /// The commands in force at an evaluation: held (sampled) or from u at the measured pose.
  std::array<WireCommand, 3> commands(const PlantArgs<ElasticPlant>& a) const {
    if (a.held) return a.input->wires;
    auto c = actuator_commands(s_->geometry, *a.frame, *a.u, p_);
    for (int i = 0; i < 3; ++i)
      if (a.modes->other_side[i]) {
        WireCommand& w = c[i];
        w.signed_tension = -w.signed_tension;
        w.tension = std::max(w.signed_tension, p_.t_floor);
        w.clipped = w.signed_tension < p_.t_floor;
        w.peak_limited = has_limit(p_.winch_peak_tension) && w.tension > p_.winch_peak_tension;
        if (w.peak_limited) w.tension = p_.winch_peak_tension;
        // lambda_i* = N_lambda / |T x s|^2 changes sign through the pole with mu_i (both
        // numerators are linear in the angle to the rail, the denominator quadratic): its
        // clamp moves to the other rail end.
        if (w.unrealisable()) {
          const Rail& rail = s_->geometry.rails[i];
          w.trolley = w.trolley == rail.travel_max ? rail.travel_min : rail.travel_max;
        }
      }
    return c;
  }

  /// Forward sensitivities at a located root of witness `w` (simulator.hpp): whether the
  /// right-hand side jumps there without a mode of its own. That happens near a command's pole,
  /// where T_i turns parallel to rail i: mu_i passes through infinity and the signed tension
  /// flips sign, so t_i* jumps between |T_i| and t_floor, and lambda_i* = N_lambda / |T x s|^2
  /// jumps from one rail end to the other (its numerator, like mu_i's, is linear in the angle
  /// to the rail and changes sign with it). actuator_commands reports a tension vector
  /// within |T x s|^2 <= 1e-12 |T|^2 |s|^2 of the rail as "parallel" with a positive signed
  /// tension, so the jump is where T_i leaves (or enters) that band on its pushing side
  /// (mu_i < 0), not at the pole itself. The clip witness (signed tension - t_floor) jumps
  /// through 0 there instead of crossing it. What tells the two apart is the angle: at a located
  /// jump T_i lies at the band's edge, |sigma_i| = 1e-6 (pole_witness), while a crossing of the
  /// floor happens wherever |T_i| = t_floor, T_i in general far from the rail. (The test was
  /// |signed tension - t_floor| > |T_i| / 2, which takes a jump onto the pulling side with
  /// 13 N < |T_i| < 40 N for a crossing: it did on the slack release of the boundary-layer rig
  /// run, |T_3| = 27 N.) Then `left` (a copy of the modes before) evaluates the left limit at y,
  /// and pole_witness is the continuous witness of the jump.
  bool pole_crossing(const PlantArgs<ElasticPlant>& a, const Witness& w, Modes& left) const {
    if (w.index < kClipSlots || w.index >= kLengthSlots || a.held) return false;
    const int i = w.index - kClipSlots;
    if (!(std::abs(pole_witness(a, w)) < 1e-5)) return false;
    left.other_side[i] = true;
    return true;
  }
  /// The jump's witness: the signed sine of the angle between T_i and rail i,
  /// sigma_i = T_i . d_perp / (|T_i| |d_perp|) (d_perp: b_i - c_i without its part along s_i;
  /// sigma_i^2 = |T_i x s_i|^2 / (|T_i|^2 |s_i|^2) for T_i in its plane), continuous and
  /// linear in the angle. The band edge lies at |sigma_i| = 1e-6, but only the witness's
  /// derivatives at the located root enter dtau/dp (simulator.hpp), so its level there does
  /// not matter; sin^2 - 1e-12, zero at the edge itself, is 1e-6 of its curvature away from
  /// a double root there, and its central differences at the simulator's step (which turns
  /// T_i by ~3e-5 rad, across the pole) came out 0.1 % wrong.
  double pole_witness(const PlantArgs<ElasticPlant>& a, const Witness& w) const {
    const int i = w.index - kClipSlots;
    const Vec3 t = a.u->segment<3>(3 * i);
    const Rail& rail = s_->geometry.rails[i];
    const Vec3 d = rail.origin - a.frame->attachment[i];
    const Vec3 d_perp = d - (rail.direction.dot(d) / rail.direction.squaredNorm()) * rail.direction;
    return t.dot(d_perp) / (t.norm() * d_perp.norm());
  }

  ElasticInputs inputs(const PlantArgs<ElasticPlant>& a) const { return inputs(a, nullptr); }
  /// The same with the commands at `a` already known (`cmd`: commands(a), or null).
  ElasticInputs inputs(const PlantArgs<ElasticPlant>& a,
                       const std::array<WireCommand, 3>* cmd) const {
    ElasticInputs in;
    if (held_) {  // plant.servos_held: lambda* = lambda(0), L* = L(0), no reference rates
      in.command.head<3>() = a.modes->held_trolley;
      in.winch_held = true;
      in.held_length = a.modes->held_length;
      in.load = *a.load;
      return in;
    }
    in.command = a.held ? a.input->command : command_vector(cmd ? *cmd : commands(a));
    in.trolley_rate_ff = p_.trolley_feedforward ? ff_.rate(a.t) : Vec3::Zero();
    in.load = *a.load;
    return in;
  }

  static ElasticState state(const double* y) {
    return Eigen::Map<const ElasticState>(y);  // y[0..23]: pose, twist, then this slice
  }

  void initial_state(const PlantArgs<ElasticPlant>& a, Modes& m, double* yp) const;

  /// The wires' kinematics at an evaluation, with its R(theta) (bit for bit the same).
  std::array<WireKinematics, 3> kinematics(const PlantArgs<ElasticPlant>& a) const {
    return a.ts ? wire_kinematics(s_->geometry, p_, state(a.y), a.ts->rotation)
                : wire_kinematics(s_->geometry, p_, state(a.y));
  }

  Vec6 wire_wrench(const PlantArgs<ElasticPlant>& a) const {
    const auto w = kinematics(a);
    Vec3 t;
    for (int i = 0; i < 3; ++i) t(i) = a.modes->plant.wire[i] == WireMode::taut ? w[i].force : 0.0;
    return rope_wrench(w, t);
  }

  // --- forward sensitivities (simulator.hpp, docs/tuning.md) ---------------------------------
  /// The sensitivity right-hand side's rows of the body and of this plant (states 0..23) are
  /// exact: ds/dt = f_y s + f_u du, by automatic differentiation along the N directions
  /// (s_j, du_j) at once (elastic_directional), with du_j the directional derivative of the
  /// commands u = (lambda*, t*) along (s_j, e_j). A difference of the whole right-hand side
  /// along s would difference the stiff rope and servo terms (EA/L (l - L), omega_w^2 (L* - L):
  /// differences of metre-sized numbers, times 5e3 N/m and 2.25e4 /s^2), whose rounding divided
  /// by the step swamps the sensitivities (docs/tuning.md, "The elastic plant").
  static constexpr bool kSensitivityJacobian = true;
  /// Where L_1..3 sit in this plant's slice (the sensitivity parameter initial.wire_length.i).
  static constexpr int kLengthState = 6;
  using SensStateVec = ElasticState;
  using SensCommandVec = ElasticCommandVec;
  static constexpr int kSensRows = kElasticStates;
  /// The branch of the commands at the nominal evaluation (the floor t_floor and the travel
  /// clamp are kinks of the right-hand side, which applies them by value: the derivative is
  /// that of the branch taken there).
  struct SensBranch {
    std::array<bool, 3> clamped{}, clipped{}, peak{};
    Vec3 clamp = Vec3::Zero();  ///< the clamped trolley commands (rail ends): constants
    Vec3 side = Vec3::Ones();   ///< the signed tension's sign (its side of the pole)
  };
  SensBranch sensitivity_branch(const PlantArgs<ElasticPlant>& a) const {
    const auto c = commands(a);
    SensBranch b;
    for (int i = 0; i < 3; ++i) {
      b.clamped[i] = c[i].unrealisable();
      b.clipped[i] = c[i].clipped && !c[i].peak_limited;
      b.peak[i] = c[i].peak_limited;
      b.clamp(i) = c[i].trolley;
      b.side(i) = c[i].signed_tension < 0.0 ? -1.0 : 1.0;
    }
    return b;
  }
  /// The commands (lambda*, t*) on a given branch, as smooth functions of the evaluation:
  /// t_i* is t_floor (clipped) or the winch's peak (limited) or the signed tension on the
  /// branch's side of the pole; lambda_i* is the clamp (unrealisable) or the in-plane solve.
  ElasticCommandVec sensitivity_commands(const PlantArgs<ElasticPlant>& a,
                                         const SensBranch& b) const {
    const auto c = commands(a);
    ElasticCommandVec v;
    for (int i = 0; i < 3; ++i) {
      v(i) = b.clamped[i] ? b.clamp(i) : c[i].trolley_unclamped;
      // sign(mu_i) |T_i| with the nominal side of the pole: a perturbed evaluation across it
      // stays on the branch taken
      v(3 + i) = b.peak[i]
                     ? p_.winch_peak_tension
                     : (b.clipped[i] ? p_.t_floor : b.side(i) * std::abs(c[i].signed_tension));
    }
    return v;
  }
  /// f_y dy_k + f_u du_k of the plant's right-hand side (with the body's) at an evaluation,
  /// for n directions.
  void sensitivity_directions(const PlantArgs<ElasticPlant>& a, int n, const ElasticState* dy,
                              const ElasticCommandVec* du, ElasticState* out) const {
    elastic_directional(s_->geometry, s_->body, p_, a.modes->plant, inputs(a), state(a.y), n, dy,
                        du, out);
  }

  void derivatives(const PlantArgs<ElasticPlant>& a, double* yp_dot) const {
    const ElasticState f =
        elastic_rhs(s_->geometry, s_->body, p_, a.modes->plant, inputs(a), state(a.y));
    for (int k = 0; k < kStates; ++k) yp_dot[k] = f(elastic_index::trolley + k);
  }

  void declare_witnesses(const Modes& m, WitnessSet& ws) const;
  void witness_values(const PlantArgs<ElasticPlant>& a, double* g) const;
  bool on_witness(const PlantArgs<ElasticPlant>& a, const Witness& w, int root_sign, Modes& m,
                  double* yp, EventLog& events) const;
  bool on_restart(const PlantArgs<ElasticPlant>& a, Modes& m, double* yp, EventLog& events) const;
  /// Whether the run must end (a winch wound in to kMinWireLength), and why. With the
  /// tension commands at their floor that happens when the body reaches the rail (l_i -> 0).
  bool stop_reason(const Modes& m, std::string& why) const;

  /// The wires as they are: actual tension (>= 0), trolley, wire length.
  std::array<WireState, 3> wires(const PlantArgs<ElasticPlant>& a) const {
    const auto w = kinematics(a);
    std::array<WireState, 3> out;
    for (int i = 0; i < 3; ++i) {
      out[i].tension = w[i].tension;
      out[i].signed_tension = w[i].tension;
      out[i].trolley = a.y[elastic_index::trolley + i];
      out[i].length = w[i].length;
    }
    return out;
  }

  int channels(const ChannelSpec*& specs) const;
  void record(const PlantArgs<ElasticPlant>& a, double* out) const;
  void absolute_tolerances(double atol, double* yp_atol) const;
  void stop_times(double horizon, std::vector<double>& t) const {
    if (p_.trolley_feedforward && s_->reference.duration < horizon)
      t.push_back(s_->reference.duration);  // lambda_dot^ff jumps at T_f (MODEL.md §10)
  }

  void observe(const PlantArgs<ElasticPlant>& a, Observation where, Report& r) const;
  void finish(const Report& r, RunSummary& sum) const;

  /// The whole system's df/dy (column-major n x n): the plant and body block exact
  /// (elastic_jacobian, automatic differentiation); the controller's dependence on the body
  /// state and the estimates (continuous controllers only: a sampled one holds its commands)
  /// by forward differences of the commands and of the estimates' rates (docs/model.md).
  template <class Loop>
  void jacobian(const Loop& loop, const typename Loop::Context& c, double t, const double* y,
                double* jac) const {
    const int n = loop.state_size();
    const Evaluation ev = loop.evaluate(c, t, y, true);
    const PlantArgs<ElasticPlant> a = loop.plant_args(c, ev, t, y, true);
    const ElasticInputs in = inputs(a);
    ElasticJacobian dfdy;
    ElasticCommandJacobian dfdu;
    elastic_jacobian(s_->geometry, s_->body, p_, a.modes->plant, in, state(y), dfdy, dfdu);
    for (int k = 0; k < n * n; ++k) jac[k] = 0.0;
    for (int col = 0; col < kElasticStates; ++col)
      for (int row = 0; row < kElasticStates; ++row) jac[row + col * n] = dfdy(row, col);
    if (loop.sampled()) return;
    // Controller block: columns of the body state (0..11) and of the estimates (24..n-1).
    // The estimates' rows are d(p_hat_dot)/dy. ClosedLoop::rhs writes ydot[24 + a] =
    // ev.ctrl.p_hat_dot(a) from evaluate(), and on this plant evaluate() computes the same
    // controller output with or without `with_tensions` (kCommandsInRhs): the rates are read
    // from the evaluations the commands need anyway, not from a second right-hand side per
    // column (the same numbers, bit for bit; 30 fewer right-hand sides per Jacobian).
    // The perturbed state, on the stack: the plant's states and at most kMaxParameters
    // estimates (the Jacobian allocates nothing, test RigRhsAllocation).
    std::array<double, kElasticStates + kMaxParameters> yy;
    if (n > static_cast<int>(yy.size()))
      throw std::logic_error("elastic Jacobian: more states than the plant and the estimates");
    std::copy(y, y + n, yy.begin());
    const bool estimates = n > kElasticStates;
    if (estimates && ev.ctrl.p_hat_dot.size() != n - kElasticStates)
      throw std::logic_error("elastic Jacobian: estimates do not follow the plant's states");
    // An estimate's column changes only the controller's output: its evaluations share ev's
    // tracking state, frame and wire factorisation (evaluate_at_estimates, the same bits).
    // (Factorised only when there are estimates: the robust rig without adapted groups has none.)
    std::optional<WireSolver> wires;
    if (estimates) wires.emplace(loop.wire_solver(ev));
    for (int col = 0; col < n; ++col) {
      if (col >= 12 && col < kElasticStates) continue;
      const double h = 1e-7 * std::max(1.0, std::abs(y[col]));
      yy[col] = y[col] + h;
      const Evaluation ep = col >= kElasticStates
                                ? loop.evaluate_at_estimates(c, ev, *wires, yy.data())
                                : loop.evaluate(c, t, yy.data(), true);
      const ElasticInputs ip = inputs(loop.plant_args(c, ep, t, yy.data(), true));
      const ElasticCommandVec dcmd = (ip.command - in.command) / h;
      const ElasticState add = dfdu * dcmd;
      for (int row = 0; row < kElasticStates; ++row) jac[row + col * n] += add(row);
      if (estimates) {
        for (int row = kElasticStates; row < n; ++row)
          jac[row + col * n] =
              (ep.ctrl.p_hat_dot(row - kElasticStates) - ev.ctrl.p_hat_dot(row - kElasticStates)) /
              h;
      }
      // the body rows also depend on the estimates only through the commands (done above)
      yy[col] = y[col];
    }
  }

 private:
  const Scenario* s_;
  ElasticParams p_;
  bool held_ = false;  ///< plant.servos_held: the controller's commands reach no actuator
  TrolleyFeedforward ff_;
};

}  // namespace wiresim
