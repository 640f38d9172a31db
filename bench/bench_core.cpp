// Google Benchmark: hot paths of the model and one full paper run per controller.
//   cmake -S . -B build -DWIRESIM_BUILD_BENCHMARKS=ON && cmake --build build -j2 --target
//   wiresim_bench build/bench/wiresim_bench
// GCC 12 reports a false -Wmaybe-uninitialized inside Eigen's rcond estimator, which
// BM_WireDistributionWithRcondEstimate instantiates at the end of this file.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include <benchmark/benchmark.h>

#include <Eigen/LU>

#include "wiresim/closed_loop.hpp"
#include "wiresim/controller.hpp"
#include "wiresim/geometry.hpp"
#include "wiresim/regressor.hpp"
#include "wiresim/rotation.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/simulation.hpp"

namespace {

using namespace wiresim;

void BM_Regressor(benchmark::State& state) {
  const Mat3 r = rotation_matrix(Vec3(0.1, 0.3, 0.7));
  const Vec3 w(0.1, -0.2, 0.3);
  Vec6 nu_r, nu_r_dot;
  nu_r << 0.3, 0.2, 0.1, 0.1, -0.2, 0.3;
  nu_r_dot << 1, 2, 3, 0.4, 0.5, 0.6;
  for (auto _ : state)
    benchmark::DoNotOptimize(regressor(ParameterLayout::paper18, r, w, nu_r, nu_r_dot));
}
BENCHMARK(BM_Regressor);

// A pose of the paper's geometry and a wrench, for the wire-solve rows.
struct WireCase {
  WireFrame f;
  Vec6 w;
  WireCase() {
    const Scenario s = paper_scenario();
    f = wire_frame(s.geometry, Vec3(2, 3, 1), rotation_matrix(Vec3(0.05, 0.1, 0.3)));
    w << 100, 200, -1500, 50, 20, 10;
  }
};

void BM_WireDistribution(benchmark::State& state) {
  const WireCase wc;
  const WireFrame& f = wc.f;
  const Vec6& w = wc.w;
  for (auto _ : state) {
    const Mat9 b = distribution_matrix(f);
    benchmark::DoNotOptimize(wire_tension_vectors(b, w));
  }
}
BENCHMARK(BM_WireDistribution);

// The output grid's wire solve with cond(B): the exact 1-norm condition number from the LU's
// inverse (what the engine records, issue 11) against Eigen's rcond() estimate (what it
// recorded before the seventh session; docs/performance.md).
void BM_WireDistributionWithCondition(benchmark::State& state) {
  const WireCase wc;
  const Mat9 b = distribution_matrix(wc.f);
  double cond = 0.0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(wire_tension_vectors(b, wc.w, cond));
    benchmark::DoNotOptimize(cond);
  }
}
BENCHMARK(BM_WireDistributionWithCondition);
void BM_WireDistributionWithRcondEstimate(benchmark::State& state) {
  const WireCase wc;
  const Mat9 b = distribution_matrix(wc.f);
  Vec9 rhs;
  rhs << wc.w, Vec3::Zero();
  for (auto _ : state) {
    const Eigen::PartialPivLU<Mat9> lu(b);
    benchmark::DoNotOptimize(lu.solve(rhs));
    benchmark::DoNotOptimize(1.0 / lu.rcond());
  }
}
BENCHMARK(BM_WireDistributionWithRcondEstimate);

// The closed loop's wire solve (WireSolver, solver.wire_solve; docs/model.md, "Plant"): from
// the frame, as the engine runs it, by blocks (the default) and with the 9 x 9 LU ("full", the
// rows above); alone (the roots, the rig's right-hand side) and with cond(B) (the output grid).
void BM_WireSolve(benchmark::State& state) {
  const WireCase wc;
  const auto kind = state.range(0) == 0 ? WireSolveKind::reduced : WireSolveKind::full;
  const bool condition = state.range(1) != 0;
  for (auto _ : state) {
    const WireSolver solver(wc.f, kind);
    benchmark::DoNotOptimize(solver.tensions(wc.w));
    if (condition) benchmark::DoNotOptimize(solver.condition_one_norm());
  }
  state.SetLabel(std::string(kind == WireSolveKind::reduced ? "reduced" : "full") +
                 (condition ? ", with cond(B)" : ""));
}
BENCHMARK(BM_WireSolve)->Args({0, 0})->Args({1, 0})->Args({0, 1})->Args({1, 1});

