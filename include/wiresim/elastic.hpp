// The physical plant of MODEL.md §10: elastic one-way wires (Kelvin-Voigt ropes), trolley and
// winch servos with feedforwards, rail-end stops and optional actuator limits. Pure functions
// of state and parameters (Eigen only, fixed-size types, no allocation).
//
// Plant state (24 entries, ElasticState): x, theta, v, omega (the body, as on the ideal plant),
// then per wire the trolley position lambda_i and speed lambda_dot_i, and the unstretched wire
// length L_i (paid out by the winch) and its rate L_dot_i. The controller's adapted estimates
// are not part of it: they belong to the controller.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

#include "wiresim/dynamics.hpp"
#include "wiresim/geometry.hpp"
#include "wiresim/regressor.hpp"
#include "wiresim/trajectory.hpp"
#include "wiresim/types.hpp"

namespace wiresim {

/// An optional limit that is off (study files spell it 0: no limit).
inline constexpr double kNoLimit = 0.0;
inline bool has_limit(double limit) { return limit > 0.0; }

/// Parameters of the physical plant (MODEL.md §10; defaults are §10's, used unchanged by §11).
struct ElasticParams {
  Vec3 ea = Vec3::Constant(1.0e4);        ///< EA_i, N (a series-elastic drive)
  Vec3 beta = Vec3::Constant(2e-3);       ///< beta_i, s (stiffness-proportional damping)
  double t_floor = 20.0;                  ///< N, pretension floor of the tension command
  double omega_t = 60.0;                  ///< rad/s, trolley servo bandwidth
  double omega_w = 150.0;                 ///< rad/s, winch servo bandwidth
  double zeta = 0.9;                      ///< servo damping ratio (both servos)
  bool trolley_feedforward = true;        ///< lambda_dot^ff in the trolley servo
  bool winch_feedforward = true;          ///< L_dot^ref in the winch servo
  double trolley_speed_limit = kNoLimit;  ///< m/s, |lambda_dot| <= this (0: none)
  double trolley_accel_limit = kNoLimit;  ///< m/s^2, |lambda_ddot| <= this (0: none)
  double winch_peak_tension = kNoLimit;   ///< N, t_i* <= this (0: none)
};

// ---------------------------------------------------------------------------------------------
// State layout
// ---------------------------------------------------------------------------------------------

inline constexpr int kElasticStates = 24;
using ElasticState = Eigen::Matrix<double, kElasticStates, 1>;
using ElasticJacobian = Eigen::Matrix<double, kElasticStates, kElasticStates>;
/// Commands the plant reads: lambda_i* (entries 0-2, clamped to the travel) and t_i* (3-5).
inline constexpr int kElasticCommands = 6;
using ElasticCommandVec = Eigen::Matrix<double, kElasticCommands, 1>;
using ElasticCommandJacobian = Eigen::Matrix<double, kElasticStates, kElasticCommands>;

namespace elastic_index {
inline constexpr int position = 0;       ///< x, m
inline constexpr int attitude = 3;       ///< theta (roll, pitch, yaw), rad
inline constexpr int velocity = 6;       ///< v, m/s
inline constexpr int omega = 9;          ///< omega (world frame), rad/s
inline constexpr int trolley = 12;       ///< lambda_i, m
inline constexpr int trolley_rate = 15;  ///< lambda_dot_i, m/s
inline constexpr int length = 18;        ///< L_i, m
inline constexpr int length_rate = 21;   ///< L_dot_i, m/s
}  // namespace elastic_index

// ---------------------------------------------------------------------------------------------
// Modes (frozen between events, so that the right-hand side is smooth)
// ---------------------------------------------------------------------------------------------

/// Taut: e_i > 0 and f_i > 0, t_i = f_i. Slack: anything else, t_i = 0 (MODEL.md §10).
enum class WireMode : std::uint8_t { taut, slack };

/// Trolley modes. `free`: the servo drives the trolley. `stop_min`/`stop_max`: at a rail end,
/// lambda_dot = 0 while the servo pushes into the stop (one-dimensional complementarity).
/// `speed_min`/`speed_max`: at -v_max / +v_max, lambda_ddot = 0 while the servo pushes further.
/// `accel_min`/`accel_max`: lambda_ddot = -a_max / +a_max while the servo asks for more.
enum class TrolleyMode : std::uint8_t {
  free,
  stop_min,
  stop_max,
  speed_min,
  speed_max,
  accel_min,
  accel_max
};

struct ElasticModes {
  std::array<WireMode, 3> wire{WireMode::taut, WireMode::taut, WireMode::taut};
  std::array<TrolleyMode, 3> trolley{TrolleyMode::free, TrolleyMode::free, TrolleyMode::free};
};

// ---------------------------------------------------------------------------------------------
// Wires: kinematics and the Kelvin-Voigt rope
// ---------------------------------------------------------------------------------------------

/// One wire at one plant state (MODEL.md §10, "Wires").
struct WireKinematics {
  Vec3 lever = Vec3::Zero();      ///< r_i = R rho_i
  Vec3 trolley = Vec3::Zero();    ///< a_i = b_i + lambda_i s_i
  Vec3 direction = Vec3::Zero();  ///< n_hat_i = d_i / l_i (body towards trolley)
  double length = 0.0;            ///< l_i = |a_i - c_i|, m
  double length_rate = 0.0;       ///< l_dot_i = n_hat_i . (lambda_dot_i s_i - v - omega x r_i)
  double stretch = 0.0;           ///< e_i = l_i - L_i, m
  double force = 0.0;             ///< f_i = (EA_i/L_i)(e_i + beta_i (l_dot_i - L_dot_i)), N
  double tension = 0.0;           ///< t_i = f_i if e_i > 0 and f_i > 0, else 0
  bool taut() const { return tension > 0.0; }
};

std::array<WireKinematics, 3> wire_kinematics(const Geometry& geometry, const ElasticParams& p,
                                              const ElasticState& y);
/// The same with R(theta) of y's attitude given: `rotation` must be rotation_matrix of
/// y.segment<3>(3) (an evaluation's TrackingState::rotation is), so that the result is the
/// same bit for bit without three more sincos.
std::array<WireKinematics, 3> wire_kinematics(const Geometry& geometry, const ElasticParams& p,
                                              const ElasticState& y, const Mat3& rotation);

/// The rope law t = f if e > 0 and f > 0, else 0: never negative.
inline double rope_tension(double stretch, double force) {
  return stretch > 0.0 && force > 0.0 ? force : 0.0;
}

/// The mode the physical rope law puts a wire in (taut iff e > 0 and f > 0).
inline WireMode physical_wire_mode(const WireKinematics& k) {
  return k.stretch > 0.0 && k.force > 0.0 ? WireMode::taut : WireMode::slack;
}

/// The wrench [sum t_i n_hat_i; sum r_i x t_i n_hat_i] of the given wire tensions.
Vec6 rope_wrench(const std::array<WireKinematics, 3>& wires, const Vec3& tensions);

// ---------------------------------------------------------------------------------------------
// Actuator commands from the controller's tension vectors (MODEL.md §10, "Actuators")
// ---------------------------------------------------------------------------------------------

/// One wire's commands, from T_i at the measured pose.
struct WireCommand {
  double trolley_unclamped = 0.0;  ///< lambda_i* of §4's in-plane solve (NaN when parallel)
  double trolley = 0.0;            ///< lambda_i* clamped to [lambda_min, lambda_max]
  double signed_tension = 0.0;     ///< sign(mu_i) |T_i|
  double tension = 0.0;            ///< t_i* = min(t_peak, max(t_floor, signed tension))
  bool clipped = false;            ///< the floor t_floor was applied
  bool peak_limited = false;       ///< the winch's peak tension was applied
  bool parallel = false;           ///< T_i (numerically) along the rail: no intersection
  bool clamped = false;            ///< lambda_i* lay beyond the travel (or parallel)
  /// Witnesses, polynomial in T_i (no pole) over a positive normaliser, in m:
  /// `pulling` = T_i . d_perp / (|T_i| |s_i|^2), the numerator of mu_i cross-multiplied
  ///   (d_perp: b_i - c_i without its component along s_i):
  ///   changes sign exactly where T_i turns parallel to the rail (mu_i's pole).
  /// `travel_min` = (N_lambda - lambda_min D) / (|T|^2 |s|^2), `travel_max` = (lambda_max D -
  ///   N_lambda) / (|T|^2 |s|^2), with lambda* = N_lambda / D and D = |T x s|^2 >= 0: both are
  ///   >= 0 exactly when lambda* lies within the travel, and neither passes through a pole.
  double pulling = 0.0;
  double travel_min = 0.0;
  double travel_max = 0.0;
  bool unrealisable() const { return parallel || clamped; }
};

/// Commands for the three wires from u = [T1; T2; T3], with the wire frame at the measured pose.
std::array<WireCommand, 3> actuator_commands(const Geometry& geometry, const WireFrame& frame,
                                             const Vec9& u, const ElasticParams& p);

/// The unrealisable witness of one wire: min(travel_min, travel_max) (negative: lambda* beyond
/// the travel, or T_i parallel to the rail, where it is -|N_lambda|/(|T|^2|s|^2) <= 0).
inline double unrealisable_witness(const WireCommand& c) {
  return c.travel_min < c.travel_max ? c.travel_min : c.travel_max;
}

/// The plant's command vector (lambda_1..3*, t_1..3*).
ElasticCommandVec command_vector(const std::array<WireCommand, 3>& c);

/// Winch length command L_i* = l_i EA_i / (EA_i + t_i*) (the length that gives t_i* now).
inline double winch_length_command(double length, double ea, double tension_command) {
  return length * ea / (ea + tension_command);
}

/// Servo accelerations (MODEL.md §10): lambda_ddot = w_t^2 (lambda* - lambda) +
/// 2 zeta w_t (lambda_dot^ff - lambda_dot), and the winch's with w_w and L_dot^ref.
inline double servo_acceleration(double omega, double zeta, double target, double position,
                                 double rate_ref, double rate) {
  return omega * omega * (target - position) + 2.0 * zeta * omega * (rate_ref - rate);
}

// ---------------------------------------------------------------------------------------------
// Right-hand side, Jacobian, energy
// ---------------------------------------------------------------------------------------------

/// Inputs of the plant's right-hand side that are functions of time only (or held).
struct ElasticInputs {
  ElasticCommandVec command = ElasticCommandVec::Zero();  ///< lambda*, t*
  Vec3 trolley_rate_ff = Vec3::Zero();  ///< lambda_dot^ff(t) (used when the feedforward is on)
  Wrench load;                          ///< f_d, tau_d at t
  /// Winch held (tests, "servos held" linearisation): L_i* = held_length_i and L_dot^ref = 0
  /// instead of the tension command's L_i* = l_i EA_i/(EA_i + t_i*).
  bool winch_held = false;
  Vec3 held_length = Vec3::Zero();
};

/// dy/dt of the plant in the given modes (MODEL.md §3 with rope tensions, §10 servos).
/// In mode `taut` the wire carries t_i = f_i (the smooth branch; f_i may dip below 0 between a
/// crossing and its located event), in `slack` t_i = 0.
ElasticState elastic_rhs(const Geometry& geometry, const Body& body, const ElasticParams& p,
                         const ElasticModes& modes, const ElasticInputs& in, const ElasticState& y);

/// Exact Jacobians of elastic_rhs (forward-mode automatic differentiation, Eigen's
/// AutoDiffScalar with a fixed-size derivative: exact to rounding, no allocation):
/// d(dy/dt)/dy and d(dy/dt)/d(command). For a controller that holds its commands (sampled)
/// the first is the whole Jacobian; for a continuous one add d/dcommand * dcommand/dy.
void elastic_jacobian(const Geometry& geometry, const Body& body, const ElasticParams& p,
                      const ElasticModes& modes, const ElasticInputs& in, const ElasticState& y,
                      ElasticJacobian& dfdy, ElasticCommandJacobian& dfdu);

/// Directional derivatives of elastic_rhs for n directions (dy_k, du_k) at once:
/// out_k = d(dy/dt)/dy dy_k + d(dy/dt)/d(command) du_k (forward-mode automatic
/// differentiation with a fixed-size derivative of 4 or 8 directions per pass, as
/// elastic_jacobian's 30; no allocation). The forward sensitivities' exact rows (simulator.hpp).
void elastic_directional(const Geometry& geometry, const Body& body, const ElasticParams& p,
                         const ElasticModes& modes, const ElasticInputs& in,
                         const ElasticState& y, int n, const ElasticState* dy,
                         const ElasticCommandVec* du, ElasticState* out);

/// Total energy (MODEL.md §10 test 2): kinetic 1/2 m v^2 + 1/2 omega^T J omega, gravity
/// -m g . x (z down), and the ropes' elastic 1/2 (EA_i/L_i) e_i^2 for e_i > 0. Trolleys and
/// winches are servo-driven, not masses of the model: they carry no energy term.
double elastic_energy(const Geometry& geometry, const Body& body, const ElasticParams& p,
                      const ElasticState& y);

// ---------------------------------------------------------------------------------------------
// Events (witnesses; each is oriented so that its event is a crossing of 0)
// ---------------------------------------------------------------------------------------------

/// Per wire: the stretch e_i (m) and the force scaled to metres, f_i L_i / EA_i =
/// e_i + beta_i (l_dot_i - L_dot_i). Taut -> slack where either falls through 0; slack -> taut
/// where one rises through 0 with the other positive.
struct WireWitness {
  double stretch = 0.0;
  double force = 0.0;
};
std::array<WireWitness, 3> wire_witnesses(const Geometry& geometry, const ElasticParams& p,
                                          const ElasticState& y);
/// The same from the wires' kinematics at y.
std::array<WireWitness, 3> wire_witnesses(const std::array<WireKinematics, 3>& wires,
                                          const ElasticParams& p, const ElasticState& y);

/// Trolley witnesses in its current mode, each with its event where it falls through 0; an
/// entry that does not apply in the mode is +1. [0] lambda - lambda_min, [1] lambda_max -
/// lambda (arrivals), [2] v_max + lambda_dot, [3] v_max - lambda_dot (speed limit), [4] a_max +
/// a_servo, [5] a_max - a_servo (acceleration limit), [6] the mode's own exit: at a stop or a
/// limit, how far the servo still pushes into it (leave where it falls through 0).
using TrolleyWitness = std::array<double, 7>;
TrolleyWitness trolley_witness(TrolleyMode mode, const Rail& rail, const ElasticParams& p,
                               double lambda, double lambda_dot, double servo_accel);

/// The trolley servo acceleration of wire i at state y (before any stop or limit).
double trolley_servo_acceleration(const ElasticParams& p, const ElasticInputs& in,
                                  const ElasticState& y, int i);

/// A trolley's mode after an event, with its consistent state.
struct TrolleyDecision {
  TrolleyMode mode = TrolleyMode::free;
  double lambda = 0.0;      ///< projected onto the stop when there
  double lambda_dot = 0.0;  ///< 0 at a stop (plastic arrival), +-v_max at a speed limit
};

/// The complementarity decision at an event (MODEL.md §10 "Rail ends"). At a rail end (within
/// `tol`, m) and moving into it, the trolley arrives plastically (lambda_dot = 0: the drive
/// stops at its end) and stays while the servo, evaluated there at rest, pushes into the stop;
/// at a speed limit (within tol * omega_t) with the servo pushing beyond it: that limit; with
/// |a_servo| above the acceleration limit: that limit; else free. `command` is lambda_i*,
/// `rate_ff` lambda_dot_i^ff (ignored when the feedforward is off).
TrolleyDecision decide_trolley_mode(const Rail& rail, const ElasticParams& p, double lambda,
                                    double lambda_dot, double command, double rate_ff, double tol);

// ---------------------------------------------------------------------------------------------
// Trolley feedforward lambda^ff(t) (MODEL.md §10)
// ---------------------------------------------------------------------------------------------

/// lambda_i^ff(t): the trolley positions of §4's in-plane solve along the reference, with the
/// wrench the controller commands there with its initial parameters (w = Y(q_d, nu_d, nu_d,
/// nu_d_dot) p_0, i.e. s = 0, so the robust term vanishes). Tabulated at construction on a
/// uniform grid over [0, T_f] and interpolated by cubic Hermite; node derivatives by
/// fourth-order finite differences of the node values (one-sided at 0 and T_f, so nothing
/// crosses the ends). After T_f the reference is held: lambda^ff is constant and its rate 0
/// (the rate jumps there, since lambda^ff depends on the reference acceleration, whose rate
/// (the jerk) drops to 0 at T_f: stop the integrator at T_f).
class TrolleyFeedforward {
 public:
  TrolleyFeedforward() = default;
  /// `nodes` intervals over [0, T_f]. Throws std::domain_error where B is singular or a wire's
  /// tension vector is degenerate along the reference. The table is a function of the
  /// arguments alone: the runs of a process with the same ones share it (elastic.cpp; the
  /// same numbers as a table of their own).
  TrolleyFeedforward(const Geometry& geometry, const ReferenceSpec& reference,
                     ParameterLayout layout, const ParamVec& p0, int nodes = 800);
  Vec3 value(double t) const;
  Vec3 rate(double t) const;
  /// The in-plane solve along the reference, evaluated directly (what the table samples).
  static Vec3 evaluate(const Geometry& geometry, const ReferenceSpec& reference,
                       ParameterLayout layout, const ParamVec& p0, double t);

