// The SUNDIALS this binary links, built with optimisation from Debian's source
// (cmake/sundials_optimised.cmake), against Debian's own library, loaded at run time beside it:
// the same CVODES integrations through each, every step count and every output value the same
// bits. This checks what the golden files check only through the engine (which replaces the
// serial vector's operations by its own): CVODE's step, error test and order selection, the
// Newton iteration, the difference-quotient Jacobian, the dense LU, root finding, dense output
// and the library's own serial vector operations, at -O3 against Debian's -O0.
#include <dlfcn.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include <cvodes/cvodes.h>
#include <nvector/nvector_serial.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

namespace {

// The entry points one integration needs, from one library.
struct Cvodes {
  decltype(&SUNContext_Create) context_create;
  decltype(&SUNContext_Free) context_free;
  decltype(&N_VNew_Serial) vector_new;
  decltype(&N_VDestroy) vector_destroy;
  decltype(&SUNDenseMatrix) matrix_new;
  decltype(&SUNMatDestroy) matrix_destroy;
  decltype(&SUNLinSol_Dense) dense_solver;
  decltype(&SUNLinSolFree) solver_free;
  decltype(&CVodeCreate) create;
  decltype(&CVodeInit) init;
  decltype(&CVodeSStolerances) tolerances;
  decltype(&CVodeSetLinearSolver) set_linear_solver;
  decltype(&CVodeSetUserData) set_user_data;
  decltype(&CVodeSetMaxNumSteps) set_max_steps;
  decltype(&CVodeRootInit) root_init;
  decltype(&CVode) solve;
  decltype(&CVodeGetDky) dky;
  decltype(&CVodeGetNumSteps) steps;
  decltype(&CVodeGetNumRhsEvals) rhs_evals;
  decltype(&CVodeGetNumJacEvals) jac_evals;
  decltype(&CVodeGetNumLinSolvSetups) setups;
  decltype(&CVodeGetNumGEvals) root_evals;
  decltype(&CVodeFree) free;
};

Cvodes linked() {
  return {SUNContext_Create, SUNContext_Free,  N_VNew_Serial,       N_VDestroy,
          SUNDenseMatrix,    SUNMatDestroy,    SUNLinSol_Dense,     SUNLinSolFree,
          CVodeCreate,       CVodeInit,        CVodeSStolerances,   CVodeSetLinearSolver,
          CVodeSetUserData,  CVodeSetMaxNumSteps, CVodeRootInit,    CVode,
          CVodeGetDky,       CVodeGetNumSteps, CVodeGetNumRhsEvals, CVodeGetNumJacEvals,
          CVodeGetNumLinSolvSetups, CVodeGetNumGEvals, CVodeFree};
}

// Debian's libsundials_cvodes.so (self-contained: the generic layer, the serial vector, the dense
// matrix and solver are in it). This executable exports none of SUNDIALS' symbols (no
// -rdynamic), so the library's calls resolve inside it.
struct Loaded {
  void* handle = nullptr;
  std::string error;
  Cvodes api{};
  template <class F>
  void get(F& f, const char* name) {
    f = reinterpret_cast<F>(dlsym(handle, name));
    if (!f && error.empty()) error = std::string("no symbol ") + name;
  }
  explicit Loaded(const char* path) {
    handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
      error = dlerror();
      return;
    }
    get(api.context_create, "SUNContext_Create");
    get(api.context_free, "SUNContext_Free");
    get(api.vector_new, "N_VNew_Serial");
    get(api.vector_destroy, "N_VDestroy");
    get(api.matrix_new, "SUNDenseMatrix");
    get(api.matrix_destroy, "SUNMatDestroy");
    get(api.dense_solver, "SUNLinSol_Dense");
    get(api.solver_free, "SUNLinSolFree");
    get(api.create, "CVodeCreate");
    get(api.init, "CVodeInit");
    get(api.tolerances, "CVodeSStolerances");
    get(api.set_linear_solver, "CVodeSetLinearSolver");
    get(api.set_user_data, "CVodeSetUserData");
    get(api.set_max_steps, "CVodeSetMaxNumSteps");
    get(api.root_init, "CVodeRootInit");
    get(api.solve, "CVode");
    get(api.dky, "CVodeGetDky");
    get(api.steps, "CVodeGetNumSteps");
    get(api.rhs_evals, "CVodeGetNumRhsEvals");
    get(api.jac_evals, "CVodeGetNumJacEvals");
    get(api.setups, "CVodeGetNumLinSolvSetups");
    get(api.root_evals, "CVodeGetNumGEvals");
    get(api.free, "CVodeFree");
  }
  ~Loaded() {
    if (handle) dlclose(handle);
  }
};

