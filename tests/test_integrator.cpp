// The integrator layer (integrator.hpp) on ODEs with closed-form solutions: it knows no wires.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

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

// A chain of 12 coupled damped oscillators (24 states): x_i'' = -w_i^2 x_i - c x_i' + (x_{i-1} +
// x_{i+1} - 2 x_i), smooth and at every BDF order; used for the head interpolation below.
struct Chain {
  static constexpr int kN = 12;
  static int rhs(double, const double* y, double* yd, void*) {
    for (int i = 0; i < kN; ++i) {
      const double x = y[i], left = i > 0 ? y[i - 1] : 0.0, right = i + 1 < kN ? y[i + 1] : 0.0;
      const double w = 1.0 + 0.7 * i;
      yd[i] = y[kN + i];
      yd[kN + i] = -w * w * x - 0.3 * y[kN + i] + (left + right - 2.0 * x);
    }
    return 0;
  }
};

TEST(Integrator, HeadInterpolationIsTheFullOnesBits) {
  // interpolate_head(t, n) must give exactly the first n entries of interpolate(t) (the metric
  // grid relies on it: the golden files are bit for bit), at every order BDF reaches, for every
  // n, between and at the steps' ends; and nothing but y(t) itself.
  OdeSystem o;
  o.size = 2 * Chain::kN;
  o.rhs = &Chain::rhs;
  // BDF and Adams (orders up to 12), with restarts (CVodeReInit: order 1 again, the same
  // Nordsieck vectors) along the way.
  for (const IntegratorMethod method : {IntegratorMethod::bdf, IntegratorMethod::adams}) {
    IntegratorOptions opt;
    opt.rtol = 1e-8;
    opt.atol = 1e-12;
    opt.method = method;
    CvodeIntegrator integ(o, opt);
    for (int i = 0; i < o.size; ++i) integ.state()[i] = i < Chain::kN ? std::cos(0.4 * i) : 0.1 * i;
    integ.initialise(0.0);
    double t = 0.0;
    long compared = 0;
    int steps = 0;
    while (t < 3.0) {
      if (++steps % 150 == 0) integ.restart(t);
      const StepResult r = integ.step(10.0, t);
      ASSERT_EQ(r.outcome, StepOutcome::step);
      const double h = integ.last_step();
      for (double f : {0.0, 0.1, 0.37, 0.5, 0.93, 1.0}) {
        const double tm = r.t - f * h;
        std::vector<double> full(integ.interpolate(tm), integ.interpolate(tm) + o.size);
        for (int n : {1, 6, 11, o.size - 1}) {
          const double* head = integ.interpolate_head(tm, n);
          for (int i = 0; i < n; ++i) {
            ASSERT_EQ(std::memcmp(&head[i], &full[i], sizeof(double)), 0)
                << "t = " << tm << ", n = " << n << ", entry " << i << ": " << head[i]
                << " != " << full[i];
            ++compared;
          }
        }
        EXPECT_NEAR(full[0], integ.interpolate_head(tm, 1)[0], 0.0);
      }
      t = r.t;
    }
    EXPECT_GT(compared, 1000);
    // The whole state asked for: the full interpolation itself.
    EXPECT_EQ(integ.interpolate_head(t, o.size), integ.interpolate(t));
  }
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

// A stiff oscillator with two "estimates" p, the state's last block, adapted from it:
//   x' = v,  v' = -k x - c v + p1 + p2,  p1' = -g1 v,  p2' = -g2 (x + v) - eps p2.
// With eps = 0 the estimates' rows of J do not read them (their block of M = I - gamma J is
// the identity), as for the adaptation laws; eps != 0 breaks that.
struct Adapted {
  double k = 4.0e4, c = 300.0, g1 = 50.0, g2 = 20.0, eps = 0.0;
  static int rhs(double, const double* y, double* yd, void* u) {
    const auto* a = static_cast<const Adapted*>(u);
    yd[0] = y[1];
    yd[1] = -a->k * y[0] - a->c * y[1] + y[2] + y[3];
    yd[2] = -a->g1 * y[1];
    yd[3] = -a->g2 * (y[0] + y[1]) - a->eps * y[3];
    return 0;
  }
  OdeSystem system() {
    OdeSystem o;
    o.size = 4;
    o.rhs = &Adapted::rhs;
    o.user = this;
    return o;
  }
  // y(0.5) with the given Newton linear solver; `stats` gets the run's counters
  std::vector<double> solve(LinearSolverKind ls, double rtol, SolverStatistics* stats = nullptr) {
    IntegratorOptions o;
    o.rtol = rtol;
    o.atol = rtol * 1e-3;
    o.linear_solver = ls;
    o.unit_block = 2;
    CvodeIntegrator integ(system(), o);
    const double y0[4] = {0.01, 0.0, 30.0, -5.0};
    std::copy(y0, y0 + 4, integ.state());
    integ.initialise(0.0);
    run(integ, 0.5);
    if (stats) integ.statistics(*stats);
    return std::vector<double>(integ.state(), integ.state() + 4);
  }
};

TEST(Integrator, SchurSolverEliminatesTheEstimatesBlockAndAgreesAtTheTolerance) {
  Adapted a;
  const std::vector<double> ref = a.solve(LinearSolverKind::sundials, 1e-12);
  SolverStatistics ss, sc;
  const std::vector<double> dense = a.solve(LinearSolverKind::sundials, 1e-6, &ss);
  const std::vector<double> schur = a.solve(LinearSolverKind::schur, 1e-6, &sc);
  double diff = 0.0;
  for (int i = 0; i < 4; ++i) {
    const double scale = std::max(1.0, std::abs(ref[i]));
    // both within the tolerance's global error of the tight reference, and of each other
    EXPECT_NEAR(dense[i], ref[i], 1e-4 * scale) << i;
    EXPECT_NEAR(schur[i], ref[i], 1e-4 * scale) << i;
    diff = std::max(diff, std::abs(schur[i] - dense[i]) / scale);
  }
  EXPECT_LT(diff, 1e-4);
  EXPECT_GT(diff, 0.0);  // another arithmetic: the option selected something
  EXPECT_GT(sc.lin_setups, 0);
  // An inexact solve would still converge (a modified Newton) but slower: the Newton work per
  // step is the dense solver's.
  std::printf("dense: %ld steps, %ld Newton iterations, %ld failures; schur: %ld, %ld, %ld\n",
              ss.steps, ss.nonlin_iters, ss.nonlin_conv_fails, sc.steps, sc.nonlin_iters,
              sc.nonlin_conv_fails);
  EXPECT_NEAR(static_cast<double>(sc.nonlin_iters) / sc.steps,
              static_cast<double>(ss.nonlin_iters) / ss.steps, 0.05);
  EXPECT_LE(sc.nonlin_conv_fails, ss.nonlin_conv_fails + 1);
}

TEST(Integrator, SchurSolverFactorsTheWholeMatrixWhenTheEstimatesReadThemselves) {
  // eps != 0: the estimates' block of M is not the identity at any setup, so every setup
  // factors all of M with SUNDIALS' own LU: the run is SUNLinSol_Dense's to the bit.
  Adapted a;
  a.eps = 3.0;
  const std::vector<double> dense = a.solve(LinearSolverKind::sundials, 1e-6);
  const std::vector<double> schur = a.solve(LinearSolverKind::schur, 1e-6);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(std::memcmp(&dense[i], &schur[i], sizeof(double)), 0) << i;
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
  o.atol_vector.clear();
  o.linear_solver = LinearSolverKind::schur;
  o.unit_block = 2;  // the whole state: nothing left to factor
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

// --- ARKODE (erk, dirk) behind the same interface: the same closed forms -----------------------

class Arkode : public ::testing::TestWithParam<IntegratorMethod> {
 protected:
  IntegratorOptions options() const {
    IntegratorOptions o = tight();
    o.method = GetParam();
    return o;
  }
};

double run_any(Integrator& integ, double t, double tend) {
  integ.set_stop_time(tend);
  while (t < tend) {
    const StepResult r = integ.step(tend, t);
    EXPECT_NE(r.outcome, StepOutcome::failure) << r.flag_name << " " << integ.last_message();
    if (r.outcome == StepOutcome::failure) return -2.0;
    t = r.t;
    if (r.outcome == StepOutcome::root) return t;
    if (r.outcome == StepOutcome::stop_time) break;
  }
  return -1.0;
}

TEST_P(Arkode, RootOfExponentialDecayIsAtLnTwo) {
  Decay d;
  const auto integ = make_integrator(d.system(false), options());
  integ->state()[0] = integ->state()[1] = 1.0;
  integ->initialise(0.0);
  const int dir[1] = {-1};
  integ->set_root_directions(dir);
  EXPECT_NEAR(run_any(*integ, 0.0, 5.0), std::log(2.0), 1e-9);
  int info[1] = {0};
  integ->root_info(info);
  EXPECT_EQ(info[0], -1);
  EXPECT_NEAR(integ->state()[0], 0.5, 1e-9);
  // Only rising roots: none.
  Decay d2;
  const auto rising = make_integrator(d2.system(false), options());
  rising->state()[0] = rising->state()[1] = 1.0;
  rising->initialise(0.0);
  const int up[1] = {+1};
  rising->set_root_directions(up);
  EXPECT_EQ(run_any(*rising, 0.0, 2.0), -1.0);
}

TEST_P(Arkode, StopTimesAreExactAndAResetWithANewStateRestartsFromIt) {
  // Like a controller sample: stop at t = 0.3 exactly, set y_0 back to 1 (a jump), reset;
  // then y_0(t) = exp(-(t - 0.3)). The counters run on over the reset.
  Decay d;
  const auto integ = make_integrator(d.system(false), options());
  integ->state()[0] = integ->state()[1] = 1.0;
  integ->initialise(0.0);
  const int dir[1] = {0};
  integ->set_root_directions(dir);
  double t = 0.0;
  integ->set_stop_time(0.3);
  StepResult r;
  do {
    r = integ->step(5.0, t);
    t = r.t;
  } while (r.outcome == StepOutcome::step);
  ASSERT_EQ(r.outcome, StepOutcome::stop_time);
  EXPECT_EQ(r.t, 0.3);
  EXPECT_NEAR(integ->state()[0], std::exp(-0.3), 1e-9);
  const long before = integ->total_steps();
  EXPECT_GT(before, 0);
  integ->state()[0] = 1.0;
  integ->restart(0.3);
  integ->set_initial_step(0.05);  // the whole next segment, as the simulator does
  EXPECT_EQ(integ->total_steps(), before);
  run_any(*integ, 0.3, 0.35);
  EXPECT_NEAR(integ->state()[0], std::exp(-0.05), 1e-9);
  EXPECT_GT(integ->total_steps(), before);
  SolverStatistics st;
  integ->statistics(st);
  EXPECT_EQ(st.steps, integ->total_steps());
  EXPECT_GT(st.rhs_evals, st.steps);
  EXPECT_GT(st.root_evals, 0);
  EXPECT_GT(st.last_step, 0.0);
}

TEST_P(Arkode, DenseOutputInterpolatesWithinTheLastStep) {
  Decay d;
  d.k[1] = 1.0;  // non-stiff, so that an explicit step is long enough to interpolate within
  const auto integ = make_integrator(d.system(false), options());
  integ->state()[0] = integ->state()[1] = 1.0;
  integ->initialise(0.0);
  double t = 0.0;
  while (t < 0.5) t = integ->step(5.0, t).t;
  const double tm = t - 0.5 * integ->last_step();
  EXPECT_NEAR(integ->interpolate(tm)[0], std::exp(-tm), 1e-8);
}

TEST_P(Arkode, BadOptionsAreRefusedAndFailuresNameTheFlag) {
  Decay d;
  IntegratorOptions o = options();
  o.sensitivities = true;
  EXPECT_THROW(ArkodeIntegrator(d.system(false), o), std::invalid_argument);
  o.sensitivities = false;
  o.jacobian = JacobianKind::exact;
  EXPECT_THROW(ArkodeIntegrator(d.system(false), o), std::invalid_argument);
  o.jacobian = JacobianKind::difference_quotient;
  o.atol_vector = {1e-9};
  EXPECT_THROW(ArkodeIntegrator(d.system(false), o), std::invalid_argument);
  o.atol_vector.clear();
  o.method = IntegratorMethod::bdf;
  EXPECT_THROW(ArkodeIntegrator(d.system(false), o), std::invalid_argument);

  OdeSystem bad;
  bad.size = 1;
  bad.rhs = [](double t, const double*, double* yd, void*) {
    yd[0] = 1.0;
    return t > 0.1 ? -1 : 0;  // fails unrecoverably past t = 0.1
  };
  const auto integ = make_integrator(bad, options());
  integ->state()[0] = 1.0;
  integ->initialise(0.0);
  StepResult r;
  double t = 0.0;
  do {
    r = integ->step(1.0, t);
    t = r.t;
  } while (r.outcome == StepOutcome::step);
  EXPECT_EQ(r.outcome, StepOutcome::failure);
  EXPECT_STREQ(r.flag_name, "ARK_RHSFUNC_FAIL");
}

INSTANTIATE_TEST_SUITE_P(ErkAndDirk, Arkode,
                         ::testing::Values(IntegratorMethod::erk, IntegratorMethod::dirk),
                         [](const auto& info) {
                           return std::string(info.param == IntegratorMethod::erk ? "erk" : "dirk");
                         });

TEST(Arkode, DirkUsesTheExactJacobianInsteadOfDifferenceQuotients) {
  SolverStatistics dq, exact;
  for (bool with_jac : {false, true}) {
    Decay d;
    IntegratorOptions o = tight();
    o.method = IntegratorMethod::dirk;
    o.jacobian = with_jac ? JacobianKind::exact : JacobianKind::difference_quotient;
    const auto integ = make_integrator(d.system(with_jac), o);
    integ->state()[0] = integ->state()[1] = 1.0;
    integ->initialise(0.0);
    const int dir[1] = {0};
    integ->set_root_directions(dir);
    run_any(*integ, 0.0, 0.6);
    integ->statistics(with_jac ? exact : dq);
    EXPECT_NEAR(integ->state()[0], std::exp(-0.6), 1e-8);
    if (with_jac) {
      EXPECT_EQ(d.jac_calls, exact.jac_evals);
    }
  }
  EXPECT_GT(exact.jac_evals, 0);
  EXPECT_GT(exact.nonlin_iters, 0);
  EXPECT_LT(exact.rhs_evals, dq.rhs_evals);  // no RHS spent on difference quotients
}

TEST(Arkode, ErkTakesFarFewerStepsThanBdfOverSegmentsWithResets) {
  // 100 segments of 10 ms on a smooth non-stiff problem with a reset at each boundary (a
  // controller sample): BDF restarts at order 1 each time, the one-step method does not care.
  long steps[2] = {0, 0};
  double errors[2] = {0, 0};
  int m = 0;
  for (IntegratorMethod method : {IntegratorMethod::bdf, IntegratorMethod::erk}) {
    Decay d;
    d.k[1] = 2.0;
    IntegratorOptions o;
    o.method = method;
    o.rtol = 1e-6;
    o.atol = 1e-9;
    OdeSystem sys = d.system(false);
    sys.roots = 0;  // no root to stop at inside a segment
    const auto integ = make_integrator(sys, o);
    integ->state()[0] = integ->state()[1] = 1.0;
    integ->initialise(0.0);
    for (int k = 0; k < 100; ++k) {
      run_any(*integ, 0.01 * k, 0.01 * (k + 1));
      integ->restart(0.01 * (k + 1));
      if (method == IntegratorMethod::erk) integ->set_initial_step(0.01);
    }
    // 100 restarts at rtol 1e-6: the global error of BDF (order 1 after each restart) is
    // about 2.6e-5 here; the one-step method's must be no larger.
    errors[m] = std::abs(integ->state()[1] - std::exp(-2.0));
    EXPECT_LT(errors[m], 1e-4);
    steps[m++] = integ->total_steps();
  }
  EXPECT_LE(errors[1], errors[0]);
  EXPECT_LT(3 * steps[1], steps[0]) << "bdf " << steps[0] << ", erk " << steps[1];
}

}  // namespace
}  // namespace wiresim