 private:
  struct Table {
    std::vector<Vec3> value;  ///< lambda^ff at the nodes
    std::vector<Vec3> slope;  ///< d lambda^ff / dt at the nodes
  };
  static std::shared_ptr<const Table> make_table(const Geometry& geometry,
                                                 const ReferenceSpec& reference,
                                                 ParameterLayout layout, const ParamVec& p0,
                                                 int n);
  double tf_ = 0.0, h_ = 1.0;
  int n_ = 0;
  std::shared_ptr<const Table> table_;  ///< immutable once made (allocated at construction)
};

// ---------------------------------------------------------------------------------------------
// Closed forms for tests
// ---------------------------------------------------------------------------------------------

/// The rig of MODEL.md §11: rails (origin, direction, travel) and attachments, as given there.
Geometry rig_geometry();

/// A body released from rest, not rotating, with every wire slack, falls on
/// c_i(t) = c_i(0) + g t^2 / 2. With the trolley at rest and d0 = a_i - c_i(0), wire i turns
/// taut (l_i = L_i) at t = sqrt(2u/g), u = d0_z + sqrt(d0_z^2 - |d0|^2 + L_i^2) (z down, so
/// d0_z < 0 for a trolley above the attachment). Requires |d0| < L_i.
double free_fall_taut_time(const Vec3& d0, double unstretched_length, double g = 9.81);

}  // namespace wiresim
