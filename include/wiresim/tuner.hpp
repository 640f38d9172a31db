// Offline gain tuning (issue 5): fit controller gains x to minimise the weighted, time-sampled
// tracking errors and penalties of a set of training scenarios, with Ceres Solver.
//
//   minimise  F(x) = sum over scenarios j of 1/2 |r_j(x)|^2,   lower <= x <= upper
//
// r_j are the residuals of scenario j's closed-loop run (tuner.cpp: `score_run`). x holds one
// entry per decision variable: the gain itself, or log(gain) when the variable says `log`.
// The Jacobian dr/dx is either Ceres' central difference (`tune.gradient = "central"`, the
// default; docs/tuning.md explains the choice of step and integrator tolerance) or exact, from
// CVODES forward sensitivities (`"sensitivities"`: an analytic ceres::CostFunction, the smooth
// realisations only).
//
// Data flow: tuning file -> TuneSpec (training and validation studies, variables, objective)
// -> tune() (Ceres) -> TuneReport -> text, TOML fragment, HDF5.
#pragma once

#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "wiresim/fields.hpp"
#include "wiresim/results.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/study.hpp"

namespace wiresim {

struct SensitivityResult;  // simulator.hpp: a run with forward sensitivities

/// One decision variable: a gain key of the study schema and its bounds.
struct TuneVariable {
  std::string key;     ///< "controller.kd.position"
  double lower = 0.0;  ///< bounds on the gain itself (not its log)
  double upper = 0.0;
  bool log = false;    ///< optimise log(gain): the gain stays positive, steps are relative
  double start = 0.0;  ///< the starting gain: `start` in the file, else the training base's value
  int line = 0;        ///< of the [[tune.variable]] entry in the tuning file
  /// The planted gain of a trajectory objective (`reference`; NaN: none): the reference
  /// trajectory is each run simulated with every variable at its reference value.
  double reference = std::numeric_limits<double>::quiet_NaN();
};

/// What the residuals measure (`tune.objective.kind`).
enum class ObjectiveKind {
  tracking,    ///< "tracking": errors against the desired trajectory, tension/effort penalties
  trajectory,  ///< "trajectory": pose differences against a stored reference trajectory
};

/// How the Jacobian of the residuals is computed (`tune.gradient`).
enum class TuneGradient {
  central,        ///< "central": Ceres' DynamicNumericDiffCostFunction, CENTRAL
  sensitivities,  ///< "sensitivities": exact, CVODES forward sensitivities (smooth runs only)
};

/// The objective's weights and penalties. Per sample t_k = k * sample_interval on
/// [0, horizon] (N samples), each residual is divided by sqrt(N), so a scenario's cost is
///   1/2 [ w_x^2 mean|e_x|^2 + w_th^2 mean|e_th|^2
///         + w_t^2 mean sum_i (max(0, t_i - t_max) + max(0, t_min - t_i))^2
///         + w_u^2 mean |t|^2 ]
/// (|e_x| in m, |e_th| in rad, t_i the signed wire tensions in N, |t| their Euclidean norm).
///
/// kind = trajectory: per sample the six residuals are w (q(t_k) - q_ref(t_k)) / sqrt(N) (w_x on
/// the position, w_th on the attitude components), q_ref the stored reference (TuneSpec::
/// training_reference); the tension and effort weights are not used.
struct TuneObjective {
  ObjectiveKind kind = ObjectiveKind::tracking;
  double position_weight = 1.0;
  double attitude_weight = 1.0;
  double sample_interval = 0.02;  ///< s; a multiple of every scenario's output.interval
  double tension_max = std::numeric_limits<double>::infinity();   ///< N; inf: no peak penalty
  double tension_min = -std::numeric_limits<double>::infinity();  ///< N; -inf: no slack penalty
  double tension_weight = 0.0;                                    ///< 1/N
  double effort_weight = 0.0;  ///< 1/N, on the norm of the three wire tensions
  /// Stability at t = 0 as a soft constraint (issue 12, the rig example; elastic plant only):
  /// one more residual per run, stability_weight * max(0, max Re(eig) + stability_margin),
  /// with max Re(eig) the largest real part of the closed loop's linearisation at t = 0 with
  /// the servos (elastic_stability_at_start, as `wiresim check`). 0: off (no residual).
  double stability_weight = 0.0;  ///< s
  double stability_margin = 0.0;  ///< 1/s: penalised where max Re(eig) > -stability_margin
  /// A run that fails (status != ok) gets every residual = failure_penalty / sqrt(count): its
  /// cost is failure_penalty^2 / 2, large and finite, so Ceres rejects the step.
  double failure_penalty = 1e3;
};

struct TuneSpec {
  std::string path;  ///< the tuning file, as given
  std::string text;  ///< its text, verbatim (provenance)
  std::string name;
  Study training;    ///< its runs are the training scenarios (one residual block each)
  Study validation;  ///< held-out scenarios, evaluated before and after only
  /// `tune.sampled_validation` (optional; empty path: none): a second held-out study,
  /// evaluated before and after only and reported apart: meant for the sampled realisation of
  /// the tuned controller (issue 12: do gains tuned on the smooth model carry over?).
  Study sampled_validation;
  std::vector<TuneVariable> variables;
  TuneObjective objective;
  double rtol = 1e-10;          ///< integrator rtol while tuning (atol = rtol * 1e-3)
  double relative_step = 1e-3;  ///< NumericDiffOptions::relative_step_size
  double check_step = 1e-2;     ///< the second step of the gradient comparison
  int max_iterations = 20;
  double function_tolerance = 1e-4;   ///< Ceres: stop when |dF| / F < this
  double gradient_tolerance = 1e-10;  ///< Ceres: stop when max|projected gradient| < this
  double parameter_tolerance = 1e-8;  ///< Ceres: stop when |dx| < this (|x| + this)
  /// Ceres' Solver::Options::initial_trust_region_radius (its default 1e4: Levenberg-Marquardt
  /// starts almost as Gauss-Newton). A small value starts with short, gradient-like steps: on
  /// the rig, where a Gauss-Newton step lands beyond the stable gains (docs/tuning.md).
  double initial_trust_region_radius = 1e4;
  /// `tune.bounds_line_search`: Ceres' projected Armijo line search along every trust-region
  /// step of a problem with bounds (Solver::Options::max_num_line_search_step_size_iterations,
  /// default 20 = true, Ceres' own; false sets it to 0). Each trial point of that search costs
  /// a full Jacobian (a sensitivity run or 2N + 1 runs per scenario), and backtracking towards a
  /// penalised failure gives tiny steps whose trust-region ratio is taken against the model of
  /// the whole step; without it the bounds are still kept by the projection of each step
  /// (docs/tuning.md, the rig example).
  bool bounds_line_search = true;
  TuneGradient gradient = TuneGradient::central;
  /// `tune.sensitivity_error_control`: the sensitivities in CVODES' local error test. Default
  /// false (with the staggered corrector): 3-4 plain runs per gradient instead of 5-18, the
  /// Jacobian within ~4e-6 relative of the error-controlled one (docs/tuning.md); the residuals
  /// are the run's own either way.
  bool sensitivity_error_control = false;
  /// Trajectory objective: per run, q on the sample grid (6 per sample), simulated at the
  /// variables' reference values (load_tune) or set by the caller.
  std::vector<std::vector<double>> training_reference, validation_reference;
  std::string output;   ///< TOML fragment with the tuned gains (resolved path)
  std::string results;  ///< HDF5 report (resolved path; empty: results/<name>_tune.h5)
  /// The decision variables as a parameter vector (get/set on a Scenario via the field table).
  ParameterVector parameters() const;
};

/// Parses and validates a tuning file and the two studies it names, then evaluates nothing.
/// Throws StudyError ("FILE:LINE:COL: key 'tune.x': ...").
TuneSpec load_tune(const std::string& path);
TuneSpec load_tune_text(const std::string& text, const std::string& path);

/// The gain keys a decision variable may name.
const std::vector<std::string>& tunable_keys();

/// The value of a tunable key in a scenario. Throws std::invalid_argument for a key that is
/// not tunable or a value that differs between the axes it covers (kd.position on x, y, z).
double gain_of(const Scenario& scenario, const std::string& key);

/// The runs of `study` with the gains set to `values` (one per variable) and solver.rtol =
/// rtol, solver.atol = rtol * 1e-3, through the field table (set_field: checked exactly as the
/// loader checks a study value). Throws StudyError for a value the loader would refuse.
std::vector<RunSpec> resolve_runs(const Study& study, const std::vector<TuneVariable>& variables,
                                  const std::vector<double>& values, double rtol);

/// How one scenario scored.
struct ScenarioScore {
  std::string id;
  RunStatus status = RunStatus::ok;
  std::string message;
  double cost = 0.0;          ///< 1/2 |r|^2
  double rms_position = 0.0;  ///< m, over the samples
  double rms_attitude = 0.0;  ///< rad
  double max_tension = 0.0;   ///< N
  double min_tension = 0.0;   ///< N
  double penalty_cost = 0.0;  ///< the tension, effort and stability part of `cost`
  /// max Re(eig) at t = 0 with the servos (1/s), when the stability penalty is on; else 0.
  double max_real_at_start = 0.0;
  double wall_time = 0.0;  ///< s, of the simulation
  /// The run summary's metrics on the 1 ms grid over [0, horizon], as `wiresim run` prints.
  double run_rms_position = 0.0, run_rms_attitude = 0.0;
  /// residuals_and_jacobian with a Jacobian: why this run's Jacobian came from central
  /// differences instead of its sensitivity run (sensitivity_unvalidated's reason, a failed
  /// sensitivity run, or the caller's known reason; empty: the sensitivities were used).
  std::string jacobian_fallback;
  /// residuals_and_jacobian without a Jacobian, on the elastic plant: what this plain run
  /// showed that the sensitivities are not validated through (trolley arrivals, a command
  /// along its rail; empty: nothing seen, which does not rule out a clip root).
  std::string plain_unvalidated;
  /// simulations residuals_and_jacobian ran for this score (1; 2N more for a fallback, and one
  /// more plain run when a failed sensitivity run falls back)
  int simulations = 1;
};

/// The number of residuals of a scenario (6 per sample: |e_x|, |e_th|, 3 tension, effort; plus
/// one for the stability penalty when it is on).
int residual_count(const Scenario& scenario, const TuneObjective& objective);

/// Residuals of one run (`residuals` may be null) and its score. `reference`: the stored
/// reference poses of a trajectory objective (6 per sample; ignored for tracking).
/// `sens` and `jacobian`: with forward sensitivities of the run, also the Jacobian dr/dp with
/// respect to the sensitivity parameters p (row-major, residual_count x sens->n(); zero for a
/// failed run).
ScenarioScore score_run(const Scenario& scenario, const RunResult& result,
                        const TuneObjective& objective, double* residuals,
                        const std::vector<double>* reference = nullptr,
                        const SensitivityResult* sens = nullptr, double* jacobian = nullptr);

/// The pose q of a run on the objective's sample grid (6 per sample): a trajectory reference.
std::vector<double> sampled_pose(const Scenario& scenario, const RunResult& result,
                                 const TuneObjective& objective);

/// Why `scenario` has no exact gradient ("" if it has), known before it runs: the sampled
/// controller and the exact sgn are not differentiable functions of the gains. What an elastic
/// run passes that its sensitivities are not validated through is found after it runs
/// (sensitivity_unvalidated; docs/tuning.md).
std::string sensitivity_refusal(const Scenario& scenario);

/// Why the sensitivities of one completed sensitivity run of `scenario` are not to be trusted
/// ("" if they are), known only after it ran: on the elastic plant, what the engine's and the
/// tuner's tests validate depends on the settings (sens.settings.error_control; tuner.cpp,
/// docs/tuning.md's table): a located root or event outside that is named with its count. On
/// the ideal plant: always "".
std::string sensitivity_unvalidated(const Scenario& scenario, const SensitivityResult& sens);

/// A plain run of one training run at the gains a Jacobian is asked for (the residuals-only
/// evaluation Ceres made there before): its score and residuals.
struct PlainRunAtGains {
  ScenarioScore score;
  std::vector<double> residuals;
};

/// The residuals r_j(x) of training run `run` and, if `jacobian` is not null, their Jacobian
/// dr_j/dx (row-major, residual_count x variables; x = log gain where `log`): from forward
/// sensitivities, except the stability residual's row (stability_jacobian_row), and except
/// where the sensitivities do not hold: sensitivity_unvalidated names a reason, the sensitivity
/// run fails where the plain run does not (elastic plant), or `known`, this point's plain run,
/// already showed one (its plain_unvalidated: then neither a sensitivity run nor another plain
/// run, its residuals are `known`'s). Then the whole block is central_jacobian (2N plain runs,
/// relative_step) and the score's `jacobian_fallback` says why. Returns the score.
ScenarioScore residuals_and_jacobian(const TuneSpec& spec, int run,
                                     const std::vector<double>& gains, double* residuals,
                                     double* jacobian, const PlainRunAtGains* known = nullptr);

/// The step of the tuner's own central differences in x (the stability row, a fallback block,
/// the comparison with the exact gradient): `step` for a log variable (a relative change of the
/// gain by `step`), max(sqrt(eps), step |x|) otherwise. Ceres' CENTRAL (gradient = "central")
/// takes max(sqrt(eps), step |x|) for every x: for a log variable at a gain of 1 (x = 0) that is
/// sqrt(eps), and the difference is integration noise (docs/tuning.md).
double difference_step(const TuneVariable& variable, double x, double step);

/// dr/dx of training run `run` at `gains` by central differences of its residuals at
/// difference_step (2N plain runs), row-major residual_count x variables.
void central_jacobian(const TuneSpec& spec, int run, const std::vector<double>& gains, double step,
                      double* jacobian);

/// dF/dx = sum over the training runs of J^T r with central_jacobian.
std::vector<double> central_difference_gradient(const TuneSpec& spec,
                                                const std::vector<double>& values, double step,
                                                int threads);

/// The derivatives d/dx_j (x = log gain where `log`) of training run `run`'s stability residual
/// (w_s max(0, max Re(eig) + margin) at t = 0; an algebraic function of the gains, no
/// simulation), by central differences at difference_step: the row the analytic cost function
/// gives Ceres for that residual (2N eigenvalue computations; zeros when the penalty is off or
/// the run is not on the elastic plant).
std::vector<double> stability_jacobian_row(const TuneSpec& spec, int run,
                                           const std::vector<double>& gains, double step);

/// Jacobian blocks asked of the sensitivity cost functions (one training run each) and those
/// that fell back to central differences, with the reasons counted (sensitivity_unvalidated,
/// the plain run's, or "the sensitivity run failed (...)").
struct JacobianFallbacks {
  long evaluations = 0;
  long fallbacks = 0;
  std::vector<std::pair<std::string, long>> reasons;  ///< reason, count (first seen first)
  void add(const std::string& reason);                ///< one evaluation; fell back if non-empty
  void merge(const JacobianFallbacks& other);
};

/// Simulates and scores every run of `study` at `values` on `threads` threads (OpenMP).
std::vector<ScenarioScore> evaluate(const TuneSpec& spec, const Study& study,
                                    const std::vector<double>& values, int threads);

/// Sum of the costs.
double total_cost(const std::vector<ScenarioScore>& scores);

/// The gradient dF/dx that Ceres computes (Problem::Evaluate, J^T r), at `values` (gains),
/// in x coordinates (log gain where `log`): by central differences with the given relative
/// step, or exact (`gradient` = sensitivities; the step is then unused).
/// `fallbacks` (sensitivities only; may be null): the Jacobian blocks that fell back.
std::vector<double> ceres_gradient(const TuneSpec& spec, const std::vector<double>& values,
                                   double relative_step, int threads, double* cost = nullptr,
                                   TuneGradient gradient = TuneGradient::central,
                                   JacobianFallbacks* fallbacks = nullptr);

/// Two gradients at the start: with central differences, at relative steps step_a and step_b;
/// with sensitivities, the exact gradient (step_a = 0) against central_difference_gradient at
/// step_b.
struct GradientComparison {
  double step_a = 0.0, step_b = 0.0;
  bool exact_a = false;               ///< gradient_a is by sensitivities
  double time_a = 0.0, time_b = 0.0;  ///< s, wall time of each gradient
  /// s, the process's CPU time of each gradient (every thread): the cost figure, since other
  /// processes' load changes it far less than the wall time
  double cpu_a = 0.0, cpu_b = 0.0;
  std::vector<double> gradient_a, gradient_b;  ///< dF/dx at the two relative steps
  JacobianFallbacks fallbacks_a;               ///< exact_a: blocks of gradient_a that fell back
  double relative_difference = 0.0;            ///< |g_a - g_b| / max(|g_a|, |g_b|)
  double wall_time = 0.0;
};

GradientComparison compare_gradients(const TuneSpec& spec, const std::vector<double>& values,
                                     double step_a, double step_b, int threads,
                                     TuneGradient gradient_a = TuneGradient::central);

struct TuneOptions {
  int threads = 1;                ///< Solver::Options::num_threads and the before/after runs
  bool progress = false;          ///< Ceres' per-iteration log on stdout
  bool compare_gradients = true;  ///< at the start, relative_step vs check_step
  /// The gradient at the tuned point (one more gradient: 2N + 1 objective evaluations with
  /// central differences, one sensitivity run per scenario) for the KKT check.
  bool kkt_check = true;
};

/// The closed loop's linearisation at t = 0 over a set of runs (elastic_stability_at_start,
/// as `wiresim check` computes it): the largest real part over the runs, with the servos and
/// with the servos held. `runs` = 0: no run of the set is on the elastic plant.
struct StabilityAtStart {
  int runs = 0;
  double max_real_servos = 0.0, max_real_held = 0.0;
  bool stable = true;  ///< every run stable_servos() and stable_held()
};

/// The tracking and penalty parts of a set's objective (ScenarioScore::cost - penalty_cost
/// and penalty_cost, summed), and the mean over its runs of the sampled rms errors.
struct ObjectiveParts {
  double tracking = 0.0, penalty = 0.0;
  double rms_position = 0.0, rms_attitude = 0.0;  ///< m, rad: mean over the runs
};
ObjectiveParts objective_parts(const std::vector<ScenarioScore>& scores);

/// The first-order optimality check at the tuned point (issue 12, "KKT check"): per variable
/// the gradient g_i = dF/dx_i there; at a lower bound KKT needs g_i >= 0, at an upper bound
/// g_i <= 0, inside g_i = 0 (to the gradient's accuracy).
struct KktCheck {
  std::vector<double> gradient;  ///< dF/dx at the tuned point (x = log gain where `log`)
  std::vector<int> sign_ok;      ///< per variable at a bound: 1 the sign KKT needs, 0 not
  double norm = 0.0;             ///< |g|
  double projected_norm = 0.0;   ///< |P(x - g) - x|, P the projection on the bounds
};

struct TuneReport {
  std::vector<double> start, tuned;  ///< gains
  std::vector<int> on_bound;         ///< per variable: -1 lower, +1 upper, 0 interior
  std::vector<ScenarioScore> training_before, training_after;
  std::vector<ScenarioScore> validation_before, validation_after;
  std::vector<ScenarioScore> sampled_before, sampled_after;  ///< tune.sampled_validation
  double training_before_cost = 0.0, training_after_cost = 0.0;
  double validation_before_cost = 0.0, validation_after_cost = 0.0;
  double sampled_before_cost = 0.0, sampled_after_cost = 0.0;
  /// The gradient at the start (x coordinates; the configured method) and the KKT check at the
  /// tuned point, with its norms; empty when TuneOptions::kkt_check is off.
  KktCheck kkt_start, kkt_end;
  /// Ceres' own gradient max-norm (IterationSummary::gradient_max_norm, what its
  /// gradient_tolerance tests) at the first and the last iteration.
  double ceres_gradient_start = 0.0, ceres_gradient_end = 0.0;
  std::string termination_type;  ///< CONVERGENCE, NO_CONVERGENCE, ... (TerminationTypeToString)
  /// Stability at t = 0 of the training and validation runs at the start and tuned gains.
  StabilityAtStart stability_start, stability_tuned;
  GradientComparison gradient;  ///< empty steps if not compared
  std::string ceres_report;     ///< Solver::Summary::FullReport()
  /// Ceres' objective F(x) at each iteration (Solver::Summary::iterations; entry 0 is the start).
  std::vector<double> iteration_costs;
  bool converged = false;  ///< Ceres' termination type is CONVERGENCE
  /// Ceres' projected line-search steps (Solver::Summary::num_line_search_steps; 0 with
  /// tune.bounds_line_search = false) and the time its gradient evaluations took (s).
  int line_search_steps = 0;
  double line_search_gradient_time = 0.0;
  /// Ceres' Jacobian evaluations (Summary::num_jacobian_evaluations) and successful steps
  /// (iteration 0 included): equal without the line search, which adds one per trial point.
  int jacobian_evaluations = 0, successful_steps = 0;
  long evaluations = 0;                 ///< simulations run by the cost functions
  double seconds_per_evaluation = 0.0;  ///< wall time of one simulation, mean
  double objective_time = 0.0;          ///< s, one objective evaluation (all training runs)
  double objective_cpu = 0.0;           ///< s, its process CPU time (every thread)
  /// s, one residual-and-Jacobian evaluation of all training runs by the configured gradient
  /// (sensitivities: one run each with N sensitivities; central: 2N runs each), measured at the
  /// start on `threads` threads; 0 if not measured.
  double jacobian_time = 0.0;
  std::string termination;            ///< Ceres' Solver::Summary::message
  double solve_time = 0.0;            ///< s, Ceres' solve
  double wall_time = 0.0;             ///< s, everything
  std::vector<std::string> failures;  ///< runs that failed during the search (penalised)
  /// gradient = sensitivities: the Jacobian blocks of the search (Ceres' iterations) and of the
  /// KKT check's two gradients (with the start's comparison) that fell back to central
  /// differences (residuals_and_jacobian), with why.
  JacobianFallbacks fallbacks_search, fallbacks_checks;
  /// The whole report as text.
  std::string text(const TuneSpec& spec) const;
};

/// Runs the tuning. Throws StudyError if a scenario fails at the starting gains.
TuneReport tune(const TuneSpec& spec, const TuneOptions& options);

/// The tuned gains as a TOML fragment for a study's `include`: only the tuned keys, as dotted
/// keys at top level (`controller.kd.position = 1234.5`), values round-tripping exactly.
std::string gains_fragment(const TuneSpec& spec, const std::vector<double>& values);

/// The report (text, numbers) in a small HDF5 file; written to a temporary and renamed.
void write_tune_file(const std::string& path, const TuneSpec& spec, const TuneReport& report);

}  // namespace wiresim
