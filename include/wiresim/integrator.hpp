// The integrator layer: advances an ODE with root functions and knows nothing of wires,
// controllers or modes (STYLE.md: "the integrator loop knows nothing about wires").
//
// Two implementations: CVODE (BDF or Adams, dense direct linear solver), used in the shape
// of the SUNDIALS examples: every flag checked, resources owned (RAII, one SUNContext per
// integration), one step at a time (CV_ONE_STEP) with dense output, stop times for known
// discontinuities, CVodeReInit at restarts (cvRocket_dns, cvDisc_dns).
//
// ARKODE (issue 11, src/integrator_arkode.cpp): a one-step method reset at each controller
// sample (restart() = ERKStepReset/ARKStepReset); make_integrator picks it from
// IntegratorOptions::method.
// CVODES forward sensitivities (issue 12, docs/tuning.md): IntegratorOptions::sensitivities.
// The library is CVODES (a superset of CVODE: without sensitivities the same algorithm); the
// sensitivity right-hand side is supplied by the system (CVodeSensInit1 per parameter, or
// CVodeSensInit with all parameters at once; docs/tuning.md says how).
// - An exact Jacobian (the elastic plant, MODEL.md §10): OdeSystem::jacobian and
//   JacobianKind::exact (CVodeSetJacFn); per-state absolute tolerances (atol_vector).
#pragma once

#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "wiresim/results.hpp"
#include "wiresim/scenario.hpp"

