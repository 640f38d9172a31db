// The engine's own SUNDIALS kernels (src/sundials_fast.hpp) against the library's: every
// operation bit for bit on random data, in every special case the library distinguishes, and
// whole runs (solver.fast_kernels = false selects the library's operations) bit for bit.
#include <gtest/gtest.h>
#include <sunlinsol/sunlinsol_dense.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "../src/sundials_fast.hpp"
#include "wiresim/geometry.hpp"
#include "wiresim/rotation.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/simulation.hpp"

namespace wiresim {
namespace {

constexpr sunindextype kN = 42;  // the elastic plant's closed loop with the adaptive law

struct Ctx {
  Ctx() { SUNContext_Create(nullptr, &ctx); }
  ~Ctx() { SUNContext_Free(&ctx); }
  SUNContext ctx = nullptr;
};

bool same_bits(const double* a, const double* b, std::size_t n) {
  return std::memcmp(a, b, n * sizeof(double)) == 0;
}

// Two families of vectors with the same contents: the library's operations and the fast ones.
struct VectorPair {
  VectorPair(SUNContext ctx, std::mt19937& rng) {
    lib = N_VNew_Serial(kN, ctx);
    fast = N_VNew_Serial(kN, ctx);
    sundials_fast::use_fast_vector_ops(fast);
    std::uniform_real_distribution<double> u(-3.0, 3.0);
    for (sunindextype i = 0; i < kN; ++i) {
      const double v = u(rng) * std::pow(10.0, static_cast<int>(u(rng) * 3));
      NV_Ith_S(lib, i) = v;
      NV_Ith_S(fast, i) = v;
    }
  }
  ~VectorPair() {
    N_VDestroy(lib);
    N_VDestroy(fast);
  }
  bool same() const { return same_bits(NV_DATA_S(lib), NV_DATA_S(fast), kN); }
  N_Vector lib, fast;
};

TEST(FastKernels, LinearSumHasTheLibrarysBitsInEverySpecialCase) {
  Ctx c;
  std::mt19937 rng(11);
  const double k = 0.7310585786300049, m = -2.3e-3;
  const double coef[][2] = {{1, 1}, {1, -1}, {-1, 1}, {1, k}, {k, 1}, {-1, k},  {k, -1},
                            {k, k}, {k, -k}, {k, m},  {0, k}, {k, 0}, {-1, -1}, {1, 0}};
  int cases = 0;
  for (const auto& ab : coef) {
    for (int alias = 0; alias < 3; ++alias) {  // z separate, z == x, z == y
      VectorPair x(c.ctx, rng), y(c.ctx, rng), z(c.ctx, rng);
      N_Vector zl = alias == 1 ? x.lib : alias == 2 ? y.lib : z.lib;
      N_Vector zf = alias == 1 ? x.fast : alias == 2 ? y.fast : z.fast;
      N_VLinearSum(ab[0], x.lib, ab[1], y.lib, zl);
      N_VLinearSum(ab[0], x.fast, ab[1], y.fast, zf);
      EXPECT_TRUE(x.same() && y.same() && z.same())
          << "a = " << ab[0] << ", b = " << ab[1] << ", alias " << alias;
      ++cases;
    }
  }
  EXPECT_EQ(cases, 42);
}

TEST(FastKernels, OtherVectorOperationsHaveTheLibrarysBits) {
  Ctx c;
  std::mt19937 rng(12);
  for (const double s : {1.0, -1.0, 0.3, -7.5e4}) {
    VectorPair x(c.ctx, rng), z(c.ctx, rng);
    N_VScale(s, x.lib, z.lib);
    N_VScale(s, x.fast, z.fast);
    EXPECT_TRUE(z.same()) << "scale " << s;
    N_VScale(s, x.lib, x.lib);  // in place
    N_VScale(s, x.fast, x.fast);
    EXPECT_TRUE(x.same()) << "scale in place " << s;
  }
  VectorPair x(c.ctx, rng), y(c.ctx, rng), z(c.ctx, rng);
  N_VProd(x.lib, y.lib, z.lib), N_VProd(x.fast, y.fast, z.fast);
  EXPECT_TRUE(z.same());
  N_VDiv(x.lib, y.lib, z.lib), N_VDiv(x.fast, y.fast, z.fast);
  EXPECT_TRUE(z.same());
  N_VAbs(x.lib, z.lib), N_VAbs(x.fast, z.fast);
  EXPECT_TRUE(z.same());
  N_VInv(y.lib, z.lib), N_VInv(y.fast, z.fast);
  EXPECT_TRUE(z.same());
  N_VAddConst(x.lib, 0.125, z.lib), N_VAddConst(x.fast, 0.125, z.fast);
  EXPECT_TRUE(z.same());
  N_VCompare(1.5, x.lib, z.lib), N_VCompare(1.5, x.fast, z.fast);
  EXPECT_TRUE(z.same());
  N_VConst(-0.25, z.lib), N_VConst(-0.25, z.fast);
  EXPECT_TRUE(z.same());
  // reductions: the same sums in the same order
  EXPECT_EQ(N_VDotProd(x.lib, y.lib), N_VDotProd(x.fast, y.fast));
  EXPECT_EQ(N_VMaxNorm(x.lib), N_VMaxNorm(x.fast));
  EXPECT_EQ(N_VWrmsNorm(x.lib, y.lib), N_VWrmsNorm(x.fast, y.fast));
  EXPECT_EQ(N_VWSqrSumLocal(x.lib, y.lib), N_VWSqrSumLocal(x.fast, y.fast));
  // The fast table is inherited by clones (CVODE's internal vectors are clones of y).
  N_Vector cl = N_VClone(x.fast);
  EXPECT_EQ(cl->ops->nvlinearsum, x.fast->ops->nvlinearsum);
  EXPECT_NE(cl->ops->nvlinearsum, x.lib->ops->nvlinearsum);
  N_VDestroy(cl);
}

void random_matrix(SUNMatrix a, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  double* d = SUNDenseMatrix_Data(a);
  for (sunindextype i = 0; i < SUNDenseMatrix_LData(a); ++i) d[i] = u(rng);
}

TEST(FastKernels, MatrixCopyAndScaleAddIdentityHaveTheLibrarysBits) {
  Ctx c;
  std::mt19937 rng(13);
  SUNMatrix lib = SUNDenseMatrix(kN, kN, c.ctx), fast = SUNDenseMatrix(kN, kN, c.ctx);
  sundials_fast::use_fast_matrix_ops(fast);
  random_matrix(lib, rng);
  SUNMatCopy(lib, fast);  // the library's copy into the fast matrix
  SUNMatScaleAddI(-0.0123, lib);
  SUNMatScaleAddI(-0.0123, fast);
  EXPECT_TRUE(same_bits(SUNDenseMatrix_Data(lib), SUNDenseMatrix_Data(fast), kN * kN));
  SUNMatrix saved = SUNMatClone(fast);  // what CVODE's savedJ is
  EXPECT_EQ(saved->ops->scaleaddi, fast->ops->scaleaddi);
  SUNMatCopy(fast, saved);
  EXPECT_TRUE(same_bits(SUNDenseMatrix_Data(saved), SUNDenseMatrix_Data(fast), kN * kN));
  SUNMatZero(saved);
  EXPECT_EQ(SUNDenseMatrix_Data(saved)[7], 0.0);
  SUNMatDestroy(saved);
  SUNMatDestroy(lib);
  SUNMatDestroy(fast);
}

struct RunCase {
  const char* name;
  bool rig;
  ControllerKind kind;
  SwitchRealisation realisation;
  IntegratorMethod method = IntegratorMethod::automatic;
  double horizon = 10.0;
};

class FastKernelRuns : public ::testing::TestWithParam<RunCase> {};

// Whole 10 s runs with the library's operations and with the engine's: every stored channel,
// every counter and the summary the same bits.
TEST_P(FastKernelRuns, RunsAreBitForBitThoseOfSundialsOwnOperations) {
  const RunCase c = GetParam();
  Scenario fast = c.rig ? rig_scenario(c.kind, c.realisation) : paper_scenario();
  if (!c.rig) {
    fast.controller.kind = c.kind;
    fast.controller.realisation = c.realisation;
  }
  fast.output.interval = 0.01;
  fast.solver.method = c.method;
  fast.solver.horizon = std::min(fast.solver.horizon, c.horizon);
  Scenario plain = fast;
  plain.solver.fast_kernels = false;
  const RunResult a = simulate(plain, {"plain", true});
  const RunResult b = simulate(fast, {"fast", true});
  ASSERT_EQ(a.summary.status, RunStatus::ok) << a.summary.message;
  ASSERT_EQ(b.summary.status, RunStatus::ok) << b.summary.message;
  EXPECT_EQ(a.summary.stats.steps, b.summary.stats.steps);
  EXPECT_EQ(a.summary.stats.rhs_evals, b.summary.stats.rhs_evals);
  EXPECT_EQ(a.summary.stats.jac_evals, b.summary.stats.jac_evals);
  EXPECT_EQ(a.summary.stats.lin_setups, b.summary.stats.lin_setups);
  EXPECT_EQ(a.summary.stats.nonlin_iters, b.summary.stats.nonlin_iters);
  EXPECT_EQ(a.summary.stats.err_test_fails, b.summary.stats.err_test_fails);
  EXPECT_EQ(a.summary.metrics.rms_position, b.summary.metrics.rms_position);
  EXPECT_EQ(a.summary.metrics.max_attitude, b.summary.metrics.max_attitude);
  EXPECT_TRUE(same_bits(&a.summary.assumptions.min_tension, &b.summary.assumptions.min_tension, 1));
  // every stored channel, entry by entry
  ASSERT_EQ(a.series.size(), b.series.size());
  std::size_t compared = 0;
  for (std::size_t k = 0; k < a.series.size(); ++k) {
    ASSERT_EQ(a.series[k].name, b.series[k].name);
    ASSERT_EQ(a.series[k].data.size(), b.series[k].data.size()) << a.series[k].name;
    EXPECT_TRUE(
        same_bits(a.series[k].data.data(), b.series[k].data.data(), a.series[k].data.size()))
        << c.name << ": channel " << a.series[k].name;
    compared += a.series[k].data.size();
  }
  EXPECT_GT(compared, 1000u);
}

INSTANTIATE_TEST_SUITE_P(
    Runs, FastKernelRuns,
    ::testing::Values(
        RunCase{"rig_adaptive", true, ControllerKind::adaptive, SwitchRealisation::boundary_layer},
        RunCase{"rig_layer", true, ControllerKind::robust, SwitchRealisation::boundary_layer},
        RunCase{"paper_adaptive", false, ControllerKind::adaptive, SwitchRealisation::filippov},
        RunCase{"paper_filippov", false, ControllerKind::robust, SwitchRealisation::filippov},
        RunCase{"paper_layer_bdf", false, ControllerKind::robust, SwitchRealisation::boundary_layer,
                IntegratorMethod::bdf},
        RunCase{"paper_adaptive_adams", false, ControllerKind::adaptive,
                SwitchRealisation::filippov, IntegratorMethod::adams},
        // ARKODE: the sampled run on ERK (the default) and on DIRK (2 s), the boundary layer on
        // DIRK (2 s)
        RunCase{"paper_sampled_erk", false, ControllerKind::robust, SwitchRealisation::sampled},
        RunCase{"paper_sampled_dirk", false, ControllerKind::robust, SwitchRealisation::sampled,
                IntegratorMethod::dirk, 2.0},
        RunCase{"paper_layer_dirk", false, ControllerKind::robust,
                SwitchRealisation::boundary_layer, IntegratorMethod::dirk, 2.0}),
    [](const auto& info) { return std::string(info.param.name); });

}  // namespace
}  // namespace wiresim
