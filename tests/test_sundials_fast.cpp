// The engine's own SUNDIALS kernels (src/sundials_fast.hpp) against the library's: every
// operation bit for bit on random data, in every special case the library distinguishes, and
// whole runs (solver.fast_kernels = false selects the library's operations) bit for bit.
#include <gtest/gtest.h>
#include <sunlinsol/sunlinsol_dense.h>

#include <Eigen/Dense>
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

// The fused and vector-array operations against SUNDIALS' generic fallback (the library's
// vectors have none: sundials_nvector.c's scale + linear sums), for every count of vectors
// CVODE and ARKODE pass (1 .. 13), coefficients with the fallback's special cases (+-1, equal
// pairs, 0), and every output that aliases an input.
TEST(FastKernels, FusedOperationsHaveTheGenericFallbacksBits) {
  Ctx c;
  std::mt19937 rng(14);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  const double special[] = {1.0, -1.0, 0.0, 0.5};
  int cases = 0;
  for (int nvec = 1; nvec <= 13; ++nvec) {
    for (int pattern = 0; pattern < 4; ++pattern) {  // coefficients: random, +-1 mixed, equal, 0s
      std::vector<double> coef(static_cast<std::size_t>(nvec));
      for (int i = 0; i < nvec; ++i)
        coef[i] = pattern == 0   ? u(rng)
                  : pattern == 1 ? special[i % 2]
                  : pattern == 2 ? 0.3125
                                 : special[(i + 2) % 4];
      // alias: -1 none; k: z is X_k
      for (int alias = -1; alias < nvec; ++alias) {
        std::vector<VectorPair*> xs;
        for (int i = 0; i < nvec; ++i) xs.push_back(new VectorPair(c.ctx, rng));
        VectorPair z(c.ctx, rng);
        std::vector<N_Vector> xl, xf;
        for (auto* p : xs) xl.push_back(p->lib), xf.push_back(p->fast);
        N_Vector zl = alias < 0 ? z.lib : xs[alias]->lib;
        N_Vector zf = alias < 0 ? z.fast : xs[alias]->fast;
        ASSERT_EQ(N_VLinearCombination(nvec, coef.data(), xl.data(), zl), 0);
        ASSERT_EQ(N_VLinearCombination(nvec, coef.data(), xf.data(), zf), 0);
        bool same = z.same();
        for (auto* p : xs) same = same && p->same();
        EXPECT_TRUE(same) << "linear combination, nvec " << nvec << ", pattern " << pattern
                          << ", alias " << alias;
        for (auto* p : xs) delete p;
        ++cases;
      }
      // N_VScaleAddMulti: Z_i = a_i x + Y_i with Z_i separate, Z_i == Y_i, Z_0 == x
      for (int alias = 0; alias < 3; ++alias) {
        VectorPair x(c.ctx, rng);
        std::vector<VectorPair*> ys, zs;
        for (int i = 0; i < nvec; ++i)
          ys.push_back(new VectorPair(c.ctx, rng)), zs.push_back(new VectorPair(c.ctx, rng));
        std::vector<N_Vector> yl, yf, zl, zf;
        for (int i = 0; i < nvec; ++i) {
          yl.push_back(ys[i]->lib), yf.push_back(ys[i]->fast);
          const bool on_y = alias == 1, on_x = alias == 2 && i == 0;
          zl.push_back(on_x ? x.lib : on_y ? ys[i]->lib : zs[i]->lib);
          zf.push_back(on_x ? x.fast : on_y ? ys[i]->fast : zs[i]->fast);
        }
        ASSERT_EQ(N_VScaleAddMulti(nvec, coef.data(), x.lib, yl.data(), zl.data()), 0);
        ASSERT_EQ(N_VScaleAddMulti(nvec, coef.data(), x.fast, yf.data(), zf.data()), 0);
        bool same = x.same();
        for (int i = 0; i < nvec; ++i) same = same && ys[i]->same() && zs[i]->same();
        EXPECT_TRUE(same) << "scale-add-multi, nvec " << nvec << ", pattern " << pattern
                          << ", alias " << alias;
        std::vector<double> dl(static_cast<std::size_t>(nvec)), df(dl.size());
        ASSERT_EQ(N_VDotProdMulti(nvec, x.lib, yl.data(), dl.data()), 0);
        ASSERT_EQ(N_VDotProdMulti(nvec, x.fast, yf.data(), df.data()), 0);
        EXPECT_TRUE(same_bits(dl.data(), df.data(), dl.size())) << "dot-prod-multi " << nvec;
        for (auto* p : ys) delete p;
        for (auto* p : zs) delete p;
        ++cases;
      }
    }
  }
  EXPECT_EQ(cases, 4 * (13 * 14 / 2 + 13) + 4 * 13 * 3);
}

