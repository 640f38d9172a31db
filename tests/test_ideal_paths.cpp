// Issue 11, the ideal plant's paths (docs/performance.md, "Fourth pass"): whole runs with the
// engine's SUNDIALS kernels (src/sundials_fast.hpp) against the library's own on every
// integrator path, bit for bit (with the head interpolation, the shared LU of B and the shared
// sin/cos of this pass in both); the ERK dense output of degree 3 against ARKODE's default (5)
// on sampled runs.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>

#include "wiresim/scenario.hpp"
#include "wiresim/simulation.hpp"

namespace wiresim {
namespace {

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

struct RunCase {
  const char* name;
  bool rig;
  ControllerKind kind;
  SwitchRealisation realisation;
  IntegratorMethod method;
};

class EngineKernels : public ::testing::TestWithParam<RunCase> {};

// Whole runs on every integrator path (bdf, adams, erk, dirk, the rig's Eigen LU): the engine's
// kernels and the library's give the same bits in every stored channel and in the summary.
TEST_P(EngineKernels, WholeRunsGiveTheLibrarysBits) {
  const RunCase c = GetParam();
  Scenario s = c.rig ? rig_scenario(c.kind, c.realisation) : paper_scenario();
  s.controller.kind = c.kind;
  s.controller.realisation = c.realisation;
  s.solver.method = c.method;
  s.solver.horizon = std::min(s.solver.horizon, 4.0);
  s.output.interval = 0.01;
  Scenario lib = s;
  lib.solver.fast_kernels = false;
  const RunResult a = simulate(lib, {"library", true});
  const RunResult b = simulate(s, {"engine", true});
  EXPECT_EQ(a.summary.status, b.summary.status);
  EXPECT_EQ(a.summary.stats.steps, b.summary.stats.steps);
  EXPECT_EQ(a.summary.stats.rhs_evals, b.summary.stats.rhs_evals);
  EXPECT_EQ(a.summary.stats.jac_evals, b.summary.stats.jac_evals);
  EXPECT_TRUE(same_bits(a.summary.metrics.rms_position, b.summary.metrics.rms_position));
  EXPECT_TRUE(same_bits(a.summary.metrics.max_attitude, b.summary.metrics.max_attitude));
  EXPECT_TRUE(same_bits(a.summary.assumptions.min_tension, b.summary.assumptions.min_tension));
  ASSERT_EQ(a.series.size(), b.series.size());
  std::size_t compared = 0;
  for (std::size_t k = 0; k < a.series.size(); ++k) {
    ASSERT_EQ(a.series[k].name, b.series[k].name);
    ASSERT_EQ(a.series[k].data.size(), b.series[k].data.size());
    for (std::size_t i = 0; i < a.series[k].data.size(); ++i, ++compared)
      ASSERT_TRUE(same_bits(a.series[k].data[i], b.series[k].data[i]))
          << c.name << ": channel " << a.series[k].name << " entry " << i;
  }
  EXPECT_GT(compared, 1000u);
}

INSTANTIATE_TEST_SUITE_P(
    Paths, EngineKernels,
    ::testing::Values(RunCase{"paper_adaptive_bdf", false, ControllerKind::adaptive,
                              SwitchRealisation::filippov, IntegratorMethod::bdf},
                      RunCase{"paper_filippov_bdf", false, ControllerKind::robust,
                              SwitchRealisation::filippov, IntegratorMethod::bdf},
                      RunCase{"paper_layer_bdf", false, ControllerKind::robust,
                              SwitchRealisation::boundary_layer, IntegratorMethod::bdf},
                      RunCase{"paper_adaptive_adams", false, ControllerKind::adaptive,
                              SwitchRealisation::filippov, IntegratorMethod::adams},
                      RunCase{"paper_sampled_erk", false, ControllerKind::robust,
                              SwitchRealisation::sampled, IntegratorMethod::erk},
                      RunCase{"paper_sampled_dirk", false, ControllerKind::robust,
                              SwitchRealisation::sampled, IntegratorMethod::dirk},
                      RunCase{"rig_adaptive_bdf_eigen", true, ControllerKind::adaptive,
                              SwitchRealisation::boundary_layer, IntegratorMethod::bdf}),
    [](const auto& info) { return std::string(info.param.name); });

// ERK's dense output of degree 3 (the default, no extra right-hand side) against ARKODE's
// default degree 5 for Dormand-Prince: at 1 kHz the samples fall on the metric grid and the
// runs agree bit for bit; at 500 Hz every other grid point falls inside a segment and is
// interpolated; the two agree far inside the study's tolerance (cubic Hermite: error O(h^4) per 2
// ms segment).
TEST(ArkodeDenseOutput, CubicHermiteAgreesWithQuinticOnSampledRuns) {
  for (double rate : {1000.0, 500.0}) {
    Scenario s = paper_scenario();
    s.controller.kind = ControllerKind::robust;
    s.controller.realisation = SwitchRealisation::sampled;
    s.controller.sample_rate = rate;
    s.output.interval = 0.001;  // every metric-grid point, the interpolated ones included
    Scenario quintic = s;
    quintic.solver.hermite_degree = 5;
    const RunResult a = simulate(quintic, {"degree5", true});
    const RunResult b = simulate(s, {"degree3", true});
    ASSERT_EQ(a.summary.status, RunStatus::ok) << a.summary.message;
    ASSERT_EQ(b.summary.status, RunStatus::ok) << b.summary.message;
    // 10 000 samples: one extra right-hand side per segment saved by the cubic.
    EXPECT_LT(b.summary.stats.rhs_evals, a.summary.stats.rhs_evals);
    const double ra = a.summary.metrics.rms_position, rb = b.summary.metrics.rms_position;
    EXPECT_NEAR(rb, ra, 0.01 * ra) << "rate " << rate;
    EXPECT_NEAR(b.summary.metrics.max_position, a.summary.metrics.max_position,
                0.01 * a.summary.metrics.max_position);
    if (rate == 1000.0) {
      EXPECT_TRUE(same_bits(ra, rb));
      EXPECT_EQ(a.summary.stats.rhs_evals - b.summary.stats.rhs_evals, 10000);
    }
    const Channel* qa = a.find("q");
    const Channel* qb = b.find("q");
    ASSERT_TRUE(qa && qb);
    ASSERT_EQ(qa->data.size(), qb->data.size());
    double d = 0.0;
    for (std::size_t k = 0; k < qa->data.size(); ++k)
      d = std::max(d, std::abs(qa->data[k] - qb->data[k]));
    std::printf("sample rate %.0f Hz: max |q_3 - q_5| = %.3g, rhs %ld / %ld\n", rate, d,
                b.summary.stats.rhs_evals, a.summary.stats.rhs_evals);
    EXPECT_LT(d, 10.0 * s.solver.rtol);
  }
}

}  // namespace
}  // namespace wiresim
