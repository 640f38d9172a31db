// Optimised SUNDIALS kernels with SUNDIALS' own bits (sundials_fast.hpp). Compiled with
// -ffp-contract=off (CMakeLists.txt): a fused multiply-add would round differently from the
// library's separate multiply and add.
#include "sundials_fast.hpp"

#include <sundials/sundials_matrix.h>
#include <sundials/sundials_nvector.h>

#include <cmath>
#include <cstring>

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

}  // namespace wiresim::sundials_fast
