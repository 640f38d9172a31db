// A fully resolved scenario: everything one simulation run needs, in SI units.
// Study files (TOML) are parsed into this by the study loader (study.hpp); the model, the
// controllers and the integrator read it and nothing else.
#pragma once

#include <array>
#include <string>

#include "wiresim/dynamics.hpp"
#include "wiresim/elastic.hpp"
#include "wiresim/geometry.hpp"
#include "wiresim/loads.hpp"
#include "wiresim/regressor.hpp"
#include "wiresim/trajectory.hpp"
#include "wiresim/types.hpp"

namespace wiresim {

enum class ControllerKind { adaptive, robust };

/// How the robust term k o sgn(s) is realised (MODEL.md §7).
enum class SwitchRealisation {
  filippov,        ///< ideal sgn with sliding modes (equivalent control)
  boundary_layer,  ///< sat(s / phi)
  sampled,         ///< sampled-data controller at sample_rate with zero-order hold of u
};

/// The sampled controller's computation delay (docs/model.md, "The sampled controller on the
/// rig"): none (u_k computed from the measurement at t_k is applied from t_k) or one sample
/// (applied from t_{k+1}; during [t_k, t_{k+1}) the plant holds u_{k-1}, and u_{-1} = u_0).
enum class ComputationDelay { none, one_sample };

/// The switching function the sampled controller evaluates at each sample (issue 12,
/// `controller.sample_switching`, docs/study-format.md): sgn(s_k) (the default, what
/// sgn = "sampled" always meant) or the boundary layer sat(s_k / phi), so that a sampled robust
/// controller can use phi. The sample rate is `controller.sample_rate` either way.
enum class SampleSwitching { sgn, boundary_layer };

/// A value per parameter group (mass, force, torque, inertia); force and torque are per axis.
struct GroupValues {
  double mass = 0.0;
  Vec3 force = Vec3::Zero();
  Vec3 torque = Vec3::Zero();
  double inertia = 0.0;
};

/// How the robust nominals p_bar_R and bounds P are set (MODEL.md §6).
enum class RobustBoundsSource {
  envelope,   ///< mass from `bound.mass`; force and torque from the load envelope (loads.hpp)
  explicit_,  ///< exactly the study's `nominal` and `bound` tables
};

struct ControllerSpec {
  ControllerKind kind = ControllerKind::adaptive;
  ParameterLayout layout = ParameterLayout::paper18;
  SwitchRealisation realisation = SwitchRealisation::filippov;
  Vec6 lambda = Vec6::Constant(10.0);                             ///< Lambda, 1/s
  Vec6 kd = (Vec6() << 2000, 2000, 2000, 50, 50, 50).finished();  ///< K_D: N s/m, N m s/rad
  Vec6 eta = (Vec6() << 5, 5, 5, 1, 1, 1).finished();             ///< eta: N, N m
  Vec6 boundary_layer = Vec6::Constant(0.01);  ///< phi: m/s (position), rad/s (attitude)
  double sample_rate = 1000.0;                 ///< f_c, Hz (sampled realisation)
  /// Sampled realisation: the switching function at the samples (sgn(s_k) or sat(s_k / phi)).
  SampleSwitching sample_switching = SampleSwitching::sgn;
  /// Sampled realisation only (docs/model.md, "The sampled controller on the rig").
  ComputationDelay computation_delay = ComputationDelay::none;
  /// Standard deviations of the measurement noise the sampled controller reads: on the pose q
  /// (m for x, y, z; rad for roll, pitch, yaw) and on the twist nu = (v, omega) (m/s, rad/s).
  /// Zero-mean normal, independent per sample k and component, keyed on (noise_seed,
  /// noise_stream, k, component) (sampling.hpp, measurement_noise).
  Vec6 noise_pose = Vec6::Zero();
  Vec6 noise_twist = Vec6::Zero();
  long noise_seed = 0;
  /// The run's noise stream: the Monte Carlo sample index j (0 outside Monte Carlo), set by
  /// the loader, so the runs of one sample share their noise at every sweep point.
  long noise_stream = 0;
  /// Gamma^{-1} per group (mass, force, torque, inertia).
  GroupValues adaptation_rate{1e3, Vec3::Constant(1e5), Vec3::Constant(2e3), 10.0};
  /// Initial estimates: mass (kg, every mass entry), force (N), torque (N m) and the J0
  /// estimate as a fraction of the true J0 (`inertia`).
  GroupValues initial_estimate{8.0, Vec3(25, 0, 1050), Vec3(25, 0, 0), 0.5};
  /// Groups held robustly (not adapted) by the robust controller; the rest are adapted.
  std::array<bool, 4> robust_groups{true, true, true, false};
  RobustBoundsSource bounds_source = RobustBoundsSource::explicit_;
  GroupValues nominal{8.0, Vec3(25, 0, 1050), Vec3(25, 0, 0), 0.0};
  GroupValues bound{3.0, Vec3(225, 25, 350), Vec3(225, 25, 25), 0.0};
  /// Smooth bound sqrt(y^2 + eps^2) >= |y| used for |Y_R,ij| in k_i (MODEL.md §7 kinks);
  /// 0 uses |y| itself.
  double gain_smoothing = 1e-3;
  /// Projection of p_hat onto the physical box (sampled realisation): mass in
  /// [mass_min, mass_max], each J0 entry within inertia_scale_max * max(diag J0_true)...
  bool projection = false;
  bool projection_set = false;  ///< whether the study set `projection` (else the default applies)
  double projection_mass_min = 0.1;
  double projection_mass_max = 1000.0;
  double projection_inertia_max = 1.0;  ///< |J0_ij| bound, kg m^2; diagonal kept >= 1e-6 max J0
  double sliding_stabilisation = 20.0;  ///< alpha, 1/s: ds_S/dt = -alpha s_S while sliding
};

/// The integrator of a run (docs/performance.md): CVODE's BDF or Adams, ARKODE's explicit
/// Dormand-Prince 5(4) (erk) or implicit DIRK (dirk). `automatic` (the default) is erk for a
/// sampled-data controller (a one-step method reset at every sample, issue 11) and bdf for
/// every other realisation; effective_method() resolves it.
enum class IntegratorMethod { automatic, bdf, adams, erk, dirk };

/// The dense linear solver of CVODE's Newton iterations (bdf, adams; docs/performance.md):
/// SUNDIALS' own (SUNLinSol_Dense) or Eigen's partial-pivoting LU behind the same interface.
/// `automatic` (the default) is eigen on the elastic plant (about 4x fewer instructions for its
/// 42 x 42 systems) and sundials on the ideal plant (its results are pinned bit for bit by the
/// golden files); effective_linear_solver() resolves it. `schur`: the adapted estimates, the
/// state's last block, eliminated first (their rates do not read them, so their block of M is
/// the identity) and SUNDIALS' dense LU on the Schur complement of the rest
/// (IntegratorOptions::unit_block; docs/performance.md, "Seventh session").
enum class LinearSolverKind { automatic, sundials, eigen, schur };

struct SolverSpec {
  IntegratorMethod method = IntegratorMethod::automatic;
  LinearSolverKind linear_solver = LinearSolverKind::automatic;
  /// How the closed loop solves B u = [w; 0] and cond(B) (WireSolveKind, geometry.hpp).
  WireSolveKind wire_solve = WireSolveKind::reduced;
  /// ARKODE's dense-output degree (IntegratorOptions::hermite_degree): -1 (auto) is 3 for erk
  /// (cubic Hermite from y and f at the step's ends: no extra right-hand side; issue 11,
  /// docs/performance.md) and ARKODE's default for dirk; 5 is ARKODE's default for erk's
  /// Dormand-Prince. Not a study key.
  int hermite_degree = -1;
  /// CVODE's tuning (IntegratorOptions; 0: CVODE's default). Not study keys.
  int max_order = 0;
  long lsetup_frequency = 0;
  long jac_eval_frequency = 0;
  double nonlin_conv_coef = 0.0;
  /// Difference-quotient Jacobians even where the plant has an exact one (the work-precision
  /// diagrams' "BDF, difference quotients"). Not a study key.
  bool difference_quotient_jacobian = false;
  double rtol = 1e-6;
  double atol = 1e-9;
  double horizon = 10.0;    ///< s
  long max_steps = 500000;  ///< integrator steps allowed in one run (CV_TOO_MUCH_WORK past it)
  double max_step = 0.0;    ///< s, 0 = no limit
  int max_events_at_instant = 20;   ///< restarts allowed at one instant before a chattering error
  double sliding_tolerance = 1e-8;  ///< |s_i| below which a component is tested for sliding
  bool sliding = true;              ///< Filippov sliding on (off: plain switching, chatters)
  double chattering_window = 0.05;  ///< s; more than chattering_events events in it is chattering
  int chattering_events = 200;
  /// The solvers' vector and matrix operations and the dense LU compiled with the engine
  /// (sundials_fast.hpp: the same arithmetic, the same bits) instead of the SUNDIALS library's
  /// (unoptimised in Debian's build). Not a
  /// study key: false only for the test that compares the two (docs/performance.md).
  bool fast_kernels = true;
};

/// Names of the time-series channels a run can store (results.hpp describes each).
inline constexpr std::array<const char*, 13> kChannelNames{
    "t",       "q",       "q_d",    "e",     "s", "p_hat", "u",
    "tension", "trolley", "length", "sigma", "k", "cond_B"};
/// The compact set sweeps store by default: t, e, tension, trolley.
inline constexpr unsigned kSweepChannels = 1u << 0 | 1u << 3 | 1u << 7 | 1u << 8;

struct OutputSpec {
  double interval = 0.01;  ///< stored time-series grid, s (a multiple of the 1 ms metric grid)
  unsigned channels = (1u << kChannelNames.size()) - 1;  ///< bit i: store kChannelNames[i]
};

/// Initial state: pose and twist; by default at rest on the reference start.
struct InitialState {
  Vec6 pose_offset = Vec6::Zero();  ///< q(0) - q_d(0): m, rad
  Vec6 twist = Vec6::Zero();        ///< nu(0) = (v, omega): m/s, rad/s
};

/// Which plant the run simulates (MODEL.md §10): the ideal one of §3-4 (the default) or the
/// physical rig (elastic one-way wires, trolley and winch servos, rail-end stops).
enum class PlantKind { ideal, elastic };

struct PlantSpec {
  PlantKind kind = PlantKind::ideal;
  ElasticParams elastic;  ///< used by the elastic plant (defaults of §10)
  /// Elastic plant, "no control" (MODEL.md §10 test 2; docs/model.md, "Servos held"): the
  /// trolley and winch servos hold the plant's initial state, lambda_i* = lambda_i(0),
  /// L_i* = L_i(0), with no reference rates (lambda_dot^ff = L_dot^ref = 0). The controller
  /// still runs, but its commands reach no actuator.
  bool servos_held = false;
  /// Elastic plant: L_i(0) = l_i(0) + initial_slack_i (m; negative: a stretched wire) instead of
  /// the length L_i*(0) of the controller's first tension command. Set by plant.initial_slack.
  bool initial_slack_set = false;
  Vec3 initial_slack = Vec3::Zero();
};

struct Scenario {
  std::string name = "paper";
  Geometry geometry;
  Body body;
  ReferenceSpec reference;
  LoadSpec loads;
  ControllerSpec controller;
  SolverSpec solver;
  OutputSpec output;
  InitialState initial;
  PlantSpec plant;
  double pitch_guard = 80.0 * 3.14159265358979323846 / 180.0;  ///< rad, refuse |pitch| >= this
};

/// The paper's scenario (MODEL.md §9) with the default rail layout: the embedded default.
Scenario paper_scenario();

/// The physical rig of MODEL.md §11 (elastic plant, harmonic load, §11's gains) under the given
/// controller; studies/rig.toml is the same scenario as a study file.
Scenario rig_scenario(ControllerKind kind = ControllerKind::adaptive,
                      SwitchRealisation realisation = SwitchRealisation::boundary_layer);

/// The rail layout of MODEL.md §9 (also data/paper_rails.toml).
Geometry paper_geometry();

/// The integrator a run of `s` uses: solver.method, with `automatic` resolved to erk for a
/// sampled-data controller (controller.sgn = "sampled", either law) and bdf otherwise
/// (docs/performance.md, the work-precision diagrams).
inline IntegratorMethod effective_method(const Scenario& s) {
  if (s.solver.method != IntegratorMethod::automatic) return s.solver.method;
  return s.controller.realisation == SwitchRealisation::sampled ? IntegratorMethod::erk
                                                                : IntegratorMethod::bdf;
}

/// The Newton systems' linear solver of a run of `s`: solver.linear_solver, with `automatic`
/// resolved to eigen on the elastic plant and sundials on the ideal one.
inline LinearSolverKind effective_linear_solver(const Scenario& s) {
  if (s.solver.linear_solver != LinearSolverKind::automatic) return s.solver.linear_solver;
  return s.plant.kind == PlantKind::elastic ? LinearSolverKind::eigen : LinearSolverKind::sundials;
}

}  // namespace wiresim
