// Optimised SUNDIALS kernels with SUNDIALS' own bits (sundials_fast.hpp). Compiled with
// -ffp-contract=off (CMakeLists.txt): a fused multiply-add would round differently from the
// library's separate multiply and add.
#include "sundials_fast.hpp"

#include <sundials/sundials_matrix.h>
#include <sundials/sundials_nvector.h>

#include <cmath>
#include <cstring>
#include <new>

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

// SUNLinSol_Dense: setup = denseGETRF on the matrix's columns (zero pivot at step k:
// SUNLS_LUFACT_FAIL, last flag k + 1), solve = x <- b, then denseGETRS.
struct DenseLu {
  sunindextype n = 0;
  sunindextype* pivots = nullptr;
  sunindextype last_flag = 0;
};

SUNLinearSolver_Type ls_type(SUNLinearSolver) { return SUNLINEARSOLVER_DIRECT; }
SUNLinearSolver_ID ls_id(SUNLinearSolver) { return SUNLINEARSOLVER_CUSTOM; }

// denseGETRF (sundials_dense.c): k-th elimination step; pivot = first row of largest |a_ik|;
// whole rows swapped; multipliers a_ik / a_kk as a_ik * (1 / a_kk); columns updated left to
// right, skipped when a_kj == 0.
sunindextype getrf(real** a, sunindextype m, sunindextype n, sunindextype* p) {
  for (sunindextype k = 0; k < n; ++k) {
    real* col_k = a[k];
    sunindextype l = k;
    for (sunindextype i = k + 1; i < m; ++i)
      if (std::fabs(col_k[i]) > std::fabs(col_k[l])) l = i;
    p[k] = l;
    if (col_k[l] == 0.0) return k + 1;
    if (l != k) {
      for (sunindextype i = 0; i < n; ++i) {
        const real t = a[i][l];
        a[i][l] = a[i][k];
        a[i][k] = t;
      }
    }
    const real mult = 1.0 / col_k[k];
    for (sunindextype i = k + 1; i < m; ++i) col_k[i] *= mult;
    for (sunindextype j = k + 1; j < n; ++j) {
      real* __restrict col_j = a[j];
      const real a_kj = col_j[k];
      if (a_kj != 0.0) {
        const real* __restrict ck = col_k;
        for (sunindextype i = k + 1; i < m; ++i) col_j[i] -= a_kj * ck[i];
      }
    }
  }
  return 0;
}

void getrs(real** a, sunindextype n, const sunindextype* p, real* b) {
  for (sunindextype k = 0; k < n; ++k) {
    const sunindextype pk = p[k];
    if (pk != k) {
      const real t = b[k];
      b[k] = b[pk];
      b[pk] = t;
    }
  }
  for (sunindextype k = 0; k < n - 1; ++k) {
    const real* col_k = a[k];
    const real bk = b[k];
    for (sunindextype i = k + 1; i < n; ++i) b[i] -= col_k[i] * bk;
  }
  for (sunindextype k = n - 1; k > 0; --k) {
    const real* col_k = a[k];
    b[k] /= col_k[k];
    const real bk = b[k];
    for (sunindextype i = 0; i < k; ++i) b[i] -= col_k[i] * bk;
  }
  b[0] /= a[0][0];
}

int ls_setup(SUNLinearSolver s, SUNMatrix a) {
  auto* c = static_cast<DenseLu*>(s->content);
  if (a == nullptr || SUNMatGetID(a) != SUNMATRIX_DENSE) return SUNLS_ILL_INPUT;
  c->last_flag =
      getrf(SUNDenseMatrix_Cols(a), SUNDenseMatrix_Rows(a), SUNDenseMatrix_Columns(a), c->pivots);
  return c->last_flag > 0 ? SUNLS_LUFACT_FAIL : SUNLS_SUCCESS;
}

int ls_solve(SUNLinearSolver s, SUNMatrix a, N_Vector x, N_Vector b, real) {
  auto* c = static_cast<DenseLu*>(s->content);
  if (a == nullptr || x == nullptr || b == nullptr) return SUNLS_MEM_NULL;
  real* xd = N_VGetArrayPointer(x);
  if (x != b) std::memcpy(xd, N_VGetArrayPointer(b), static_cast<std::size_t>(c->n) * sizeof(real));
  getrs(SUNDenseMatrix_Cols(a), c->n, c->pivots, xd);
  c->last_flag = 0;
  return SUNLS_SUCCESS;
}

sunindextype ls_last_flag(SUNLinearSolver s) {
  return static_cast<DenseLu*>(s->content)->last_flag;
}

int ls_free(SUNLinearSolver s) {
  if (s == nullptr) return SUNLS_SUCCESS;
  auto* c = static_cast<DenseLu*>(s->content);
  if (c) {
    delete[] c->pivots;
    delete c;
  }
  s->content = nullptr;
  SUNLinSolFreeEmpty(s);
  return SUNLS_SUCCESS;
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
}

void use_fast_matrix_ops(SUNMatrix a) {
  a->ops->copy = mat_copy;
  a->ops->zero = mat_zero;
  a->ops->scaleaddi = mat_scale_add_identity;
  a->ops->clone = mat_clone;
}

SUNLinearSolver fast_dense_linear_solver(N_Vector y, SUNMatrix a, SUNContext ctx) {
  if (!y || !a || SUNMatGetID(a) != SUNMATRIX_DENSE ||
      SUNDenseMatrix_Rows(a) != SUNDenseMatrix_Columns(a) ||
      SUNDenseMatrix_Rows(a) != N_VGetLength(y))
    return nullptr;
  SUNLinearSolver s = SUNLinSolNewEmpty(ctx);
  if (!s) return nullptr;
  s->ops->gettype = ls_type;
  s->ops->getid = ls_id;
  s->ops->setup = ls_setup;
  s->ops->solve = ls_solve;
  s->ops->lastflag = ls_last_flag;
  s->ops->free = ls_free;
  auto* c = new (std::nothrow) DenseLu;
  if (!c) {
    SUNLinSolFreeEmpty(s);
    return nullptr;
  }
  c->n = SUNDenseMatrix_Rows(a);
  c->pivots = new (std::nothrow) sunindextype[static_cast<std::size_t>(c->n)];
  s->content = c;
  if (!c->pivots) {
    ls_free(s);
    return nullptr;
  }
  return s;
}

}  // namespace wiresim::sundials_fast