void BM_ControlLaw(benchmark::State& state) {
  Scenario s = paper_scenario();
  s.controller.kind = ControllerKind::robust;
  const Load load(s.loads, walking_frame(s.reference.start, s.reference.goal));
  const ControlLaw law = make_control_law(s, load);
  ParamVec p(law.n_adapted);
  for (int a = 0; a < law.n_adapted; ++a) p(a) = law.initial(law.adapted[a]);
  Vec6 q = s.reference.start, nu = Vec6::Constant(0.1);
  double t = 1.0;
  for (auto _ : state) {
    const TrackingState ts = tracking_state(s.reference, law.lambda, t, q, nu);
    benchmark::DoNotOptimize(control_output(law, ts, nu.tail<3>(), p));
  }
}
BENCHMARK(BM_ControlLaw);

// One right-hand-side evaluation of the closed loop (what CVODE calls), per realisation.
void rhs_eval(benchmark::State& state, ControllerKind kind, SwitchRealisation r) {
  Scenario s = paper_scenario();
  s.controller.kind = kind;
  s.controller.realisation = r;
  ClosedLoop sys(s);
  auto ctx = sys.make_context();
  std::array<double, 32> y{}, ydot{};
  sys.initial_state(ctx, y.data());
  ModeChange ch[6];
  sys.decide_modes(ctx, 0.0, y.data(), 0, true, ch);
  if (sys.sampled()) sys.sample(ctx, 0.0, y.data(), 1e-3);
  y[6] = 0.1;  // some velocity
  double t = 1.0;
  for (auto _ : state) {
    sys.rhs(ctx, t, y.data(), ydot.data());
    benchmark::DoNotOptimize(ydot);
  }
}
void BM_RhsAdaptive(benchmark::State& st) {
  rhs_eval(st, ControllerKind::adaptive, SwitchRealisation::filippov);
}
void BM_RhsRobustSliding(benchmark::State& st) {
  rhs_eval(st, ControllerKind::robust, SwitchRealisation::filippov);
}
void BM_RhsRobustSampled(benchmark::State& st) {
  rhs_eval(st, ControllerKind::robust, SwitchRealisation::sampled);
}
BENCHMARK(BM_RhsAdaptive);
BENCHMARK(BM_RhsRobustSliding);
BENCHMARK(BM_RhsRobustSampled);

// solver.method by benchmark argument: 0 auto (the default), 1 bdf, 2 adams, 3 erk, 4 dirk.
IntegratorMethod method_arg(long a) {
  static constexpr IntegratorMethod m[] = {IntegratorMethod::automatic, IntegratorMethod::bdf,
                                           IntegratorMethod::adams, IntegratorMethod::erk,
                                           IntegratorMethod::dirk};
  return m[a];
}

void paper_run(benchmark::State& state, ControllerKind kind, SwitchRealisation r, bool series,
               IntegratorMethod method = IntegratorMethod::automatic) {
  Scenario s = paper_scenario();
  s.controller.kind = kind;
  s.controller.realisation = r;
  s.solver.method = method;
  RunOptions opt;
  opt.record_series = series;
  long steps = 0, rhs = 0;
  for (auto _ : state) {
    const RunResult res = simulate(s, opt);
    steps = res.summary.stats.steps;
    rhs = res.summary.stats.rhs_evals;
    benchmark::DoNotOptimize(res.summary.metrics.rms_position);
  }
  state.counters["steps"] = static_cast<double>(steps);
  state.counters["rhs_evals"] = static_cast<double>(rhs);
}

