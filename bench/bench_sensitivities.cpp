// Google Benchmark: the cost of one gradient by CVODES forward sensitivities (issue 12,
// docs/tuning.md "Cost of one gradient"), in units of one plain run of the same scenario,
// against N + 1 (forward differences) and 2N (central differences) plain runs.
//   cmake -S . -B build -DWIRESIM_BUILD_BENCHMARKS=ON && cmake --build build -j2 --target
//   wiresim_sens_bench && build/bench/wiresim_sens_bench
// The scenario is tests/test_sensitivities.cpp's: the paper scenario off its reference, 0.44 s,
// rtol 1e-10, atol 1e-13, N = 4 gains. Arguments: realisation (0 boundary layer, 1 adaptive;
// on the elastic plant, the rig of MODEL.md §11 as in the sensitivity test: 2 adaptive as given,
// 3 adaptive released with its wires slack, slack -> taut events, 4 boundary layer as given,
// passing command poles), error control on the sensitivities (0/1), staggered corrector (0/1).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <ctime>
#include <string>
#include <vector>

#include "wiresim/scenario.hpp"
#include "wiresim/simulation.hpp"
#include "wiresim/simulator.hpp"

namespace {

using namespace wiresim;

Scenario sens_scenario(int kind) {
  if (kind >= 2) {
    Scenario s = rig_scenario(kind == 4 ? ControllerKind::robust : ControllerKind::adaptive,
                              SwitchRealisation::boundary_layer);
    s.solver.horizon = 0.44;
    s.solver.rtol = 1e-10;
    s.solver.atol = 1e-13;
    s.output.interval = 0.02;
    s.initial.pose_offset << 0.02, -0.01, 0.015, 0.01, -0.02, 0.03;
    if (kind == 3) {
      s.plant.initial_slack_set = true;
      s.plant.initial_slack << 0.07, 0.065, 0.075;
    }
    return s;
  }
  const bool adaptive = kind == 1;
  Scenario s = paper_scenario();
  s.controller.kind = adaptive ? ControllerKind::adaptive : ControllerKind::robust;
  s.controller.realisation =
      adaptive ? SwitchRealisation::filippov : SwitchRealisation::boundary_layer;
  s.reference.duration = 1.0;
  s.solver.horizon = 0.44;
  s.solver.rtol = 1e-10;
  s.solver.atol = 1e-13;
  s.output.interval = 0.02;
  s.initial.pose_offset << 0.02, -0.01, 0.015, 0.01, -0.02, 0.03;
  return s;
}

std::vector<std::string> sens_keys(int kind) {
  if (kind >= 1 && kind <= 3)
    return {"controller.lambda.attitude", "controller.kd.position",
            "controller.adaptation_rate.mass", "controller.adaptation_rate.force"};
  return {"controller.lambda.position", "controller.kd.attitude", "controller.eta.position",
          "controller.boundary_layer.attitude"};
}

// Process CPU time (the machine is shared: wall time is not a measure of work).
double cpu_now() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }

// CPU seconds of one plain run (mean of 5).
double plain_seconds(const Scenario& s) {
  const double t0 = cpu_now();
  for (int i = 0; i < 5; ++i) benchmark::DoNotOptimize(simulate(s));
  return (cpu_now() - t0) / 5;
}

void BM_PlainRun(benchmark::State& state) {
  const Scenario s = sens_scenario(static_cast<int>(state.range(0)));
  long rhs = 0, steps = 0;
  for (auto _ : state) {
    const RunResult r = simulate(s);
    rhs = r.summary.stats.rhs_evals;
    steps = r.summary.stats.steps;
  }
  state.counters["rhs_evals"] = static_cast<double>(rhs);
  state.counters["steps"] = static_cast<double>(steps);
}
BENCHMARK(BM_PlainRun)->Arg(0)->Arg(1)->Arg(2)->Arg(3)->Arg(4)->Unit(benchmark::kMillisecond);

void BM_Sensitivities(benchmark::State& state) {
  const int kind = static_cast<int>(state.range(0));
  const Scenario s = sens_scenario(kind);
  const std::vector<std::string> keys = sens_keys(kind);
  SensitivityResult::Settings settings;
  settings.error_control = state.range(1) == 1;
  settings.staggered = state.range(2) == 1;
  const double plain = plain_seconds(s);
  long rhs = 0, steps = 0;
  double total = 0.0;
  long n = 0;
  for (auto _ : state) {
    const double t0 = cpu_now();
    const SensitivityResult r = simulate_sensitivities(s, keys, {}, settings);
    total += cpu_now() - t0;
    if (r.run.summary.status != RunStatus::ok) state.SkipWithError(r.run.summary.message.c_str());
    rhs = r.run.summary.stats.rhs_evals;
    steps = r.run.summary.stats.steps;
    ++n;
  }
  state.counters["rhs_evals"] = static_cast<double>(rhs);
  state.counters["steps"] = static_cast<double>(steps);
  // One gradient in plain runs, CPU time (the target: <= N + 1 = 5; central differences 2N = 8).
  state.counters["plain_runs"] = n ? total / n / plain : 0.0;
}
BENCHMARK(BM_Sensitivities)
    ->ArgNames({"kind", "errcon", "staggered"})
    ->Args({0, 1, 0})
    ->Args({0, 1, 1})
    ->Args({0, 0, 0})
    ->Args({0, 0, 1})
    ->Args({1, 1, 0})
    ->Args({1, 1, 1})
    ->Args({1, 0, 0})
    ->Args({1, 0, 1})
    ->Args({2, 1, 0})
    ->Args({2, 0, 1})
    ->Args({3, 1, 0})
    ->Args({3, 0, 1})
    ->Args({4, 1, 0})
    ->Args({4, 0, 1})
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
