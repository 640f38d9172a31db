// Issue 11, the ideal plant's paths (docs/performance.md, "Fourth pass"): the ERK dense output
// of degree 3 against ARKODE's default (5) on sampled runs. (The engine's kernels against the
// library's on every integrator path: FastKernelRuns, test_sundials_fast.cpp.)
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