void BM_PaperRunAdaptive(benchmark::State& st) {
  paper_run(st, ControllerKind::adaptive, SwitchRealisation::filippov, st.range(0));
}
void BM_PaperRunRobustFilippov(benchmark::State& st) {
  paper_run(st, ControllerKind::robust, SwitchRealisation::filippov, st.range(0));
}
void BM_PaperRunRobustLayer(benchmark::State& st) {
  paper_run(st, ControllerKind::robust, SwitchRealisation::boundary_layer, st.range(0));
}
void BM_PaperRunRobustSampled1k(benchmark::State& st) {
  paper_run(st, ControllerKind::robust, SwitchRealisation::sampled, st.range(0));
}
// Every realisation by method (first argument: series, second: method_arg).
void BM_MethodAdaptive(benchmark::State& st) {
  paper_run(st, ControllerKind::adaptive, SwitchRealisation::filippov, st.range(0),
            method_arg(st.range(1)));
}
void BM_MethodRobustFilippov(benchmark::State& st) {
  paper_run(st, ControllerKind::robust, SwitchRealisation::filippov, st.range(0),
            method_arg(st.range(1)));
}
void BM_MethodRobustLayer(benchmark::State& st) {
  paper_run(st, ControllerKind::robust, SwitchRealisation::boundary_layer, st.range(0),
            method_arg(st.range(1)));
}
void BM_MethodRobustSampled1k(benchmark::State& st) {
  paper_run(st, ControllerKind::robust, SwitchRealisation::sampled, st.range(0),
            method_arg(st.range(1)));
}
// The physical rig of MODEL.md §11 (rig_scenario(): elastic plant, harmonic load, §11's gains),
// one run each; issue 11 wants the continuous controllers <= 10 ms (issue 9: <= 30 ms) and the
// sampled robust controller at 1 kHz <= 150 ms. Argument as above (1: series stored).
void rig_run(benchmark::State& state, ControllerKind kind, SwitchRealisation r, bool series,
             IntegratorMethod method = IntegratorMethod::automatic,
             SampleSwitching sampled_switching = SampleSwitching::sgn,
             LinearSolverKind linear_solver = LinearSolverKind::automatic) {
  Scenario s = rig_scenario(kind, r);
  s.solver.method = method;
  s.solver.linear_solver = linear_solver;
  s.controller.sample_switching = sampled_switching;
  RunOptions opt;
  opt.record_series = series;
  long steps = 0, rhs = 0, jac = 0;
  double end = 0.0;
  for (auto _ : state) {
    const RunResult res = simulate(s, opt);
    steps = res.summary.stats.steps;
    rhs = res.summary.stats.rhs_evals;
    jac = res.summary.stats.jac_evals;
    end = res.summary.t_end;
    benchmark::DoNotOptimize(res.summary.metrics.rms_position);
  }
  state.counters["steps"] = static_cast<double>(steps);
  state.counters["rhs_evals"] = static_cast<double>(rhs);
  state.counters["jac_evals"] = static_cast<double>(jac);
  state.counters["t_end"] = end;  // s: the horizon, or where the run stopped
}
void BM_RigRunAdaptive(benchmark::State& st) {
  rig_run(st, ControllerKind::adaptive, SwitchRealisation::boundary_layer, st.range(0));
}
// The adaptive rig run with the Schur-complement Newton solver (solver.linear_solver = "schur",
// an option: the estimates' 18 states eliminated first, 24 x 24 instead of 42 x 42).
void BM_RigRunAdaptiveSchur(benchmark::State& st) {
  rig_run(st, ControllerKind::adaptive, SwitchRealisation::boundary_layer, st.range(0),
          IntegratorMethod::automatic, SampleSwitching::sgn, LinearSolverKind::schur);
}
void BM_RigRunRobustLayer(benchmark::State& st) {
  rig_run(st, ControllerKind::robust, SwitchRealisation::boundary_layer, st.range(0));
}
// The same with solver.method = "adams" (an option: on this soft rig Adams is faster and more
// accurate than BDF, on stiffer rigs slower; docs/performance.md, "Eleventh session").
void BM_RigRunRobustLayerAdams(benchmark::State& st) {
  rig_run(st, ControllerKind::robust, SwitchRealisation::boundary_layer, st.range(0),
          IntegratorMethod::adams);
}
void BM_RigRunRobustSampled1k(benchmark::State& st) {
  rig_run(st, ControllerKind::robust, SwitchRealisation::sampled, st.range(0));
}
// The same with sat(s_k / phi) in the samples (controller.sample_switching = "boundary_layer",
// issue 12's sampled validation): the sgn(s_k) row above loses the rig at 0.38 s (a winch winds
// its wire in), so it is not the 10 s run issue 11's 150 ms row measures; this one is.
void BM_RigRunRobustSampled1kLayer(benchmark::State& st) {
  rig_run(st, ControllerKind::robust, SwitchRealisation::sampled, st.range(0),
          IntegratorMethod::automatic, SampleSwitching::boundary_layer);
}
BENCHMARK(BM_RigRunAdaptive)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RigRunAdaptiveSchur)->Arg(0)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RigRunRobustLayer)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RigRunRobustLayerAdams)->Arg(0)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RigRunRobustSampled1k)->Arg(0)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RigRunRobustSampled1kLayer)->Arg(0)->Unit(benchmark::kMillisecond);

// Argument: 1 = store the time series (10 ms grid), 0 = summary only.
BENCHMARK(BM_PaperRunAdaptive)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_PaperRunRobustFilippov)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_PaperRunRobustLayer)->Arg(0)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_PaperRunRobustSampled1k)->Arg(0)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MethodAdaptive)->ArgsProduct({{0}, {1, 2, 3, 4}})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MethodRobustFilippov)->ArgsProduct({{0}, {1, 2, 3, 4}})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MethodRobustLayer)->ArgsProduct({{0}, {1, 2, 3, 4}})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MethodRobustSampled1k)->ArgsProduct({{0}, {1, 3, 4}})->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