// The test problem: a stiff system y' = A y - 0.1 y.^2 + sin(3t) e_1 (A: diagonal rates from -1
// to -1e4 with random couplings; n = 42 as the rig's adaptive closed loop, and n = 17 for the
// vectorised loops' remainders), with two root functions.
struct Problem {
  int n;
  std::vector<double> a;  // column-major
  static int rhs(sunrealtype t, N_Vector y, N_Vector ydot, void* data) {
    const auto* p = static_cast<const Problem*>(data);
    const double* yv = NV_DATA_S(y);
    double* d = NV_DATA_S(ydot);
    for (int i = 0; i < p->n; ++i) d[i] = (i == 0 ? std::sin(3.0 * t) : 0.0) - 0.1 * yv[i] * yv[i];
    for (int j = 0; j < p->n; ++j)
      for (int i = 0; i < p->n; ++i) d[i] += p->a[static_cast<std::size_t>(j * p->n + i)] * yv[j];
    return 0;
  }
  static int roots(sunrealtype, N_Vector y, sunrealtype* g, void*) {
    g[0] = NV_DATA_S(y)[0] - 0.05;
    g[1] = NV_DATA_S(y)[1];
    return 0;
  }
};

Problem make_problem(int n) {
  std::mt19937 rng(static_cast<unsigned>(n));
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Problem p{n, std::vector<double>(static_cast<std::size_t>(n * n), 0.0)};
  for (int i = 0; i < n; ++i) {
    const double rate = -std::pow(10.0, 4.0 * i / (n - 1));  // -1 .. -1e4
    for (int j = 0; j < n; ++j)
      p.a[static_cast<std::size_t>(j * n + i)] = i == j ? rate : 0.3 * u(rng) * std::sqrt(-rate);
  }
  return p;
}

// One integration to t = 2 (outputs every 0.01 s by dense output, the roots returned), its
// counters and everything it returned, in order.
std::vector<double> integrate(const Cvodes& lib, Problem& p, int method) {
  SUNContext ctx = nullptr;
  lib.context_create(nullptr, &ctx);
  N_Vector y = lib.vector_new(p.n, ctx), dky = lib.vector_new(p.n, ctx);
  for (int i = 0; i < p.n; ++i) NV_DATA_S(y)[i] = 1.0 / (1.0 + i);
  SUNMatrix a = lib.matrix_new(p.n, p.n, ctx);
  SUNLinearSolver ls = lib.dense_solver(y, a, ctx);
  void* mem = lib.create(method, ctx);
  lib.init(mem, Problem::rhs, 0.0, y);
  lib.tolerances(mem, 1e-7, 1e-10);
  lib.set_linear_solver(mem, ls, a);
  lib.set_user_data(mem, &p);
  lib.set_max_steps(mem, 100000);
  lib.root_init(mem, 2, Problem::roots);
  std::vector<double> out;
  double t = 0.0;
  for (int k = 1; k <= 200; ++k) {
    const double tout = 0.01 * k;
    int flag = CV_ROOT_RETURN;
    while (flag == CV_ROOT_RETURN) {
      flag = lib.solve(mem, tout, y, &t, CV_NORMAL);
      out.push_back(flag);
      out.push_back(t);
      out.insert(out.end(), NV_DATA_S(y), NV_DATA_S(y) + p.n);
    }
    if (flag < 0) break;
    lib.dky(mem, t, 1, dky);  // the derivative from the history array
    out.insert(out.end(), NV_DATA_S(dky), NV_DATA_S(dky) + p.n);
  }
  long v[5] = {};
  lib.steps(mem, &v[0]);
  lib.rhs_evals(mem, &v[1]);
  lib.jac_evals(mem, &v[2]);
  lib.setups(mem, &v[3]);
  lib.root_evals(mem, &v[4]);
  for (long x : v) out.push_back(static_cast<double>(x));
  lib.free(&mem);
  lib.solver_free(ls);
  lib.matrix_destroy(a);
  lib.vector_destroy(y);
  lib.vector_destroy(dky);
  lib.context_free(&ctx);
  return out;
}

TEST(OptimisedSundials, CvodesIntegrationsHaveTheBitsOfDebiansLibrary) {
#ifndef WIRESIM_SUNDIALS_OPTIMISED
  GTEST_SKIP() << "this build links Debian's SUNDIALS (no optimised build to compare)";
#else
  Loaded debian(WIRESIM_DEBIAN_CVODES_SO);
  ASSERT_TRUE(debian.error.empty()) << WIRESIM_DEBIAN_CVODES_SO << ": " << debian.error;
  ASSERT_NE(reinterpret_cast<void*>(debian.api.solve), reinterpret_cast<void*>(&CVode))
      << "the loaded library's CVode is this binary's own";
  for (const int n : {17, 42}) {
    Problem p = make_problem(n);
    for (const int method : {CV_BDF, CV_ADAMS}) {
      const std::vector<double> ours = integrate(linked(), p, method);
      const std::vector<double> theirs = integrate(debian.api, p, method);
      ASSERT_GT(ours.size(), static_cast<std::size_t>(200 * 2 * n)) << "n " << n;
      const double* counts = ours.data() + ours.size() - 5;
      EXPECT_GT(counts[0], 50.0) << "steps";  // a real integration, not a trivial one
      EXPECT_GT(counts[4], counts[0]) << "root evaluations";
      if (method == CV_BDF) {
        EXPECT_GT(counts[2], 0.0) << "Jacobian evaluations";
      }
      ASSERT_EQ(ours.size(), theirs.size()) << "n " << n << " method " << method;
      EXPECT_EQ(std::memcmp(ours.data(), theirs.data(), ours.size() * sizeof(double)), 0)
          << "n " << n << " method " << method << ": the optimised build's numbers differ";
    }
  }
#endif
}

}  // namespace