namespace wiresim {

/// The system as the integrator sees it: y' = f(t, y), root functions g(t, y), optionally
/// df/dy. Plain function pointers with user data (as SUNDIALS itself takes them).
struct OdeSystem {
  int size = 0;
  int roots = 0;
  /// 0: fine; > 0: recoverable (the integrator retries with a smaller step); < 0: fatal.
  int (*rhs)(double t, const double* y, double* ydot, void* user) = nullptr;
  int (*root_values)(double t, const double* y, double* g, void* user) = nullptr;
  /// df/dy as a column-major size x size matrix (JacobianKind::exact only).
  int (*jacobian)(double t, const double* y, const double* fy, double* jac, void* user) = nullptr;
  void* user = nullptr;
  /// Forward sensitivities only: the parameters p the RHS reads (CVODES perturbs p[j] in place
  /// during its difference quotients and restores it) and their scales pbar (|p_j| if nonzero).
  double* params = nullptr;
  /// ds_j/dt = f_y s_j + f_p_j for one parameter j (CVodeSensInit1); null: CVODES' own
  /// difference quotients on `params` (CVodeSetSensParams).
  int (*sens_rhs)(double t, const double* y, const double* ydot, int j, const double* s,
                  double* sdot, void* user) = nullptr;
  /// ds_j/dt for the parameters j0 .. j0 + n - 1 in one call (s[k], sdot[k] those of j0 + k);
  /// when set, used instead of sens_rhs (CVodeSensInit with a CVSensRhsFn, which hands over
  /// every parameter at once: the integrator passes them in chunks of kSensChunk).
  int (*sens_rhs_all)(double t, const double* y, int j0, int n, const double* const* s,
                      double* const* sdot, void* user) = nullptr;
  static constexpr int kSensChunk = 64;
  const double* param_scales = nullptr;
  int n_params = 0;
};

enum class JacobianKind {
  difference_quotient,  ///< CVODE's own dense difference quotients
  exact,                ///< OdeSystem::jacobian (CVodeSetJacFn)
};

/// Options in (Ceres' way): documented defaults, checked by the integrator.
struct IntegratorOptions {
  IntegratorMethod method = IntegratorMethod::bdf;
  double rtol = 1e-6;
  double atol = 1e-9;
  std::vector<double> atol_vector;  ///< per-state absolute tolerances; empty: `atol` for all
  double max_step = 0.0;            ///< s, 0 = no limit
  JacobianKind jacobian = JacobianKind::difference_quotient;
  /// CVODE's Newton systems: SUNLinSol_Dense or Eigen's PartialPivLU (automatic is not valid
  /// here: the scenario resolves it, effective_linear_solver).
  LinearSolverKind linear_solver = LinearSolverKind::sundials;
  /// `schur`: the number of trailing states whose block of M = I - gamma J is the identity
  /// when their rows of J do not depend on them (the adapted estimates). A setup where that
  /// block is not exactly the identity, or where eliminating it would cancel digits, factors
  /// the whole of M instead (sundials_fast.cpp).
  int unit_block = 0;
  /// CVODE and ARKODE: the engine's optimised serial-vector and dense-matrix operations and
  /// SUNDIALS' dense LU compiled with optimisation when the build has its source
  /// (sundials_fast.hpp, the same bits as the library's); false: SUNDIALS' own ones (-O0 in
  /// Debian's libraries; optimised in the build of cmake/sundials_optimised.cmake).
  bool fast_kernels = true;
  /// ARKODE's Hermite dense output (erk, dirk): its polynomial degree, 0 .. 5; -1: ARKODE's
  /// default for the method (5 for Dormand-Prince, which costs an extra right-hand side per
  /// step whenever the interpolant is evaluated).
  int hermite_degree = -1;
  /// CVODE's tuning (0: CVODE's default): CVodeSetMaxOrd, CVodeSetLSetupFrequency,
  /// CVodeSetJacEvalFrequency, CVodeSetNonlinConvCoef (measured in docs/performance.md).
  int max_order = 0;
  long lsetup_frequency = 0;
  long jac_eval_frequency = 0;
  double nonlin_conv_coef = 0.0;
  /// Forward sensitivities dy/dp_j for the OdeSystem's n_params parameters (CVODES,
  /// CV_SIMULTANEOUS corrector, error control on the sensitivities, centred DQ RHS).
  bool sensitivities = false;
  double sens_atol = 1e-10;  ///< absolute tolerance of the scaled sensitivities p_j dy/dp_j
  /// The sensitivities in the local error test (CVodeSetSensErrCon); false: only y controls
  /// the step (cheaper; the sensitivities' error is then not controlled, docs/tuning.md).
  bool sens_error_control = true;
  /// CV_STAGGERED (the sensitivities corrected after y has converged) instead of
  /// CV_SIMULTANEOUS (one Newton iteration on y and all s_j).
  bool sens_staggered = false;
};

/// A failed integrator call: the call and the flag's name.
struct IntegratorError : std::runtime_error {
  IntegratorError(const std::string& call, int flag, const char* flag_name)
      : std::runtime_error(call + " failed with " + flag_name), flag(flag) {}
  int flag;
};

enum class StepOutcome {
  step,       ///< one internal step taken
  root,       ///< a root function crossed zero (root_info says which)
  stop_time,  ///< the stop time was reached exactly
  failure,    ///< the solver failed (flag_name, message)
};

struct StepResult {
  StepOutcome outcome = StepOutcome::step;
  double t = 0.0;
  /// The solver's name for the flag (failure); owned by the integrator, valid until its next step.
  const char* flag_name = "";
};

/// The integrator interface the simulator uses (one virtual call per step or event, never
/// per right-hand side: the RHS goes through OdeSystem's function pointers).
class Integrator {
 public:
  virtual ~Integrator() = default;
  /// The state vector the integrator owns: write y(t0) here before initialise.
  virtual double* state() = 0;
  virtual int size() const = 0;
  /// Initialisation at t0 with every option (throws IntegratorError, std::invalid_argument).
  virtual void initialise(double t0) = 0;
  virtual void set_root_directions(const int* directions) = 0;
  virtual void set_stop_time(double t) = 0;
  virtual void set_initial_step(double h) = 0;
  /// One internal step towards tout; `t_now` is returned on a failure that reports no time.
  virtual StepResult step(double tout, double t_now) = 0;
  /// Which roots were found at the last StepOutcome::root: +1 rising, -1 falling, 0 none.
  virtual void root_info(int* out) const = 0;
  /// y(t) within the last step (dense output); the pointer stays valid until the next call.
  virtual const double* interpolate(double t) = 0;
  /// The first n components of y(t) within the last step: the same values, bit for bit, as
  /// interpolate(t)'s first n (the 1 ms metric grid reads only the pose, issue 11). The pointer
  /// stays valid until the next call. Default: interpolate(t).
  virtual const double* interpolate_head(double t, int n) {
    (void)n;
    return interpolate(t);
  }
  /// Restart from (t, state()) after an event or a sample; the counters of the segment just
  /// ended are added to the run's statistics first.
  virtual void restart(double t) = 0;
  /// Steps over the whole run (finished segments plus the current one).
  virtual long total_steps() const = 0;
  /// The last step size the solver used.
  virtual double last_step() const = 0;
  /// Every counter summed over the run, into `stats` (restarts and events are the caller's).
  virtual void statistics(SolverStatistics& stats) const = 0;
  /// The solver's own words for its last error (empty if none).
  virtual const std::string& last_message() const = 0;

