// Optimised SUNDIALS kernels with SUNDIALS' own bits (sundials_fast.hpp). Compiled with
// -ffp-contract=off (CMakeLists.txt): a fused multiply-add would round differently from the
// library's separate multiply and add.
#include "sundials_fast.hpp"

#include <sundials/sundials_dense.h>

#include <sundials/sundials_matrix.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sundials/sundials_nvector.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstring>
#include <vector>

namespace wiresim::sundials_fast {

namespace {

using real = sunrealtype;

inline sunindextype len(N_Vector v) { return NV_LENGTH_S(v); }
inline real* dat(N_Vector v) { return NV_DATA_S(v); }

// nvector_serial.c, N_VLinearSum_Serial and its private special cases, in the same order.
void linear_sum(real a, N_Vector x, real b, N_Vector y, N_Vector z) {
  const sunindextype n = len(x);
  const real* xd = dat(x);
  const real* yd = dat(y);
  if (b == 1.0 && z == y) {  // Vaxpy(a, x, y)
    real* w = dat(y);
    if (a == 1.0) {
      for (sunindextype i = 0; i < n; ++i) w[i] += xd[i];
    } else if (a == -1.0) {
      for (sunindextype i = 0; i < n; ++i) w[i] -= xd[i];
    } else {
      for (sunindextype i = 0; i < n; ++i) w[i] += a * xd[i];
    }
    return;
  }
  if (a == 1.0 && z == x) {  // Vaxpy(b, y, x)
    real* w = dat(x);
    if (b == 1.0) {
      for (sunindextype i = 0; i < n; ++i) w[i] += yd[i];
    } else if (b == -1.0) {
      for (sunindextype i = 0; i < n; ++i) w[i] -= yd[i];
    } else {
      for (sunindextype i = 0; i < n; ++i) w[i] += b * yd[i];
    }
    return;
  }
  // z may alias x or y (entry by entry only: z[i] reads x[i], y[i] first).
  const real* xs = dat(x);
  const real* ys = dat(y);
  real* zd = dat(z);
  if (a == 1.0 && b == 1.0) {  // VSum
    for (sunindextype i = 0; i < n; ++i) zd[i] = xs[i] + ys[i];
    return;
  }
  bool test = false;
  if ((test = (a == 1.0 && b == -1.0)) || (a == -1.0 && b == 1.0)) {  // VDiff(v2, v1)
    const real* v1 = test ? ys : xs;
    const real* v2 = test ? xs : ys;
    for (sunindextype i = 0; i < n; ++i) zd[i] = v2[i] - v1[i];
    return;
  }
  if ((test = (a == 1.0)) || b == 1.0) {  // VLin1(c, v1, v2): c v1 + v2
    const real c = test ? b : a;
    const real* v1 = test ? ys : xs;
    const real* v2 = test ? xs : ys;
    for (sunindextype i = 0; i < n; ++i) zd[i] = (c * v1[i]) + v2[i];
    return;
  }
  if ((test = (a == -1.0)) || b == -1.0) {  // VLin2(c, v1, v2): c v1 - v2
    const real c = test ? b : a;
    const real* v1 = test ? ys : xs;
    const real* v2 = test ? xs : ys;
    for (sunindextype i = 0; i < n; ++i) zd[i] = (c * v1[i]) - v2[i];
    return;
  }
  if (a == b) {  // VScaleSum
    for (sunindextype i = 0; i < n; ++i) zd[i] = a * (xs[i] + ys[i]);
    return;
  }
  if (a == -b) {  // VScaleDiff
    for (sunindextype i = 0; i < n; ++i) zd[i] = a * (xs[i] - ys[i]);
    return;
  }
  for (sunindextype i = 0; i < n; ++i) zd[i] = (a * xs[i]) + (b * ys[i]);
}

void constant(real c, N_Vector z) {
  const sunindextype n = len(z);
  real* zd = dat(z);
  for (sunindextype i = 0; i < n; ++i) zd[i] = c;
}

void prod(N_Vector x, N_Vector y, N_Vector z) {
  const sunindextype n = len(x);
  const real* xd = dat(x);
  const real* yd = dat(y);
  real* zd = dat(z);
  for (sunindextype i = 0; i < n; ++i) zd[i] = xd[i] * yd[i];
}

void div(N_Vector x, N_Vector y, N_Vector z) {
  const sunindextype n = len(x);
  const real* xd = dat(x);
  const real* yd = dat(y);
  real* zd = dat(z);
  for (sunindextype i = 0; i < n; ++i) zd[i] = xd[i] / yd[i];
}

void scale(real c, N_Vector x, N_Vector z) {
  const sunindextype n = len(x);
  real* zd = dat(z);
  const real* xd = dat(x);
  if (z == x) {  // VScaleBy
    for (sunindextype i = 0; i < n; ++i) zd[i] *= c;
    return;
  }
  if (c == 1.0) {
    for (sunindextype i = 0; i < n; ++i) zd[i] = xd[i];
  } else if (c == -1.0) {
    for (sunindextype i = 0; i < n; ++i) zd[i] = -xd[i];
  } else {
    for (sunindextype i = 0; i < n; ++i) zd[i] = c * xd[i];
  }
}

void absolute(N_Vector x, N_Vector z) {
  const sunindextype n = len(x);
  const real* xd = dat(x);
  real* zd = dat(z);
  for (sunindextype i = 0; i < n; ++i) zd[i] = std::fabs(xd[i]);
}

void inverse(N_Vector x, N_Vector z) {
  const sunindextype n = len(x);
  const real* xd = dat(x);
  real* zd = dat(z);
  for (sunindextype i = 0; i < n; ++i) zd[i] = 1.0 / xd[i];
}

void add_constant(N_Vector x, real b, N_Vector z) {
  const sunindextype n = len(x);
  const real* xd = dat(x);
  real* zd = dat(z);
  for (sunindextype i = 0; i < n; ++i) zd[i] = xd[i] + b;
}

// Sums in index order, as the library does (no reassociation without -ffast-math).
real dot(N_Vector x, N_Vector y) {
  const sunindextype n = len(x);
  const real* xd = dat(x);
  const real* yd = dat(y);
  real sum = 0.0;
  for (sunindextype i = 0; i < n; ++i) sum += xd[i] * yd[i];
  return sum;
}

real max_norm(N_Vector x) {
  const sunindextype n = len(x);
  const real* xd = dat(x);
  real m = 0.0;
  for (sunindextype i = 0; i < n; ++i)
    if (std::fabs(xd[i]) > m) m = std::fabs(xd[i]);
  return m;
}

real wsqr_sum(N_Vector x, N_Vector w) {
  const sunindextype n = len(x);
  const real* xd = dat(x);
  const real* wd = dat(w);
  real sum = 0.0;
  for (sunindextype i = 0; i < n; ++i) {
    const real p = xd[i] * wd[i];
    sum += p * p;
  }
  return sum;
}

// SUNRsqrt(x) = x <= 0 ? 0 : sqrt(x) (sundials_math.h)
real wrms_norm(N_Vector x, N_Vector w) {
  const real s = wsqr_sum(x, w) / static_cast<real>(len(x));
  return s <= 0.0 ? 0.0 : std::sqrt(s);
}

void compare(real c, N_Vector x, N_Vector z) {
  const sunindextype n = len(x);
  const real* xd = dat(x);
  real* zd = dat(z);
  for (sunindextype i = 0; i < n; ++i) zd[i] = std::fabs(xd[i]) >= c ? 1.0 : 0.0;
}

// The fused and vector-array operations, as SUNDIALS' generic layer (sundials_nvector.c of
// 6.4.1) performs them when a vector has none of its own (the serial vector's default: its
// fused operations are disabled): N_VLinearCombination = N_VScale(c_0, X_0, z), then
// N_VLinearSum(c_i, X_i, 1, z, z) for i = 1 .. nvec-1; N_VScaleAddMulti = N_VLinearSum(a_i, x,
// 1, Y_i, Z_i) for each i; the vector arrays = the single operation per vector. These are NOT
// the serial vector's own fused kernels (N_VLinearCombination_Serial computes nvec = 2 as one
// N_VLinearSum, whose c_0 == c_1 case rounds c (x + y) instead of c x + c y): they give the bits
// of the generic fallback the default runs take, vector after vector in the same order (an X_i
// or Y_i that is also an output reads what the previous vector wrote, as in the library). Every
// special case of scale and linear sum used by the fallback (c = +-1 copies, negations, y += x,
// y -= x) is the plain product and sum here: 1 x = x, -1 x = -x and y + (-x) = y - x exactly, and
// a sum's operands commute exactly.

// y_j += a x_j (the axpy branch of N_VLinearSum(a, x, 1, y, y)); x may be y.
inline void axpy(real a, const real* x, real* y, sunindextype n) {
  for (sunindextype j = 0; j < n; ++j) y[j] += a * x[j];
}

// z_j = (((z_j + c_a a_j) + c_b b_j) + c_c c_j) + c_d d_j: four axpy passes in one, the same
// four roundings in the same order; z is none of a, b, c, d (which may be one another).
void axpy4(real* __restrict z, real ca, const real* __restrict a, real cb, const real* __restrict b,
           real cc, const real* __restrict c, real cd, const real* __restrict d, sunindextype n) {
  for (sunindextype j = 0; j < n; ++j)
    z[j] = (((z[j] + ca * a[j]) + cb * b[j]) + cc * c[j]) + cd * d[j];
}

void axpy2(real* __restrict z, real ca, const real* __restrict a, real cb, const real* __restrict b,
           sunindextype n) {
  for (sunindextype j = 0; j < n; ++j) z[j] = (z[j] + ca * a[j]) + cb * b[j];
}

int linear_combination(int nvec, real* c, N_Vector* x, N_Vector z) {
  const sunindextype n = len(z);
  real* zd = dat(z);
  const real* x0 = dat(x[0]);
  const real c0 = c[0];
  for (sunindextype j = 0; j < n; ++j) zd[j] = c0 * x0[j];  // x0 may be z (N_VScale in place)
  // Passes of two vectors where neither is z (an X_i that is z is read as the earlier passes
  // left it: one vector per pass there, as the library).
  int i = 1;
  for (; i + 3 < nvec; i += 4) {
    const real* a = dat(x[i]);
    const real* b = dat(x[i + 1]);
    const real* e = dat(x[i + 2]);
    const real* f = dat(x[i + 3]);
    if (a == zd || b == zd || e == zd || f == zd) break;
    axpy4(zd, c[i], a, c[i + 1], b, c[i + 2], e, c[i + 3], f, n);
  }
  for (; i + 1 < nvec; i += 2) {
    const real* a = dat(x[i]);
    const real* b = dat(x[i + 1]);
    if (a == zd || b == zd) {
      axpy(c[i], a, zd, n);
      axpy(c[i + 1], b, zd, n);
    } else {
      axpy2(zd, c[i], a, c[i + 1], b, n);
    }
  }
  for (; i < nvec; ++i) axpy(c[i], dat(x[i]), zd, n);
  return 0;
}

// Z_i = a_i x + Y_i, i in order (N_VLinearSum(a_i, x, 1, Y_i, Z_i)); a Z_i may be x or Y_i.
int scale_add_multi(int nvec, real* a, N_Vector x, N_Vector* y, N_Vector* z) {
  const sunindextype n = len(x);
  const real* xd = dat(x);
  for (int i = 0; i < nvec; ++i) {
    const real* yd = dat(y[i]);
    real* zd = dat(z[i]);
    const real ai = a[i];
    for (sunindextype j = 0; j < n; ++j) zd[j] = (ai * xd[j]) + yd[j];
  }
  return 0;
}

int dot_prod_multi(int nvec, N_Vector x, N_Vector* y, real* dots) {
  for (int i = 0; i < nvec; ++i) dots[i] = dot(x, y[i]);
  return 0;
}

int linear_sum_vector_array(int nvec, real a, N_Vector* x, real b, N_Vector* y, N_Vector* z) {
  for (int i = 0; i < nvec; ++i) linear_sum(a, x[i], b, y[i], z[i]);
  return 0;
}

int scale_vector_array(int nvec, real* c, N_Vector* x, N_Vector* z) {
  for (int i = 0; i < nvec; ++i) scale(c[i], x[i], z[i]);
  return 0;
}

int const_vector_array(int nvec, real c, N_Vector* z) {
  for (int i = 0; i < nvec; ++i) constant(c, z[i]);
  return 0;
}

int wrms_norm_vector_array(int nvec, N_Vector* x, N_Vector* w, real* norms) {
  for (int i = 0; i < nvec; ++i) norms[i] = wrms_norm(x[i], w[i]);
  return 0;
}

// Z[j][i] = a_j X_i + Y[j][i], i outer, j inner (the generic layer's order, with or without a
// scale-add-multi operation).
int scale_add_multi_vector_array(int nvec, int nsum, real* a, N_Vector* x, N_Vector** y,
                                 N_Vector** z) {
  for (int i = 0; i < nvec; ++i) {
    const sunindextype n = len(x[i]);
    const real* xd = dat(x[i]);
    for (int j = 0; j < nsum; ++j) {
      const real* yd = dat(y[j][i]);
      real* zd = dat(z[j][i]);
      const real aj = a[j];
      for (sunindextype k = 0; k < n; ++k) zd[k] = (aj * xd[k]) + yd[k];
    }
  }
  return 0;
}

// Z_i = sum_j c_j X[j][i]: per i the linear combination above, vector after vector.
int linear_combination_vector_array(int nvec, int nsum, real* c, N_Vector** x, N_Vector* z) {
  for (int i = 0; i < nvec; ++i) {
    const sunindextype n = len(z[i]);
    real* zd = dat(z[i]);
    const real* x0 = dat(x[0][i]);
    for (sunindextype k = 0; k < n; ++k) zd[k] = c[0] * x0[k];
    for (int j = 1; j < nsum; ++j) axpy(c[j], dat(x[j][i]), zd, n);
  }
  return 0;
}

// sunmatrix_dense.c: SUNMatCopy_Dense (B = A), SUNMatZero_Dense, SUNMatScaleAddI_Dense
// (a_ij *= c, then + 1 on the diagonal: per entry the same two roundings).
int mat_copy(SUNMatrix a, SUNMatrix b) {
  if (SUNDenseMatrix_Rows(a) != SUNDenseMatrix_Rows(b) ||
      SUNDenseMatrix_Columns(a) != SUNDenseMatrix_Columns(b))
    return SUNMAT_ILL_INPUT;
  std::memcpy(SUNDenseMatrix_Data(b), SUNDenseMatrix_Data(a),
              static_cast<std::size_t>(SUNDenseMatrix_LData(a)) * sizeof(real));
  return SUNMAT_SUCCESS;
}

int mat_zero(SUNMatrix a) {
  real* d = SUNDenseMatrix_Data(a);
  const sunindextype n = SUNDenseMatrix_LData(a);
  for (sunindextype i = 0; i < n; ++i) d[i] = 0.0;
  return SUNMAT_SUCCESS;
}

int mat_scale_add_identity(real c, SUNMatrix a) {
  real* d = SUNDenseMatrix_Data(a);
  const sunindextype rows = SUNDenseMatrix_Rows(a), cols = SUNDenseMatrix_Columns(a);
  const sunindextype n = rows * cols;
  for (sunindextype i = 0; i < n; ++i) d[i] *= c;
  for (sunindextype j = 0; j < cols && j < rows; ++j) d[j * rows + j] += 1.0;
  return SUNMAT_SUCCESS;
}

SUNMatrix mat_clone(SUNMatrix a) {
  SUNMatrix b = SUNDenseMatrix(SUNDenseMatrix_Rows(a), SUNDenseMatrix_Columns(a), a->sunctx);
  if (b) use_fast_matrix_ops(b);
  return b;
}

}  // namespace

void use_fast_vector_ops(N_Vector v) {
  N_Vector_Ops o = v->ops;
  o->nvlinearsum = linear_sum;
  o->nvconst = constant;
  o->nvprod = prod;
  o->nvdiv = div;
  o->nvscale = scale;
  o->nvabs = absolute;
  o->nvinv = inverse;
  o->nvaddconst = add_constant;
  o->nvdotprod = dot;
  o->nvmaxnorm = max_norm;
  o->nvwrmsnorm = wrms_norm;
  o->nvwsqrsumlocal = wsqr_sum;
  o->nvcompare = compare;
  // the generic layer's fallbacks, optimised (see linear_combination)
  o->nvlinearcombination = linear_combination;
  o->nvscaleaddmulti = scale_add_multi;
  o->nvdotprodmulti = dot_prod_multi;
  o->nvlinearsumvectorarray = linear_sum_vector_array;
  o->nvscalevectorarray = scale_vector_array;
  o->nvconstvectorarray = const_vector_array;
  o->nvwrmsnormvectorarray = wrms_norm_vector_array;
  o->nvscaleaddmultivectorarray = scale_add_multi_vector_array;
  o->nvlinearcombinationvectorarray = linear_combination_vector_array;
}

void use_fast_matrix_ops(SUNMatrix a) {
  a->ops->copy = mat_copy;
  a->ops->zero = mat_zero;
  a->ops->scaleaddi = mat_scale_add_identity;
  a->ops->clone = mat_clone;
}

#ifdef WIRESIM_SUNDIALS_DENSE_OPT
namespace {
// sunlinsol_dense.c's SUNLinSolSetup_Dense and SUNLinSolSolve_Dense (their checks, flags and
// steps), calling SUNDIALS' own GETRF / GETRS compiled with optimisation
// (src/sundials_dense_opt.c).
sunindextype& last_flag(SUNLinearSolver s) {
  return static_cast<SUNLinearSolverContent_Dense>(s->content)->last_flag;
}
sunindextype* pivots(SUNLinearSolver s) {
  return static_cast<SUNLinearSolverContent_Dense>(s->content)->pivots;
}

int dense_setup(SUNLinearSolver s, SUNMatrix a) {
  if (a == nullptr || s == nullptr) return SUNLS_MEM_NULL;
  if (SUNMatGetID(a) != SUNMATRIX_DENSE) {
    last_flag(s) = SUNLS_ILL_INPUT;
    return SUNLS_ILL_INPUT;
  }
  realtype** cols = SUNDenseMatrix_Cols(a);
  if (cols == nullptr || pivots(s) == nullptr) {
    last_flag(s) = SUNLS_MEM_FAIL;
    return SUNLS_MEM_FAIL;
  }
  last_flag(s) = wiresim_sundials_denseGETRF(cols, SUNDenseMatrix_Rows(a),
                                             SUNDenseMatrix_Columns(a), pivots(s));
  return last_flag(s) > 0 ? SUNLS_LUFACT_FAIL : SUNLS_SUCCESS;
}

int dense_solve(SUNLinearSolver s, SUNMatrix a, N_Vector x, N_Vector b, realtype) {
  if (a == nullptr || s == nullptr || x == nullptr || b == nullptr) return SUNLS_MEM_NULL;
  N_VScale(1.0, b, x);
  realtype** cols = SUNDenseMatrix_Cols(a);
  realtype* xdata = N_VGetArrayPointer(x);
  if (cols == nullptr || xdata == nullptr || pivots(s) == nullptr) {
    last_flag(s) = SUNLS_MEM_FAIL;
    return SUNLS_MEM_FAIL;
  }
  wiresim_sundials_denseGETRS(cols, SUNDenseMatrix_Rows(a), pivots(s), xdata);
  last_flag(s) = SUNLS_SUCCESS;
  return SUNLS_SUCCESS;
}
}  // namespace

bool use_fast_dense_solver(SUNLinearSolver ls) {
  if (SUNLinSolGetID(ls) != SUNLINEARSOLVER_DENSE) return false;
  ls->ops->setup = dense_setup;
  ls->ops->solve = dense_solve;
  return true;
}
#else
bool use_fast_dense_solver(SUNLinearSolver) { return false; }
#endif

sunindextype dense_getrf(realtype** a, sunindextype m, sunindextype n, sunindextype* p,
                         bool fast) {
#ifdef WIRESIM_SUNDIALS_DENSE_OPT
  if (fast) return wiresim_sundials_denseGETRF(a, m, n, p);
#endif
  (void)fast;
  return SUNDlsMat_denseGETRF(a, m, n, p);
}

void dense_getrs(realtype** a, sunindextype n, sunindextype* p, realtype* b, bool fast) {
#ifdef WIRESIM_SUNDIALS_DENSE_OPT
  if (fast) return wiresim_sundials_denseGETRS(a, n, p, b);
#endif
  (void)fast;
  SUNDlsMat_denseGETRS(a, n, p, b);
}

namespace {
// A direct SUNLinearSolver (CVODE scales its solution by 2/(1 + gamrat) itself, as for
// SUNLinSol_Dense) over a `Content` made from `args` and owned by it: the engine's own
// solvers below share the type, id and free.
SUNLinearSolver_Type direct_type(SUNLinearSolver) { return SUNLINEARSOLVER_DIRECT; }
SUNLinearSolver_ID custom_id(SUNLinearSolver) { return SUNLINEARSOLVER_CUSTOM; }

template <class Content>
int direct_free(SUNLinearSolver ls) {
  if (ls == nullptr) return SUNLS_SUCCESS;
  delete static_cast<Content*>(ls->content);
  ls->content = nullptr;
  SUNLinSolFreeEmpty(ls);
  return SUNLS_SUCCESS;
}

template <class Content, class... Args>
SUNLinearSolver direct_linear_solver(SUNContext ctx, int (*setup)(SUNLinearSolver, SUNMatrix),
                                     int (*solve)(SUNLinearSolver, SUNMatrix, N_Vector, N_Vector,
                                                  sunrealtype),
                                     Args... args) {
  SUNLinearSolver ls = SUNLinSolNewEmpty(ctx);
  if (!ls) return nullptr;
  ls->ops->gettype = direct_type;
  ls->ops->getid = custom_id;
  ls->ops->setup = setup;
  ls->ops->solve = solve;
  ls->ops->free = direct_free<Content>;
  ls->content = new Content(args...);
  return ls;
}

// Eigen's partial-pivoting LU as a SUNLinearSolver (LinearSolverKind::eigen): a direct solver
// of CVODE's dense Newton matrices M = I - gamma J (SUNDIALS forms M in the SUNDenseMatrix and
// scales the solution by 2/(1 + gamrat) itself, as for SUNLinSol_Dense). The same algorithm as
// SUNDIALS' denseGETRF/GETRS (row pivoting), blocked and vectorised: the rounding differs in
// the last bits, so results agree to the run's tolerance, not bit for bit
// (EigenLinearSolver.MatchesSundialsDensePointwiseAtTheStudyTolerance). The storage is allocated
// once.
struct EigenLu {
  explicit EigenLu(int size) : n(size), lu(size), scratch(size) {}
  int n;
  Eigen::PartialPivLU<Eigen::MatrixXd> lu;
  Eigen::VectorXd scratch;
};

int eigen_ls_setup(SUNLinearSolver s, SUNMatrix a) {
  auto* c = static_cast<EigenLu*>(s->content);
  c->lu.compute(Eigen::Map<const Eigen::MatrixXd>(SUNDenseMatrix_Data(a), c->n, c->n));
  // A zero pivot: the recoverable failure SUNLinSol_Dense reports (CVODE retries smaller).
  const auto d = c->lu.matrixLU().diagonal();
  for (int i = 0; i < c->n; ++i)
    if (d(i) == 0.0) return SUNLS_LUFACT_FAIL;
  return SUNLS_SUCCESS;
}

int eigen_ls_solve(SUNLinearSolver s, SUNMatrix, N_Vector x, N_Vector b, sunrealtype) {
  auto* c = static_cast<EigenLu*>(s->content);
  Eigen::Map<Eigen::VectorXd> xv(N_VGetArrayPointer(x), c->n);
  const double* bd = N_VGetArrayPointer(b);
  if (bd == xv.data()) {  // solved in place: the right-hand side is copied first
    c->scratch = xv;
    bd = c->scratch.data();
  }
  xv.noalias() = c->lu.permutationP() * Eigen::Map<const Eigen::VectorXd>(bd, c->n);
  c->lu.matrixLU().triangularView<Eigen::UnitLower>().solveInPlace(xv);
  c->lu.matrixLU().triangularView<Eigen::Upper>().solveInPlace(xv);
  return SUNLS_SUCCESS;
}

// The Schur-complement solver (LinearSolverKind::schur). With the nb adapted estimates last,
// M = I - gamma J = [A B; C D], and D = I exactly whenever the estimates' rates do not read the
// estimates: the continuous adaptation law p_hat' = -Gamma Y^T s never does (the projection acts
// only in the sampled update, whose estimates are not states), and a difference quotient or
// derivative of a function that does not read a state is exactly zero. Then
//   S = A - B C,   S x_a = b_a - B b_p,   x_p = b_p - C x_a,
// with SUNDIALS' dense LU (row pivoting, the present path's algorithm) on the na x na S instead
// of the n x n M: for the ideal plant's adaptive runs 12 x 12 instead of 30 x 30, on the rig
// 24 x 24 instead of 42 x 42. Eliminating the identity block needs no pivoting. B and C are
// read from M itself at each solve (CVODE leaves it as it was set up; this solver does not
// overwrite it). A setup whose D is not exactly the identity (another system), or whose B C
// dwarfs A (kGrowth: no pivoting across the blocks, so S would lose digits to cancellation),
// factors the whole of M as SUNLinSol_Dense does, with its bits. The results agree with the
// present path to the run's tolerance, not bit for bit (FastKernels.SchurSolver*,
// Integrator.SchurSolver*, Runs/SchurLinearSolver.*). All storage is allocated here, once.
struct SchurLu {
  SchurLu(int size, int block, bool fast_kernels)
      : n(size),
        nb(block),
        na(size - block),
        fast(fast_kernels),
        s(na, na),
        m(size, size),
        s_cols(na),
        m_cols(size),
        pivots(size) {
    for (int j = 0; j < na; ++j) s_cols[j] = s.data() + static_cast<std::ptrdiff_t>(j) * na;
    for (int j = 0; j < n; ++j) m_cols[j] = m.data() + static_cast<std::ptrdiff_t>(j) * n;
  }
  int n, nb, na;
  bool fast;
  bool whole = false;  ///< the last setup factored all of M (D was not I, or B C too large)
  Eigen::MatrixXd s, m;
  std::vector<double*> s_cols, m_cols;
  std::vector<sunindextype> pivots;
};

int schur_ls_setup(SUNLinearSolver ls, SUNMatrix a) {
  auto* c = static_cast<SchurLu*>(ls->content);
  const Eigen::Map<const Eigen::MatrixXd> mm(SUNDenseMatrix_Data(a), c->n, c->n);
  const auto d = mm.bottomRightCorner(c->nb, c->nb);
  bool identity = true;
  for (int j = 0; j < c->nb && identity; ++j)
    for (int i = 0; i < c->nb; ++i)
      if (d(i, j) != (i == j ? 1.0 : 0.0)) {
        identity = false;
        break;
      }
  // max|B| max|C| nb bounds every entry of B C; beyond kGrowth max|A|, S = A - B C would keep
  // fewer than 16 - log10(kGrowth) of A's digits.
  constexpr double kGrowth = 1e4;
  if (identity) {
    const double bc = mm.topRightCorner(c->na, c->nb).cwiseAbs().maxCoeff() *
                      mm.bottomLeftCorner(c->nb, c->na).cwiseAbs().maxCoeff() * c->nb;
    identity = bc <= kGrowth * mm.topLeftCorner(c->na, c->na).cwiseAbs().maxCoeff();
  }
  c->whole = !identity;
  sunindextype flag = 0;
  if (identity) {
    c->s = mm.topLeftCorner(c->na, c->na);
    c->s.noalias() -= mm.topRightCorner(c->na, c->nb) * mm.bottomLeftCorner(c->nb, c->na);
    flag = dense_getrf(c->s_cols.data(), c->na, c->na, c->pivots.data(), c->fast);
  } else {
    c->m = mm;
    flag = dense_getrf(c->m_cols.data(), c->n, c->n, c->pivots.data(), c->fast);
  }
  // A zero pivot: the recoverable failure SUNLinSol_Dense reports (CVODE retries smaller).
  return flag > 0 ? SUNLS_LUFACT_FAIL : SUNLS_SUCCESS;
}

int schur_ls_solve(SUNLinearSolver ls, SUNMatrix a, N_Vector x, N_Vector b, sunrealtype) {
  auto* c = static_cast<SchurLu*>(ls->content);
  if (x != b) N_VScale(1.0, b, x);
  double* xd = N_VGetArrayPointer(x);
  if (c->whole) {
    dense_getrs(c->m_cols.data(), c->n, c->pivots.data(), xd, c->fast);
    return SUNLS_SUCCESS;
  }
  const Eigen::Map<const Eigen::MatrixXd> mm(SUNDenseMatrix_Data(a), c->n, c->n);
  Eigen::Map<Eigen::VectorXd> xa(xd, c->na), xp(xd + c->na, c->nb);
  xa.noalias() -= mm.topRightCorner(c->na, c->nb) * xp;  // b_a - B b_p
  dense_getrs(c->s_cols.data(), c->na, c->pivots.data(), xa.data(), c->fast);
  xp.noalias() -= mm.bottomLeftCorner(c->nb, c->na) * xa;  // b_p - C x_a
  return SUNLS_SUCCESS;
}

}  // namespace

SUNLinearSolver schur_linear_solver(int n, int block, bool fast, SUNContext ctx) {
  return direct_linear_solver<SchurLu>(ctx, schur_ls_setup, schur_ls_solve, n, block, fast);
}

SUNLinearSolver eigen_linear_solver(int n, SUNContext ctx) {
  return direct_linear_solver<EigenLu>(ctx, eigen_ls_setup, eigen_ls_solve, n);
}

}  // namespace wiresim::sundials_fast
