// The engine's builds of SUNDIALS' serial kernels (src/sundials_kernels.hpp, issue 11) against
// the library's own: every vector operation in every special case, the dense matrix operations
// and the dense LU, bit for bit; then whole runs on every integrator path, bit for bit. And the
// ERK dense output of degree 3 against ARKODE's default (5) on sampled runs.
#include <gtest/gtest.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <vector>

#include "../src/sundials_kernels.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/simulation.hpp"

namespace wiresim {
namespace {

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

struct Context {
  Context() { EXPECT_EQ(SUNContext_Create(nullptr, &ctx), 0); }
  ~Context() { SUNContext_Free(&ctx); }
  SUNContext ctx = nullptr;
};

// Two families of vectors of length n with the same contents: `lib` with SUNDIALS' serial
// operations, `eng` with the engine's.
struct Pair {
  Pair(int n, int count, SUNContext ctx, std::mt19937& rng) {
    std::uniform_real_distribution<double> u(-3.0, 3.0);
    N_Vector proto_lib = N_VNew_Serial(n, ctx);
    N_Vector proto_eng = N_VNew_Serial(n, ctx);
    sundials_kernels::use_engine_vector_ops(proto_eng);
    for (int v = 0; v < count; ++v) {
      lib.push_back(N_VClone(proto_lib));
      eng.push_back(N_VClone(proto_eng));  // a clone: the engine's operations are inherited
      for (int i = 0; i < n; ++i) {
        // Zeros, signed zeros and repeated values besides random ones (the special cases).
        const double x = i % 7 == 3 ? 0.0 : (i % 11 == 5 ? -0.0 : u(rng));
        NV_Ith_S(lib[v], i) = NV_Ith_S(eng[v], i) = x;
      }
    }
    N_VDestroy(proto_lib);
    N_VDestroy(proto_eng);
  }
  ~Pair() {
    for (auto* v : lib) N_VDestroy(v);
    for (auto* v : eng) N_VDestroy(v);
  }
  void expect_same(const char* what) const {
    for (std::size_t v = 0; v < lib.size(); ++v)
      for (sunindextype i = 0; i < N_VGetLength(lib[v]); ++i)
        ASSERT_TRUE(same_bits(NV_Ith_S(lib[v], i), NV_Ith_S(eng[v], i)))
            << what << ": vector " << v << " entry " << i << ": " << NV_Ith_S(lib[v], i)
            << " != " << NV_Ith_S(eng[v], i);
  }
  std::vector<N_Vector> lib, eng;
};

TEST(SundialsKernels, VectorOperationsGiveTheLibrarysBitsInEveryCase) {
  Context c;
  std::mt19937 rng(11);
  const double coefficients[] = {1.0, -1.0, 0.0, 2.5, -2.5, 0.3, 1e-7, -4.0};
  for (int n : {1, 7, 12, 30}) {
    Pair p(n, 6, c.ctx, rng);
    // N_VLinearSum: every pair of coefficients, with z distinct, z = x and z = y.
    for (double a : coefficients)
      for (double b : coefficients)
        for (int alias = 0; alias < 3; ++alias) {
          const int z = alias == 0 ? 2 : alias == 1 ? 0 : 1;
          N_VLinearSum(a, p.lib[0], b, p.lib[1], p.lib[z]);
          N_VLinearSum(a, p.eng[0], b, p.eng[1], p.eng[z]);
          p.expect_same("N_VLinearSum");
          // keep the magnitudes bounded
          N_VScale(0.5, p.lib[z], p.lib[z]);
          N_VScale(0.5, p.eng[z], p.eng[z]);
        }
    for (double a : coefficients) {
      N_VScale(a, p.lib[3], p.lib[4]);
      N_VScale(a, p.eng[3], p.eng[4]);
      N_VScale(a, p.lib[4], p.lib[4]);
      N_VScale(a, p.eng[4], p.eng[4]);
      N_VAddConst(p.lib[3], a, p.lib[5]);
      N_VAddConst(p.eng[3], a, p.eng[5]);
      N_VCompare(std::abs(a), p.lib[3], p.lib[4]);
      N_VCompare(std::abs(a), p.eng[3], p.eng[4]);
      p.expect_same("N_VScale / N_VAddConst / N_VCompare");
    }
    N_VProd(p.lib[0], p.lib[1], p.lib[2]);
    N_VProd(p.eng[0], p.eng[1], p.eng[2]);
    N_VAbs(p.lib[2], p.lib[3]);
    N_VAbs(p.eng[2], p.eng[3]);
    N_VConst(0.75, p.lib[4]);
    N_VConst(0.75, p.eng[4]);
    N_VDiv(p.lib[0], p.lib[4], p.lib[5]);
    N_VDiv(p.eng[0], p.eng[4], p.eng[5]);
    p.expect_same("N_VProd / N_VAbs / N_VConst / N_VDiv");
    // N_VInv and N_VInvTest (on a vector without zeros, and on one with).
    N_VAddConst(p.lib[3], 0.5, p.lib[4]);
    N_VAddConst(p.eng[3], 0.5, p.eng[4]);
    N_VInv(p.lib[4], p.lib[5]);
    N_VInv(p.eng[4], p.eng[5]);
    EXPECT_EQ(N_VInvTest(p.lib[4], p.lib[1]), N_VInvTest(p.eng[4], p.eng[1]));
    EXPECT_EQ(N_VInvTest(p.lib[0], p.lib[2]), N_VInvTest(p.eng[0], p.eng[2]));
    p.expect_same("N_VInv / N_VInvTest");
    // Reductions.
    EXPECT_TRUE(same_bits(N_VDotProd(p.lib[0], p.lib[1]), N_VDotProd(p.eng[0], p.eng[1])));
    EXPECT_TRUE(same_bits(N_VMaxNorm(p.lib[0]), N_VMaxNorm(p.eng[0])));
    EXPECT_TRUE(same_bits(N_VWrmsNorm(p.lib[0], p.lib[3]), N_VWrmsNorm(p.eng[0], p.eng[3])));
    EXPECT_TRUE(same_bits(N_VWrmsNormMask(p.lib[0], p.lib[3], p.lib[1]),
                          N_VWrmsNormMask(p.eng[0], p.eng[3], p.eng[1])));
    EXPECT_TRUE(same_bits(N_VMin(p.lib[0]), N_VMin(p.eng[0])));
    EXPECT_TRUE(same_bits(N_VWL2Norm(p.lib[0], p.lib[3]), N_VWL2Norm(p.eng[0], p.eng[3])));
    EXPECT_TRUE(same_bits(N_VL1Norm(p.lib[0]), N_VL1Norm(p.eng[0])));
    EXPECT_TRUE(same_bits(N_VMinQuotient(p.lib[0], p.lib[1]), N_VMinQuotient(p.eng[0], p.eng[1])));
    EXPECT_EQ(N_VConstrMask(p.lib[1], p.lib[0], p.lib[5]),
              N_VConstrMask(p.eng[1], p.eng[0], p.eng[5]));
    p.expect_same("N_VConstrMask");
    // The fused operations against SUNDIALS' generic fallback (the library vector has none).
    for (int nvec = 1; nvec <= 5; ++nvec) {
      double cv[5] = {1.0, -0.5, -1.0, 0.25, 3.0};
      N_VLinearCombination(nvec, cv, p.lib.data(), p.lib[5]);
      N_VLinearCombination(nvec, cv, p.eng.data(), p.eng[5]);
      p.expect_same("N_VLinearCombination");
      N_VLinearCombination(nvec, cv, p.lib.data(), p.lib[0]);  // z = X[0]
      N_VLinearCombination(nvec, cv, p.eng.data(), p.eng[0]);
      p.expect_same("N_VLinearCombination in place");
      N_VScaleAddMulti(nvec, cv, p.lib[5], p.lib.data(), p.lib.data());  // Y = Z
      N_VScaleAddMulti(nvec, cv, p.eng[5], p.eng.data(), p.eng.data());
      p.expect_same("N_VScaleAddMulti");
      N_VScale(0.5, p.lib[0], p.lib[0]);
      N_VScale(0.5, p.eng[0], p.eng[0]);
    }
  }
}

TEST(SundialsKernels, DenseMatrixAndLuGiveTheLibrarysBits) {
  Context c;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int n : {1, 3, 12, 30}) {
    SUNMatrix a_lib = SUNDenseMatrix(n, n, c.ctx), a_eng = SUNDenseMatrix(n, n, c.ctx);
    sundials_kernels::use_engine_matrix_ops(a_eng);
    SUNMatrix s_lib = SUNMatClone(a_lib), s_eng = SUNMatClone(a_eng);  // as CVODE's saved J
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i)
        SM_ELEMENT_D(s_lib, i, j) = SM_ELEMENT_D(s_eng, i, j) = (i + j) % 5 == 2 ? 0.0 : u(rng);
    // M = I - gamma J as CVODE forms it: copy, then scale and add the identity.
    ASSERT_EQ(SUNMatCopy(s_lib, a_lib), 0);
    ASSERT_EQ(SUNMatCopy(s_eng, a_eng), 0);
    ASSERT_EQ(SUNMatScaleAddI(-0.37, a_lib), 0);
    ASSERT_EQ(SUNMatScaleAddI(-0.37, a_eng), 0);
    for (sunindextype k = 0; k < n * n; ++k)
      ASSERT_TRUE(same_bits(SM_DATA_D(a_lib)[k], SM_DATA_D(a_eng)[k]));
    N_Vector x_lib = N_VNew_Serial(n, c.ctx), x_eng = N_VNew_Serial(n, c.ctx);
    N_Vector b = N_VNew_Serial(n, c.ctx);
    for (int i = 0; i < n; ++i) NV_Ith_S(b, i) = u(rng);
    SUNLinearSolver lib = SUNLinSol_Dense(x_lib, a_lib, c.ctx);
    SUNLinearSolver eng = sundials_kernels::engine_dense_lu(n, c.ctx);
    ASSERT_EQ(SUNLinSolSetup(lib, a_lib), SUNLS_SUCCESS);
    ASSERT_EQ(SUNLinSolSetup(eng, a_eng), SUNLS_SUCCESS);
    for (sunindextype k = 0; k < n * n; ++k)  // the factors, pivoted alike
      ASSERT_TRUE(same_bits(SM_DATA_D(a_lib)[k], SM_DATA_D(a_eng)[k])) << "n = " << n;
    ASSERT_EQ(SUNLinSolSolve(lib, a_lib, x_lib, b, 0.0), SUNLS_SUCCESS);
    ASSERT_EQ(SUNLinSolSolve(eng, a_eng, x_eng, b, 0.0), SUNLS_SUCCESS);
    for (int i = 0; i < n; ++i) ASSERT_TRUE(same_bits(NV_Ith_S(x_lib, i), NV_Ith_S(x_eng, i)));
    // And the solution solves the system (a check on both).
    ASSERT_EQ(SUNMatCopy(s_lib, a_lib), 0);
    ASSERT_EQ(SUNMatScaleAddI(-0.37, a_lib), 0);
    for (int i = 0; i < n; ++i) {
      double r = -NV_Ith_S(b, i);
      for (int j = 0; j < n; ++j) r += SM_ELEMENT_D(a_lib, i, j) * NV_Ith_S(x_eng, j);
      EXPECT_NEAR(r, 0.0, 1e-10);
    }
    // A singular matrix: the same recoverable failure.
    SUNMatZero(a_lib);
    SUNMatZero(a_eng);
    EXPECT_EQ(SUNLinSolSetup(lib, a_lib), SUNLS_LUFACT_FAIL);
    EXPECT_EQ(SUNLinSolSetup(eng, a_eng), SUNLS_LUFACT_FAIL);
    SUNLinSolFree(lib);
    SUNLinSolFree(eng);
    N_VDestroy(x_lib);
    N_VDestroy(x_eng);
    N_VDestroy(b);
    SUNMatDestroy(a_lib);
    SUNMatDestroy(a_eng);
    SUNMatDestroy(s_lib);
    SUNMatDestroy(s_eng);
  }
}

struct RunCase {
  const char* name;
  bool rig;
  ControllerKind kind;
  SwitchRealisation realisation;
  IntegratorMethod method;
};

class EngineKernels : public ::testing::TestWithParam<RunCase> {};

// Whole runs on every integrator path: the engine's kernels and the library's give the same
// bits in every stored channel and in the summary.
TEST_P(EngineKernels, WholeRunsGiveTheLibrarysBits) {
  const RunCase c = GetParam();
  Scenario s = c.rig ? rig_scenario(c.kind, c.realisation) : paper_scenario();
  s.controller.kind = c.kind;
  s.controller.realisation = c.realisation;
  s.solver.method = c.method;
  s.solver.horizon = std::min(s.solver.horizon, 4.0);
  s.output.interval = 0.01;
  Scenario lib = s;
  lib.solver.library_kernels = true;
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
    s.output.interval = 0.01;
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