  // Forward sensitivities (IntegratorOptions::sensitivities; 0 parameters otherwise).
  virtual int sensitivity_count() const { return 0; }
  /// s_j = dy/dp_j at the present time (after step(): at the time it returned). Write s_j(t0)
  /// here before initialise and the jumped s_j(t+) before restart.
  virtual double* sensitivity(int j) {
    (void)j;
    throw std::logic_error("this integrator computes no sensitivities");
  }
  /// s_j(t) within the last step (dense output, CVodeGetSensDky); valid until the next call.
  virtual const double* interpolate_sensitivity(double t, int j) {
    (void)t, (void)j;
    throw std::logic_error("this integrator computes no sensitivities");
  }
};

/// CVODE(S) (BDF or Adams) with a dense direct linear solver (CV_ONE_STEP, CVodeGetDky,
/// CVodeReInit at restarts); every flag checked, every CVodeGet* statistic flag too.
class CvodeIntegrator final : public Integrator {
 public:
  /// Allocates the solver (throws std::runtime_error if SUNDIALS cannot allocate,
  /// std::invalid_argument for options it cannot honour).
  CvodeIntegrator(const OdeSystem& system, const IntegratorOptions& options);
  ~CvodeIntegrator() override;
  CvodeIntegrator(const CvodeIntegrator&) = delete;
  CvodeIntegrator& operator=(const CvodeIntegrator&) = delete;

  double* state() override;
  int size() const override;
  void initialise(double t0) override;
  void set_root_directions(const int* directions) override;
  void set_stop_time(double t) override;
  void set_initial_step(double h) override;
  StepResult step(double tout, double t_now) override;
  void root_info(int* out) const override;
  const double* interpolate(double t) override;
  const double* interpolate_head(double t, int n) override;
  void restart(double t) override;
  long total_steps() const override;
  double last_step() const override;
  void statistics(SolverStatistics& stats) const override;
  const std::string& last_message() const override;
  int sensitivity_count() const override;
  double* sensitivity(int j) override;
  const double* interpolate_sensitivity(double t, int j) override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// ARKODE: ERKStep (erk, Dormand-Prince 5(4)) or ARKStep with an implicit DIRK table and a dense
/// direct linear solver (dirk); restart() = ERKStepReset / ARKStepReset (a one-step method
/// loses nothing at a restart). Root finding, stop times and dense output as CvodeIntegrator.
class ArkodeIntegrator final : public Integrator {
 public:
  ArkodeIntegrator(const OdeSystem& system, const IntegratorOptions& options);
  ~ArkodeIntegrator() override;
  ArkodeIntegrator(const ArkodeIntegrator&) = delete;
  ArkodeIntegrator& operator=(const ArkodeIntegrator&) = delete;

  double* state() override;
  int size() const override;
  void initialise(double t0) override;
  void set_root_directions(const int* directions) override;
  void set_stop_time(double t) override;
  void set_initial_step(double h) override;
  StepResult step(double tout, double t_now) override;
  void root_info(int* out) const override;
  const double* interpolate(double t) override;
  void restart(double t) override;
  long total_steps() const override;
  double last_step() const override;
  void statistics(SolverStatistics& stats) const override;
  const std::string& last_message() const override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Whether `method` is a one-step method (erk, dirk): it restarts without losing its order, so
/// a segment between controller samples may start with the whole segment as its first step.
inline bool is_one_step(IntegratorMethod method) {
  return method == IntegratorMethod::erk || method == IntegratorMethod::dirk;
}

/// The integrator IntegratorOptions::method asks for: CVODE for bdf and adams, ARKODE for erk
/// and dirk (`automatic` must be resolved first: effective_method in scenario.hpp).
std::unique_ptr<Integrator> make_integrator(const OdeSystem& system,
                                            const IntegratorOptions& options);

}  // namespace wiresim