TEST(FastKernels, VectorArrayOperationsHaveTheGenericFallbacksBits) {
  Ctx c;
  std::mt19937 rng(15);
  constexpr int kVec = 4, kSum = 3;
  const double a = 0.625, b = -1.0;
  double coef[kSum] = {1.0, -0.375, 0.375};
  double scales[kVec] = {1.0, -1.0, 0.7, -3.25};
  std::vector<VectorPair*> owned;
  auto make = [&](std::vector<N_Vector>& l, std::vector<N_Vector>& f, int n) {
    for (int i = 0; i < n; ++i) {
      owned.push_back(new VectorPair(c.ctx, rng));
      l.push_back(owned.back()->lib), f.push_back(owned.back()->fast);
    }
  };
  auto all_same = [&] {
    bool same = true;
    for (auto* p : owned) same = same && p->same();
    return same;
  };
  std::vector<N_Vector> xl, xf, yl, yf, zl, zf;
  make(xl, xf, kVec), make(yl, yf, kVec), make(zl, zf, kVec);
  N_VLinearSumVectorArray(kVec, a, xl.data(), b, yl.data(), zl.data());
  N_VLinearSumVectorArray(kVec, a, xf.data(), b, yf.data(), zf.data());
  EXPECT_TRUE(all_same()) << "linear sum vector array";
  N_VLinearSumVectorArray(kVec, a, xl.data(), 1.0, yl.data(), yl.data());  // Z = Y
  N_VLinearSumVectorArray(kVec, a, xf.data(), 1.0, yf.data(), yf.data());
  EXPECT_TRUE(all_same()) << "linear sum vector array, in place";
  N_VScaleVectorArray(kVec, scales, xl.data(), zl.data());
  N_VScaleVectorArray(kVec, scales, xf.data(), zf.data());
  N_VScaleVectorArray(kVec, scales, yl.data(), yl.data());
  N_VScaleVectorArray(kVec, scales, yf.data(), yf.data());
  EXPECT_TRUE(all_same()) << "scale vector array";
  double nl[kVec], nf[kVec];
  N_VWrmsNormVectorArray(kVec, xl.data(), yl.data(), nl);
  N_VWrmsNormVectorArray(kVec, xf.data(), yf.data(), nf);
  EXPECT_TRUE(same_bits(nl, nf, kVec)) << "wrms norm vector array";
  // sums over kSum arrays of kVec vectors (CVODES' sensitivity arrays): Y[j], Z[j] arrays
  std::vector<N_Vector> ysl[kSum], ysf[kSum], zsl[kSum], zsf[kSum];
  for (int j = 0; j < kSum; ++j) make(ysl[j], ysf[j], kVec), make(zsl[j], zsf[j], kVec);
  for (const bool in_place : {false, true}) {
    N_Vector* yl2[kSum];
    N_Vector* yf2[kSum];
    N_Vector* zl2[kSum];
    N_Vector* zf2[kSum];
    for (int j = 0; j < kSum; ++j) {
      yl2[j] = ysl[j].data(), yf2[j] = ysf[j].data();
      zl2[j] = in_place ? ysl[j].data() : zsl[j].data();
      zf2[j] = in_place ? ysf[j].data() : zsf[j].data();
    }
    N_VScaleAddMultiVectorArray(kVec, kSum, coef, xl.data(), yl2, zl2);
    N_VScaleAddMultiVectorArray(kVec, kSum, coef, xf.data(), yf2, zf2);
    EXPECT_TRUE(all_same()) << "scale-add-multi vector array, in place " << in_place;
    // Z_i = sum_j c_j X[j][i], Z aliasing X[0] or separate
    N_Vector* out_l = in_place ? ysl[0].data() : zl.data();
    N_Vector* out_f = in_place ? ysf[0].data() : zf.data();
    N_VLinearCombinationVectorArray(kVec, kSum, coef, yl2, out_l);
    N_VLinearCombinationVectorArray(kVec, kSum, coef, yf2, out_f);
    EXPECT_TRUE(all_same()) << "linear combination vector array, in place " << in_place;
  }
  N_VConstVectorArray(kVec, -0.5, zl.data());
  N_VConstVectorArray(kVec, -0.5, zf.data());
  EXPECT_TRUE(all_same()) << "const vector array";
  // the fast table has every one of them, the library's (the fallback) none
  EXPECT_NE(xf[0]->ops->nvlinearcombination, nullptr);
  EXPECT_EQ(xl[0]->ops->nvlinearcombination, nullptr);
  for (auto* p : owned) delete p;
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

// SUNDIALS' own dense LU compiled with optimisation (src/sundials_dense_opt.c, when the build
// has Debian's source of it) against the library's: the factors, the pivots, the solution and
// the flags the same bits, on a random well-scaled matrix and on a singular one.
TEST(FastKernels, DenseLuHasTheLibrarysBits) {
  Ctx c;
#ifndef WIRESIM_SUNDIALS_DENSE_OPT
  {  // nothing to compare: the dense solver keeps the library's routines (and nothing leaks)
    N_Vector y = N_VNew_Serial(4, c.ctx);
    SUNMatrix a = SUNDenseMatrix(4, 4, c.ctx);
    SUNLinearSolver ls = SUNLinSol_Dense(y, a, c.ctx);
    const bool optimised = sundials_fast::use_fast_dense_solver(ls);
    SUNLinSolFree(ls);
    SUNMatDestroy(a);
    N_VDestroy(y);
    EXPECT_FALSE(optimised);
  }
  GTEST_SKIP() << "no separate optimised dense LU in this build: either SUNDIALS itself is built "
                  "with optimisation from Debian's source (cmake/sundials_optimised.cmake; "
                  "OptimisedSundials.* checks its bits against Debian's library) or its source "
                  "was not fetched (scripts/fetch-sundials-source.sh): the library's routines serve";
#endif
  std::mt19937 rng(17);
  // the sizes of the Newton systems and of their Schur complements (12, 24, 33 - 9, 42), and odd
  // ones for the vectorised loops' remainders
  for (const sunindextype n : {12, 17, 24, 30, 33, 42}) {
    N_Vector y = N_VNew_Serial(n, c.ctx);
    SUNMatrix a_lib = SUNDenseMatrix(n, n, c.ctx), a_fast = SUNDenseMatrix(n, n, c.ctx);
    SUNLinearSolver lib = SUNLinSol_Dense(y, a_lib, c.ctx),
                    fast = SUNLinSol_Dense(y, a_fast, c.ctx);
    EXPECT_TRUE(sundials_fast::use_fast_dense_solver(fast));
    ASSERT_NE(lib->ops->setup, fast->ops->setup);
    for (int trial = 0; trial < 2; ++trial) {
      random_matrix(a_lib, rng);
      if (trial == 1)  // singular: column 5 zero (an exact zero pivot, whatever the rounding)
        for (sunindextype i = 0; i < n; ++i) SM_ELEMENT_D(a_lib, i, 5) = 0.0;
      SUNMatCopy(a_lib, a_fast);
      const int flag_lib = SUNLinSolSetup(lib, a_lib), flag_fast = SUNLinSolSetup(fast, a_fast);
      EXPECT_EQ(flag_lib, flag_fast) << "trial " << trial;
      EXPECT_EQ(SUNLinSolLastFlag(lib), SUNLinSolLastFlag(fast)) << "trial " << trial;
      EXPECT_TRUE(same_bits(SUNDenseMatrix_Data(a_lib), SUNDenseMatrix_Data(a_fast), n * n))
          << "trial " << trial << ": the factors";
      const auto* pl = static_cast<SUNLinearSolverContent_Dense>(lib->content)->pivots;
      const auto* pf = static_cast<SUNLinearSolverContent_Dense>(fast->content)->pivots;
      EXPECT_TRUE(std::equal(pl, pl + n, pf)) << "trial " << trial << ": the pivots";
      if (trial == 1) {
        EXPECT_EQ(flag_fast, SUNLS_LUFACT_FAIL);
        continue;
      }
      ASSERT_EQ(flag_fast, SUNLS_SUCCESS);
      N_Vector b = N_VNew_Serial(n, c.ctx), x_lib = N_VClone(b), x_fast = N_VClone(b);
      std::uniform_real_distribution<double> u(-1.0, 1.0);
      for (sunindextype i = 0; i < n; ++i) NV_Ith_S(b, i) = u(rng);
      EXPECT_EQ(SUNLinSolSolve(lib, a_lib, x_lib, b, 0.0),
                SUNLinSolSolve(fast, a_fast, x_fast, b, 0.0));
      EXPECT_TRUE(same_bits(NV_DATA_S(x_lib), NV_DATA_S(x_fast), n)) << "the solution";
      double largest = 0.0;
      for (sunindextype i = 0; i < n; ++i)
        largest = std::max(largest, std::abs(NV_Ith_S(x_fast, i)));
      EXPECT_GT(largest, 0.0);
      N_VDestroy(b);
      N_VDestroy(x_lib);
      N_VDestroy(x_fast);
    }
    SUNLinSolFree(lib);
    SUNLinSolFree(fast);
    SUNMatDestroy(a_lib);
    SUNMatDestroy(a_fast);
    N_VDestroy(y);
  }
}

// The Schur-complement solver on Newton-like matrices M = I - gamma J whose last 18 rows of J do
// not read the last 18 states (D = I exactly): M x = b to rounding (against Eigen's full-pivoting
// LU), in place too; and with D != I, or with a coupling B C far larger than A, the whole of M
// factored, SUNLinSol_Dense's bits.
TEST(FastKernels, SchurSolverSolvesTheNewtonSystemAndFallsBackToTheDenseLuBitForBit) {
  constexpr int kBlock = 18;
  Ctx c;
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  N_Vector y = N_VNew_Serial(kN, c.ctx);
  SUNMatrix a = SUNDenseMatrix(kN, kN, c.ctx), a_dense = SUNDenseMatrix(kN, kN, c.ctx);
  SUNLinearSolver schur = sundials_fast::schur_linear_solver(kN, kBlock, true, c.ctx);
  SUNLinearSolver dense = SUNLinSol_Dense(y, a_dense, c.ctx);
  sundials_fast::use_fast_dense_solver(dense);
  N_Vector b = N_VNew_Serial(kN, c.ctx), x = N_VClone(b), x_dense = N_VClone(b);
  for (int trial = 0; trial < 4; ++trial) {
    const double gamma = 0.05;
    random_matrix(a, rng);  // J, then M = I - gamma J
    for (sunindextype j = 0; j < kN; ++j)
      for (sunindextype i = 0; i < kN; ++i) {
        double& m = SM_ELEMENT_D(a, i, j);
        const bool estimates_block = i >= kN - kBlock && j >= kN - kBlock;
        // trial 2: D != I; trial 3: D = I but B and C so large that B C dwarfs A (kGrowth)
        const bool coupling = (i >= kN - kBlock) != (j >= kN - kBlock);
        const double scale = trial == 3 && coupling ? 1e4 : 20.0;
        m = (i == j ? 1.0 : 0.0) -
            gamma * (estimates_block && trial != 2 ? 0.0 : scale * m);
      }
    SUNMatCopy(a, a_dense);
    const Eigen::MatrixXd m = Eigen::Map<const Eigen::MatrixXd>(SUNDenseMatrix_Data(a), kN, kN);
    ASSERT_EQ(SUNLinSolSetup(schur, a), SUNLS_SUCCESS) << "trial " << trial;
    ASSERT_EQ(SUNLinSolSetup(dense, a_dense), SUNLS_SUCCESS);
    for (sunindextype i = 0; i < kN; ++i) NV_Ith_S(b, i) = u(rng);
    const Eigen::VectorXd bv = Eigen::Map<const Eigen::VectorXd>(NV_DATA_S(b), kN);
    ASSERT_EQ(SUNLinSolSolve(schur, a, x, b, 0.0), SUNLS_SUCCESS);
    ASSERT_EQ(SUNLinSolSolve(dense, a_dense, x_dense, b, 0.0), SUNLS_SUCCESS);
    const Eigen::VectorXd xv = Eigen::Map<const Eigen::VectorXd>(NV_DATA_S(x), kN);
    const Eigen::VectorXd ref = m.fullPivLu().solve(bv);
    // backward error (a backward-stable solve), and, well conditioned, the forward error
    EXPECT_LT((m * xv - bv).norm(), 1e-14 * (m.norm() * xv.norm() + bv.norm())) << "trial " << trial;
    if (trial < 3) {
      EXPECT_LT((xv - ref).norm(), 1e-13 * ref.norm()) << "trial " << trial;
    }
    // M itself is left as it was (the solve reads B and C from it)
    EXPECT_TRUE(same_bits(SUNDenseMatrix_Data(a), m.data(), kN * kN));
    const bool whole = trial >= 2;
    EXPECT_EQ(same_bits(NV_DATA_S(x), NV_DATA_S(x_dense), kN), whole) << "trial " << trial;
    // in place (x == b), which the interface allows (CVODE itself passes x != b)
    N_VScale(1.0, b, x);
    ASSERT_EQ(SUNLinSolSolve(schur, a, x, x, 0.0), SUNLS_SUCCESS);
    EXPECT_TRUE(same_bits(NV_DATA_S(x), xv.data(), kN)) << "trial " << trial;
  }
  // A singular Schur complement: the recoverable failure, as SUNLinSol_Dense's
  for (sunindextype j = 0; j < kN; ++j) SM_ELEMENT_D(a, 0, j) = 0.0;  // a zero row of S
  for (sunindextype j = kN - kBlock; j < kN; ++j)
    for (sunindextype i = kN - kBlock; i < kN; ++i) SM_ELEMENT_D(a, i, j) = i == j ? 1.0 : 0.0;
  EXPECT_EQ(SUNLinSolSetup(schur, a), SUNLS_LUFACT_FAIL);
  N_VDestroy(b);
  N_VDestroy(x);
  N_VDestroy(x_dense);
  SUNLinSolFree(schur);
  SUNLinSolFree(dense);
  SUNMatDestroy(a);
  SUNMatDestroy(a_dense);
  N_VDestroy(y);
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
