// The engine's builds of SUNDIALS' serial kernels (sundials_kernels.hpp): the same operations
// in the same order as SUNDIALS 6.4's serial N_Vector, dense SUNMatrix and dense LU, so the
// same bits; written for the compiler (local copies of loop-invariant operands, no aliasing
// the originals do not have) so that it can optimise them.
#include "sundials_kernels.hpp"

#include <sundials/sundials_math.h>

#include <cmath>
#include <vector>

namespace wiresim::sundials_kernels {

namespace {

// --- serial N_Vector -------------------------------------------------------------------------
inline double* data(N_Vector v) { return NV_DATA_S(v); }
inline sunindextype length(N_Vector v) { return NV_LENGTH_S(v); }

// z = a x + b y with N_VLinearSum_Serial's special cases (each has its own rounding: c (x + y)
// is not c x + c y), tested in this order.
void linear_sum(sunrealtype a, N_Vector x, sunrealtype b, N_Vector y, N_Vector z) {
  const sunindextype n = length(x);
  double* zd = data(z);
  // y <- a x + y (also the a = +-1 cases: y + x, y - x are the same bits)
  auto axpy = [n](double c, const double* xd, double* yd) {
    if (c == 1.0) {
      for (sunindextype i = 0; i < n; ++i) yd[i] += xd[i];
    } else if (c == -1.0) {
      for (sunindextype i = 0; i < n; ++i) yd[i] -= xd[i];
    } else {
      for (sunindextype i = 0; i < n; ++i) yd[i] += c * xd[i];
    }
  };
  if (b == 1.0 && z == y) return axpy(a, data(x), data(y));
  if (a == 1.0 && z == x) return axpy(b, data(y), data(x));
  const double* xd = data(x);
  const double* yd = data(y);
  if (a == 1.0 && b == 1.0) {
    for (sunindextype i = 0; i < n; ++i) zd[i] = xd[i] + yd[i];
    return;
  }
  if (a == 1.0 && b == -1.0) {
    for (sunindextype i = 0; i < n; ++i) zd[i] = xd[i] - yd[i];
    return;
  }
  if (a == -1.0 && b == 1.0) {
    for (sunindextype i = 0; i < n; ++i) zd[i] = yd[i] - xd[i];
    return;
  }
  if (a == 1.0 || b == 1.0) {  // c v1 + v2
    const bool ta = a == 1.0;
    const double c = ta ? b : a;
    const double* v1 = ta ? yd : xd;
    const double* v2 = ta ? xd : yd;
    for (sunindextype i = 0; i < n; ++i) zd[i] = (c * v1[i]) + v2[i];
    return;
  }
  if (a == -1.0 || b == -1.0) {  // c v1 - v2
    const bool ta = a == -1.0;
    const double c = ta ? b : a;
    const double* v1 = ta ? yd : xd;
    const double* v2 = ta ? xd : yd;
    for (sunindextype i = 0; i < n; ++i) zd[i] = (c * v1[i]) - v2[i];
    return;
  }
  if (a == b) {
    for (sunindextype i = 0; i < n; ++i) zd[i] = a * (xd[i] + yd[i]);
    return;
  }
  if (a == -b) {
    for (sunindextype i = 0; i < n; ++i) zd[i] = a * (xd[i] - yd[i]);
    return;
  }
  for (sunindextype i = 0; i < n; ++i) zd[i] = (a * xd[i]) + (b * yd[i]);
}

void constant(sunrealtype c, N_Vector z) {
  const sunindextype n = length(z);
  double* zd = data(z);
  for (sunindextype i = 0; i < n; ++i) zd[i] = c;
}

void prod(N_Vector x, N_Vector y, N_Vector z) {
  const sunindextype n = length(x);
  const double *xd = data(x), *yd = data(y);
  double* zd = data(z);
  for (sunindextype i = 0; i < n; ++i) zd[i] = xd[i] * yd[i];
}

void div(N_Vector x, N_Vector y, N_Vector z) {
  const sunindextype n = length(x);
  const double *xd = data(x), *yd = data(y);
  double* zd = data(z);
  for (sunindextype i = 0; i < n; ++i) zd[i] = xd[i] / yd[i];
}

// z = c x (c = 1: a copy, c = -1: the negation; the same bits as c x).
void scale(sunrealtype c, N_Vector x, N_Vector z) {
  const sunindextype n = length(x);
  const double* xd = data(x);
  double* zd = data(z);
  if (z == x) {
    for (sunindextype i = 0; i < n; ++i) zd[i] *= c;
  } else if (c == 1.0) {
    for (sunindextype i = 0; i < n; ++i) zd[i] = xd[i];
  } else if (c == -1.0) {
    for (sunindextype i = 0; i < n; ++i) zd[i] = -xd[i];
  } else {
    for (sunindextype i = 0; i < n; ++i) zd[i] = c * xd[i];
  }
}

void absolute(N_Vector x, N_Vector z) {
  const sunindextype n = length(x);
  const double* xd = data(x);
  double* zd = data(z);
  for (sunindextype i = 0; i < n; ++i) zd[i] = std::fabs(xd[i]);
}

void inverse(N_Vector x, N_Vector z) {
  const sunindextype n = length(x);
  const double* xd = data(x);
  double* zd = data(z);
  for (sunindextype i = 0; i < n; ++i) zd[i] = 1.0 / xd[i];
}

void add_constant(N_Vector x, sunrealtype b, N_Vector z) {
  const sunindextype n = length(x);
  const double* xd = data(x);
  double* zd = data(z);
  for (sunindextype i = 0; i < n; ++i) zd[i] = xd[i] + b;
}

sunrealtype dot(N_Vector x, N_Vector y) {
  const sunindextype n = length(x);
  const double *xd = data(x), *yd = data(y);
  double sum = 0.0;
  for (sunindextype i = 0; i < n; ++i) sum += xd[i] * yd[i];  // sequential, as SUNDIALS
  return sum;
}

sunrealtype max_norm(N_Vector x) {
  const sunindextype n = length(x);
  const double* xd = data(x);
  double m = 0.0;
  for (sunindextype i = 0; i < n; ++i)
    if (std::fabs(xd[i]) > m) m = std::fabs(xd[i]);
  return m;
}

sunrealtype weighted_square_sum(N_Vector x, N_Vector w) {
  const sunindextype n = length(x);
  const double *xd = data(x), *wd = data(w);
  double sum = 0.0;
  for (sunindextype i = 0; i < n; ++i) {
    const double p = xd[i] * wd[i];
    sum += p * p;  // sequential, as SUNDIALS
  }
  return sum;
}

sunrealtype weighted_square_sum_mask(N_Vector x, N_Vector w, N_Vector id) {
  const sunindextype n = length(x);
  const double *xd = data(x), *wd = data(w), *idd = data(id);
  double sum = 0.0;
  for (sunindextype i = 0; i < n; ++i)
    if (idd[i] > 0.0) {
      const double p = xd[i] * wd[i];
      sum += p * p;
    }
  return sum;
}

sunrealtype wrms_norm(N_Vector x, N_Vector w) {
  return SUNRsqrt(weighted_square_sum(x, w) / static_cast<double>(length(x)));
}

sunrealtype wrms_norm_mask(N_Vector x, N_Vector w, N_Vector id) {
  return SUNRsqrt(weighted_square_sum_mask(x, w, id) / static_cast<double>(length(x)));
}

sunrealtype minimum(N_Vector x) {
  const sunindextype n = length(x);
  const double* xd = data(x);
  double m = xd[0];
  for (sunindextype i = 1; i < n; ++i)
    if (xd[i] < m) m = xd[i];
  return m;
}

sunrealtype wl2_norm(N_Vector x, N_Vector w) { return SUNRsqrt(weighted_square_sum(x, w)); }

sunrealtype l1_norm(N_Vector x) {
  const sunindextype n = length(x);
  const double* xd = data(x);
  double sum = 0.0;
  for (sunindextype i = 0; i < n; ++i) sum += std::fabs(xd[i]);
  return sum;
}

void compare(sunrealtype c, N_Vector x, N_Vector z) {
  const sunindextype n = length(x);
  const double* xd = data(x);
  double* zd = data(z);
  for (sunindextype i = 0; i < n; ++i) zd[i] = std::fabs(xd[i]) >= c ? 1.0 : 0.0;
}

sunbooleantype inverse_test(N_Vector x, N_Vector z) {
  const sunindextype n = length(x);
  const double* xd = data(x);
  double* zd = data(z);
  sunbooleantype no_zero = SUNTRUE;
  for (sunindextype i = 0; i < n; ++i) {
    if (xd[i] == 0.0)
      no_zero = SUNFALSE;
    else
      zd[i] = 1.0 / xd[i];
  }
  return no_zero;
}

sunbooleantype constraint_mask(N_Vector c, N_Vector x, N_Vector m) {
  const sunindextype n = length(x);
  const double *cd = data(c), *xd = data(x);
  double* md = data(m);
  bool violated = false;
  for (sunindextype i = 0; i < n; ++i) {
    md[i] = 0.0;
    if (cd[i] == 0.0) continue;
    if ((std::fabs(cd[i]) > 1.5 && xd[i] * cd[i] <= 0.0) ||
        (std::fabs(cd[i]) > 0.5 && xd[i] * cd[i] < 0.0)) {
      md[i] = 1.0;
      violated = true;
    }
  }
  return violated ? SUNFALSE : SUNTRUE;
}

sunrealtype min_quotient(N_Vector num, N_Vector denom) {
  const sunindextype n = length(num);
  const double *nd = data(num), *dd = data(denom);
  bool first = true;
  double m = BIG_REAL;
  for (sunindextype i = 0; i < n; ++i) {
    if (dd[i] == 0.0) continue;
    const double q = nd[i] / dd[i];
    if (first) {
      m = q;
      first = false;
    } else {
      m = m < q ? m : q;  // SUNMIN(min, q)
    }
  }
  return m;
}

// z = sum_i c_i X_i as SUNDIALS' generic N_VLinearCombination computes it for a vector without
// the fused operation: N_VScale(c_0, X_0, z), then z += c_i X_i in order (N_VLinearSum's axpy).
int linear_combination(int nvec, sunrealtype* c, N_Vector* x, N_Vector z) {
  if (nvec < 1) return -1;
  scale(c[0], x[0], z);
  const sunindextype n = length(z);
  double* zd = data(z);
  for (int v = 1; v < nvec; ++v) {
    const double* xd = data(x[v]);
    const double cv = c[v];
    if (cv == 1.0) {
      for (sunindextype i = 0; i < n; ++i) zd[i] += xd[i];
    } else if (cv == -1.0) {
      for (sunindextype i = 0; i < n; ++i) zd[i] -= xd[i];
    } else {
      for (sunindextype i = 0; i < n; ++i) zd[i] += cv * xd[i];
    }
  }
  return 0;
}

// Z_i = a_i x + Y_i as the generic N_VScaleAddMulti (N_VLinearSum(a_i, x, 1, Y_i, Z_i), whose
// every branch for b = 1 is a_i x + Y_i in the same bits).
int scale_add_multi(int nvec, sunrealtype* a, N_Vector x, N_Vector* y, N_Vector* z) {
  if (nvec < 1) return -1;
  for (int v = 0; v < nvec; ++v) linear_sum(a[v], x, 1.0, y[v], z[v]);
  return 0;
}

// --- dense SUNMatrix -----------------------------------------------------------------------
int matrix_zero(SUNMatrix a) {
  double* d = SM_DATA_D(a);
  const sunindextype n = SM_LDATA_D(a);
  for (sunindextype i = 0; i < n; ++i) d[i] = 0.0;
  return SUNMAT_SUCCESS;
}

int matrix_copy(SUNMatrix a, SUNMatrix b) {  // B = A
  if (SUNMatGetID(b) != SUNMATRIX_DENSE || SM_ROWS_D(a) != SM_ROWS_D(b) ||
      SM_COLUMNS_D(a) != SM_COLUMNS_D(b))
    return SUNMAT_ILL_INPUT;
  const double* ad = SM_DATA_D(a);
  double* bd = SM_DATA_D(b);
  const sunindextype n = SM_ROWS_D(a) * SM_COLUMNS_D(a);  // both column-major, contiguous
  for (sunindextype i = 0; i < n; ++i) bd[i] = ad[i];
  return SUNMAT_SUCCESS;
}

int matrix_scale_add_identity(sunrealtype c, SUNMatrix a) {  // A = c A + I
  const sunindextype rows = SM_ROWS_D(a), cols = SM_COLUMNS_D(a);
  for (sunindextype j = 0; j < cols; ++j) {
    double* col = SM_COLUMN_D(a, j);
    for (sunindextype i = 0; i < rows; ++i) col[i] *= c;
    if (j < rows) col[j] += 1.0;
  }
  return SUNMAT_SUCCESS;
}

SUNMatrix matrix_clone(SUNMatrix a) {
  SUNMatrix b = SUNDenseMatrix(SM_ROWS_D(a), SM_COLUMNS_D(a), a->sunctx);
  if (b) use_engine_matrix_ops(b);
  return b;
}

// --- dense LU ------------------------------------------------------------------------------
struct DenseLu {
  explicit DenseLu(sunindextype size) : n(size), pivots(static_cast<std::size_t>(size)) {}
  sunindextype n;
  std::vector<sunindextype> pivots;
};

// SUNDlsMat_denseGETRF: for each column k, the pivot row l = the first row i >= k with the
// largest |a_ik|; rows k and l swapped across all columns; a_ik *= 1 / a_kk below the
// diagonal; then a_ij -= a_kj a_ik column by column (skipped where a_kj = 0). Returns k + 1 at a
// zero pivot, 0 on success.
sunindextype getrf(double** a, sunindextype n, sunindextype* p) {
  for (sunindextype k = 0; k < n; ++k) {
    double* col_k = a[k];
    sunindextype l = k;
    for (sunindextype i = k + 1; i < n; ++i)
      if (std::fabs(col_k[i]) > std::fabs(col_k[l])) l = i;
    p[k] = l;
    if (col_k[l] == 0.0) return k + 1;
    if (l != k)
      for (sunindextype i = 0; i < n; ++i) {
        const double t = a[i][l];
        a[i][l] = a[i][k];
        a[i][k] = t;
      }
    const double mult = 1.0 / col_k[k];
    for (sunindextype i = k + 1; i < n; ++i) col_k[i] *= mult;
    for (sunindextype j = k + 1; j < n; ++j) {
      double* __restrict col_j = a[j];
      const double* __restrict ck = col_k;
      const double a_kj = col_j[k];
      if (a_kj != 0.0)
        for (sunindextype i = k + 1; i < n; ++i) col_j[i] -= a_kj * ck[i];
    }
  }
  return 0;
}

// SUNDlsMat_denseGETRS: b permuted by the pivots in order, then L y = b forwards and U x = y
// backwards, column by column.
void getrs(double* const* a, sunindextype n, const sunindextype* p, double* __restrict b) {
  for (sunindextype k = 0; k < n; ++k) {
    const sunindextype pk = p[k];
    if (pk != k) {
      const double t = b[k];
      b[k] = b[pk];
      b[pk] = t;
    }
  }
  for (sunindextype k = 0; k + 1 < n; ++k) {
    const double* __restrict col_k = a[k];
    const double bk = b[k];
    for (sunindextype i = k + 1; i < n; ++i) b[i] -= col_k[i] * bk;
  }
  for (sunindextype k = n - 1; k > 0; --k) {
    const double* __restrict col_k = a[k];
    b[k] /= col_k[k];
    const double bk = b[k];
    for (sunindextype i = 0; i < k; ++i) b[i] -= col_k[i] * bk;
  }
  b[0] /= a[0][0];
}

SUNLinearSolver_Type lu_type(SUNLinearSolver) { return SUNLINEARSOLVER_DIRECT; }
SUNLinearSolver_ID lu_id(SUNLinearSolver) { return SUNLINEARSOLVER_CUSTOM; }

int lu_setup(SUNLinearSolver s, SUNMatrix a) {
  auto* c = static_cast<DenseLu*>(s->content);
  if (SM_ROWS_D(a) != c->n || SM_COLUMNS_D(a) != c->n) return SUNLS_ILL_INPUT;
  // A zero pivot: the recoverable failure SUNLinSol_Dense reports (CVODE retries smaller).
  return getrf(SM_COLS_D(a), c->n, c->pivots.data()) > 0 ? SUNLS_LUFACT_FAIL : SUNLS_SUCCESS;
}

int lu_solve(SUNLinearSolver s, SUNMatrix a, N_Vector x, N_Vector b, sunrealtype) {
  auto* c = static_cast<DenseLu*>(s->content);
  scale(1.0, b, x);  // x = b (SUNLinSol_Dense: N_VScale(ONE, b, x))
  getrs(SM_COLS_D(a), c->n, c->pivots.data(), data(x));
  return SUNLS_SUCCESS;
}

int lu_free(SUNLinearSolver s) {
  if (s == nullptr) return SUNLS_SUCCESS;
  delete static_cast<DenseLu*>(s->content);
  s->content = nullptr;
  SUNLinSolFreeEmpty(s);
  return SUNLS_SUCCESS;
}

}  // namespace

void use_engine_vector_ops(N_Vector v) {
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
  o->nvwrmsnormmask = wrms_norm_mask;
  o->nvmin = minimum;
  o->nvwl2norm = wl2_norm;
  o->nvl1norm = l1_norm;
  o->nvcompare = compare;
  o->nvinvtest = inverse_test;
  o->nvconstrmask = constraint_mask;
  o->nvminquotient = min_quotient;
  o->nvlinearcombination = linear_combination;
  o->nvscaleaddmulti = scale_add_multi;
  o->nvdotprodlocal = dot;
  o->nvmaxnormlocal = max_norm;
  o->nvminlocal = minimum;
  o->nvl1normlocal = l1_norm;
  o->nvinvtestlocal = inverse_test;
  o->nvconstrmasklocal = constraint_mask;
  o->nvminquotientlocal = min_quotient;
  o->nvwsqrsumlocal = weighted_square_sum;
  o->nvwsqrsummasklocal = weighted_square_sum_mask;
}

void use_engine_matrix_ops(SUNMatrix a) {
  a->ops->zero = matrix_zero;
  a->ops->copy = matrix_copy;
  a->ops->scaleaddi = matrix_scale_add_identity;
  a->ops->clone = matrix_clone;
}

SUNLinearSolver engine_dense_lu(sunindextype n, SUNContext ctx) {
  SUNLinearSolver s = SUNLinSolNewEmpty(ctx);
  if (!s) return nullptr;
  s->ops->gettype = lu_type;
  s->ops->getid = lu_id;
  s->ops->setup = lu_setup;
  s->ops->solve = lu_solve;
  s->ops->free = lu_free;
  s->content = new DenseLu(n);
  return s;
}

}  // namespace wiresim::sundials_kernels
