// The integrator layer: advances an ODE with root functions and knows nothing of wires,
// controllers or modes (STYLE.md: "the integrator loop knows nothing about wires").
//
// Today one implementation, CVODE (BDF or Adams, dense direct linear solver), used in the shape
// of the SUNDIALS examples: every flag checked, resources owned (RAII, one SUNContext per
// integration), one step at a time (CV_ONE_STEP) with dense output, stop times for known
// discontinuities, CVodeReInit at restarts (cvRocket_dns, cvDisc_dns).
//
// Room left for what is coming (docs/architecture.md):
// - ARKODE (issue 11): a one-step method reset at each controller sample is a second class with
//   the same members (initialise, step, interpolate, restart, set_stop_time, ...);
//   IntegratorOptions::method selects it.
// - CVODES forward sensitivities (issue 12): IntegratorOptions::sensitivities; the OdeSystem
//   then also supplies the sensitivity right-hand side. Not implemented: asking for it throws.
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
  bool sensitivities = false;  ///< forward sensitivities (CVODES, issue 12): not yet available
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
  const char* flag_name = "";  ///< CVODE's name for the flag (failure)
};

/// CVODE with a dense direct linear solver.
class CvodeIntegrator {
 public:
  /// Allocates the solver (throws std::runtime_error if SUNDIALS cannot allocate).
  CvodeIntegrator(const OdeSystem& system, const IntegratorOptions& options);
  ~CvodeIntegrator();
  CvodeIntegrator(const CvodeIntegrator&) = delete;
  CvodeIntegrator& operator=(const CvodeIntegrator&) = delete;

  /// The state vector the integrator owns: write y(t0) here before initialise.
  double* state();
  int size() const;

  /// CVodeInit at t0 and every option (throws IntegratorError, std::invalid_argument).
  void initialise(double t0);
  void set_root_directions(const int* directions);
  void set_stop_time(double t);
  void set_initial_step(double h);

  /// One internal step towards tout (CV_ONE_STEP); `t_now` is returned on a failure that
  /// reports no time.
  StepResult step(double tout, double t_now);
  /// Which roots were found at the last StepOutcome::root: +1 rising, -1 falling, 0 none.
  void root_info(int* out) const;
  /// y(t) within the last step (CVodeGetDky); the pointer stays valid until the next call.
  const double* interpolate(double t);
  /// Restart from (t, state()) after an event or a sample (CVodeReInit); the counters of the
  /// segment just ended are added to the run's statistics first.
  void restart(double t);

  /// Steps over the whole run (finished segments plus the current one).
  long total_steps() const;
  /// The last step size the solver used (CVodeGetLastStep).
  double last_step() const;
  /// Every counter (CVodeGetNum*) summed over the run, into `stats` (restarts and events are
  /// the caller's). Every flag is checked.
  void statistics(SolverStatistics& stats) const;
  /// The solver's own words for its last error (empty if none).
  const std::string& last_message() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace wiresim
