// The integrator layer (integrator.hpp) on ODEs with closed-form solutions: it knows no wires.
#include <gtest/gtest.h>

#include <cmath>

#include "wiresim/integrator.hpp"

namespace wiresim {
namespace {

// y_i' = -k_i y_i, y_i(0) = 1: y_i = exp(-k_i t). Root: y_0 - 1/2 (at ln 2 / k_0).
struct Decay {
  double k[2] = {1.0, 1000.0};  // the second component is stiff
  long jac_calls = 0;
  static int rhs(double, const double* y, double* yd, void* u) {
    const auto* d = static_cast<const Decay*>(u);
    for (int i = 0; i < 2; ++i) yd[i] = -d->k[i] * y[i];
    return 0;
  }
  static int roots(double, const double* y, double* g, void*) {
    g[0] = y[0] - 0.5;
    return 0;
  }
  static int jac(double, const double*, const double*, double* j, void* u) {
    auto* d = static_cast<Decay*>(u);
    ++d->jac_calls;
    j[0] = -d->k[0], j[1] = 0.0, j[2] = 0.0, j[3] = -d->k[1];  // column-major
    return 0;
  }
  OdeSystem system(bool with_jacobian) {
    OdeSystem o;
    o.size = 2;
    o.roots = 1;
    o.rhs = &Decay::rhs;
    o.root_values = &Decay::roots;
    if (with_jacobian) o.jacobian = &Decay::jac;
    o.user = this;
    return o;
  }
};

IntegratorOptions tight() {
  IntegratorOptions o;
  o.rtol = 1e-10;
  o.atol = 1e-14;
  return o;
}

// Steps to `tend`, returning the first root time (or -1).
double run(CvodeIntegrator& integ, double tend) {
  double t = 0.0;
  integ.set_stop_time(tend);
  while (t < tend) {
    const StepResult r = integ.step(tend, t);
    EXPECT_NE(r.outcome, StepOutcome::failure);
    t = r.t;
    if (r.outcome == StepOutcome::root) return t;
    if (r.outcome == StepOutcome::stop_time) break;
  }
  return -1.0;
}

TEST(Integrator, RootOfExponentialDecayIsAtLnTwo) {
  Decay d;
  CvodeIntegrator integ(d.system(false), tight());
  integ.state()[0] = integ.state()[1] = 1.0;
  integ.initialise(0.0);
  const int dir[1] = {-1};
  integ.set_root_directions(dir);
  const double t_root = run(integ, 5.0);
  EXPECT_NEAR(t_root, std::log(2.0), 1e-9);
  int info[1] = {0};
  integ.root_info(info);
  EXPECT_EQ(info[0], -1);  // falling
  EXPECT_NEAR(integ.state()[0], 0.5, 1e-9);
}

TEST(Integrator, RootDirectionFiltersCrossings) {
  // Only rising roots asked for: y_0 only falls, so no root is reported.
  Decay d;
  CvodeIntegrator integ(d.system(false), tight());
  integ.state()[0] = integ.state()[1] = 1.0;
  integ.initialise(0.0);
  const int dir[1] = {+1};
  integ.set_root_directions(dir);
  EXPECT_LT(run(integ, 2.0), 0.0);
}

TEST(Integrator, StopTimeIsHitExactlyAndRestartsKeepCounting) {
  Decay d;
  CvodeIntegrator integ(d.system(false), tight());
  integ.state()[0] = integ.state()[1] = 1.0;
  integ.initialise(0.0);
  const int dir[1] = {0};
  integ.set_root_directions(dir);
  double t = 0.0;
  integ.set_stop_time(0.3);
  StepResult r;
  do {
    r = integ.step(5.0, t);
    t = r.t;
  } while (r.outcome == StepOutcome::step);
  ASSERT_EQ(r.outcome, StepOutcome::stop_time);
  EXPECT_EQ(r.t, 0.3);  // exactly, not interpolated past it
  EXPECT_NEAR(integ.state()[0], std::exp(-0.3), 1e-9);
  const long before = integ.total_steps();
  EXPECT_GT(before, 0);
  integ.restart(0.3);
  EXPECT_EQ(integ.total_steps(), before);  // the finished segment is kept
  run(integ, 0.35);
  EXPECT_GT(integ.total_steps(), before);
  SolverStatistics st;
  integ.statistics(st);
  EXPECT_EQ(st.steps, integ.total_steps());
  EXPECT_GT(st.rhs_evals, st.steps);
  EXPECT_GT(st.root_evals, 0);
}

TEST(Integrator, DenseOutputInterpolatesWithinTheLastStep) {
  Decay d;
  CvodeIntegrator integ(d.system(false), tight());
  integ.state()[0] = integ.state()[1] = 1.0;
  integ.initialise(0.0);
  double t = 0.0;
  while (t < 0.5) t = integ.step(5.0, t).t;
  const double tm = t - 0.5 * integ.last_step();
  EXPECT_NEAR(integ.interpolate(tm)[0], std::exp(-tm), 1e-8);
}

TEST(Integrator, ExactJacobianReplacesDifferenceQuotients) {
  // Same stiff problem twice: with the exact Jacobian, CVODE calls it and spends no RHS
  // evaluations on difference quotients; both solutions match the closed form.
  SolverStatistics dq, exact;
  double y_dq = 0, y_exact = 0;
  for (bool with_jac : {false, true}) {
    Decay d;
    IntegratorOptions o = tight();
    o.jacobian = with_jac ? JacobianKind::exact : JacobianKind::difference_quotient;
    CvodeIntegrator integ(d.system(with_jac), o);
    integ.state()[0] = integ.state()[1] = 1.0;
    integ.initialise(0.0);
    const int dir[1] = {0};
    integ.set_root_directions(dir);
    run(integ, 0.6);
    integ.statistics(with_jac ? exact : dq);
    (with_jac ? y_exact : y_dq) = integ.state()[0];
    if (with_jac) {
      EXPECT_EQ(d.jac_calls, exact.jac_evals);
    }
  }
  EXPECT_NEAR(y_dq, std::exp(-0.6), 1e-8);
  EXPECT_NEAR(y_exact, std::exp(-0.6), 1e-8);
  EXPECT_GT(exact.jac_evals, 0);
  // A dense difference-quotient Jacobian costs n = 2 RHS evaluations per Jacobian.
  EXPECT_GE(dq.rhs_evals - dq.steps, 2 * dq.jac_evals);
  EXPECT_LT(exact.rhs_evals, dq.rhs_evals);
}

TEST(Integrator, PerStateToleranceLoosensOnlyItsComponent) {
  // y_1 = exp(-1000 t) decays far below 1e-6 by t = 0.05: with atol 1e-3 on it CVODE may
  // follow it coarsely, with 1e-14 it must resolve it; y_0's accuracy is unaffected either way.
  double err_loose = 0, err_tight = 0;
  for (double atol1 : {1e-3, 1e-14}) {
    Decay d;
    IntegratorOptions o;
    o.rtol = 1e-8;
    o.atol_vector = {1e-14, atol1};
    CvodeIntegrator integ(d.system(false), o);
    integ.state()[0] = integ.state()[1] = 1.0;
    integ.initialise(0.0);
    const int dir[1] = {0};
    integ.set_root_directions(dir);
    run(integ, 0.05);
    EXPECT_NEAR(integ.state()[0], std::exp(-0.05), 10 * o.rtol);  // global error ~ rtol
    (atol1 > 1e-6 ? err_loose : err_tight) = std::abs(integ.state()[1] - std::exp(-50.0));
  }
  EXPECT_LT(err_tight, 1e-12);
  EXPECT_GT(err_loose, 10 * err_tight);
}

TEST(Integrator, BadOptionsAreRefusedWithTheReason) {
  Decay d;
  IntegratorOptions o;
  o.sensitivities = true;
  EXPECT_THROW(CvodeIntegrator(d.system(false), o), std::invalid_argument);
  o.sensitivities = false;
  o.jacobian = JacobianKind::exact;
  EXPECT_THROW(CvodeIntegrator(d.system(false), o), std::invalid_argument);  // no jacobian fn
  o.jacobian = JacobianKind::difference_quotient;
  o.atol_vector = {1e-9};  // one entry for two states
  EXPECT_THROW(CvodeIntegrator(d.system(false), o), std::invalid_argument);
}

TEST(Integrator, FailureNamesTheFlag) {
  // A right-hand side that always fails unrecoverably.
  OdeSystem o;
  o.size = 1;
  o.rhs = [](double, const double*, double*, void*) { return -1; };
  CvodeIntegrator integ(o, IntegratorOptions{});
  integ.state()[0] = 1.0;
  integ.initialise(0.0);
  const StepResult r = integ.step(1.0, 0.0);
  EXPECT_EQ(r.outcome, StepOutcome::failure);
  EXPECT_STREQ(r.flag_name, "CV_RHSFUNC_FAIL");
}

}  // namespace
}  // namespace wiresim
