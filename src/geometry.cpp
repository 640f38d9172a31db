#include "wiresim/geometry.hpp"

#include <Eigen/LU>
#include <Eigen/SVD>
#include <cmath>
#include <utility>

#include "wire_solve_reference.hpp"
#include "wiresim/rotation.hpp"

namespace wiresim {

WireFrame wire_frame(const Geometry& geometry, const Vec3& position, const Mat3& rotation) {
  WireFrame f;
  for (int i = 0; i < 3; ++i) {
    f.lever[i] = rotation * geometry.attachments[i];
    f.attachment[i] = position + f.lever[i];
    const Rail& rail = geometry.rails[i];
    f.normal[i] = (rail.origin - f.attachment[i]).cross(rail.direction);
  }
  return f;
}

Mat9 distribution_matrix(const WireFrame& frame) {
  Mat9 b = Mat9::Zero();
  for (int i = 0; i < 3; ++i) {
    b.block<3, 3>(0, 3 * i).setIdentity();
    b.block<3, 3>(3, 3 * i) = skew(frame.lever[i]);
    b.block<1, 3>(6 + i, 3 * i) = frame.normal[i].transpose();
  }
  return b;
}

Vec9 wire_tension_vectors_eigen(const Mat9& b, const Vec6& wrench) {
  Vec9 rhs;
  rhs << wrench, Vec3::Zero();
  return b.partialPivLu().solve(rhs);
}

// u = B^{-1} [w; 0] (eq. 27). Eigen 3.4's PartialPivLU<Mat9>::compute() and solve(), step for step,
// so that every entry sees the same roundings (GeometryFastLu.HasEigensBits):
// - unblocked_lu: for k = 0..7 the first row of largest |a_ik| (i >= k) is the pivot; rows k and
//   p swapped whole; a_ik /= a_kk (division) unless the pivot is 0; then a_ij -= a_ik a_kj for
//   i, j > k (one product, one subtraction). k = 8 pivots on itself.
// - solve: b <- P b (the transpositions in order); the unit-lower solve as
//   triangular_solve_vector with panels of 8 (axpys inside the panel, skipped where b_i == 0),
//   then the ninth row by general_matrix_vector_product's scalar tail (c = sum a_8j b_j from 0,
//   b_8 += -1 * c); the upper solve the same from the bottom (b_i /= u_ii, axpys on rows 1..i-1,
//   then b_0 += -1 * sum_{j=1..8} u_0j b_j, then b_0 /= u_00).
// Eigen's fixed-size loops are generic (not unrolled): about 3600 instructions for the LU and
// 1500 for the solves. Here every loop is unrolled (constant bounds once the outer loop is).
Vec9 wire_tension_vectors(const Mat9& b, const Vec6& wrench) {
  double a[9][9];  // a[j][i]: column-major, as Eigen stores it
#pragma GCC unroll 9
  for (int j = 0; j < 9; ++j)
#pragma GCC unroll 9
    for (int i = 0; i < 9; ++i) a[j][i] = b(i, j);
  int piv[9];
#pragma GCC unroll 9
  for (int k = 0; k < 8; ++k) {
    int p = k;
    double big = std::abs(a[k][k]);
#pragma GCC unroll 9
    for (int i = k + 1; i < 9; ++i) {
      const double v = std::abs(a[k][i]);
      if (v > big) big = v, p = i;
    }
    piv[k] = p;
    if (big != 0.0) {
      if (p != k)
#pragma GCC unroll 9
        for (int j = 0; j < 9; ++j) std::swap(a[j][k], a[j][p]);
      const double d = a[k][k];
#pragma GCC unroll 9
      for (int i = k + 1; i < 9; ++i) a[k][i] /= d;
    }
#pragma GCC unroll 9
    for (int j = k + 1; j < 9; ++j) {
      const double u = a[j][k];
#pragma GCC unroll 9
      for (int i = k + 1; i < 9; ++i) a[j][i] -= a[k][i] * u;
    }
  }
  piv[8] = 8;
  double x[9] = {wrench(0), wrench(1), wrench(2), wrench(3), wrench(4), wrench(5), 0.0, 0.0, 0.0};
#pragma GCC unroll 9
  for (int k = 0; k < 9; ++k)
    if (piv[k] != k) std::swap(x[k], x[piv[k]]);
// L y = P b, L unit lower
#pragma GCC unroll 9
  for (int i = 0; i < 8; ++i) {
    if (x[i] != 0.0) {
      const double xi = x[i];
#pragma GCC unroll 9
      for (int j = i + 1; j < 8; ++j) x[j] -= xi * a[i][j];
    }
  }
  {
    double c = 0.0;
#pragma GCC unroll 9
    for (int j = 0; j < 8; ++j) c += a[j][8] * x[j];
    x[8] += -1.0 * c;
  }
// U x = y
#pragma GCC unroll 9
  for (int i = 8; i >= 1; --i) {
    if (x[i] != 0.0) {
      x[i] /= a[i][i];
      const double xi = x[i];
#pragma GCC unroll 9
      for (int j = 1; j < i; ++j) x[j] -= xi * a[i][j];
    }
  }
  {
    double c = 0.0;
#pragma GCC unroll 9
    for (int j = 1; j < 9; ++j) c += a[j][0] * x[j];
    x[0] += -1.0 * c;
  }
  if (x[0] != 0.0) x[0] /= a[0][0];
  Vec9 out;
#pragma GCC unroll 9
  for (int i = 0; i < 9; ++i) out(i) = x[i];
  return out;
}

Vec6 applied_wrench(const WireFrame& frame, const Vec9& u) {
  Vec6 w = Vec6::Zero();
  for (int i = 0; i < 3; ++i) {
    const Vec3 t = u.segment<3>(3 * i);
    w.head<3>() += t;
    w.tail<3>() += frame.lever[i].cross(t);
  }
  return w;
}

std::array<WireState, 3> solve_wires(const Geometry& geometry, const WireFrame& frame,
                                     const Vec9& u) {
  std::array<WireState, 3> out;
  for (int i = 0; i < 3; ++i) {
    const Rail& rail = geometry.rails[i];
    const Vec3 t = u.segment<3>(3 * i);
    WireState& w = out[i];
    w.tension = t.norm();
    const double scale = std::max(1.0, u.norm());
    if (w.tension <= 1e-12 * scale) {
      w.degeneracy = WireDegeneracy::zero_tension;
      continue;
    }
    const double nn = frame.normal[i].norm();
    w.plane_residual = nn > 0.0 ? frame.normal[i].dot(t) / (nn * w.tension) : 0.0;
    // Least squares on A [mu; lambda] = d, A = [T, -s]: the normal equations are 2x2.
    const Vec3 d = rail.origin - frame.attachment[i];
    const Vec3& s = rail.direction;
    const double tt = t.dot(t), ts = t.dot(s), ss = s.dot(s);
    const double det = tt * ss - ts * ts;  // = |T x s|^2
    if (det <= 1e-12 * tt * ss) {
      w.degeneracy = WireDegeneracy::parallel_to_rail;
      w.signed_tension = w.tension;  // no defined sign; reported through the degeneracy
      continue;
    }
    const double td = t.dot(d), sd = s.dot(d);
    const double mu = (ss * td - ts * sd) / det;
    const double lambda = -(tt * sd - ts * td) / det;
    w.trolley = lambda;
    w.length = std::abs(mu) * w.tension;
    w.signed_tension = mu > 0.0 ? w.tension : -w.tension;
  }
  return out;
}

double condition_number(const Mat9& b) {
  // GCC 12 reports a false -Wmaybe-uninitialized inside Eigen's fixed-size JacobiSVD.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
  const Eigen::JacobiSVD<Mat9> svd(b);
  const Vec9 sv = svd.singularValues();
#pragma GCC diagnostic pop
  return sv(0) / sv(8);
}

// GCC 12 reports a false -Wmaybe-uninitialized inside Eigen's rcond estimator.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
double condition_estimate(const Mat9& b) {
  const Eigen::PartialPivLU<Mat9> lu(b);
  return 1.0 / lu.rcond();
}

// The same factorisation serves both (issue 11: one 9 x 9 LU per output point instead of two).
Vec9 wire_tension_vectors(const Mat9& b, const Vec6& wrench, double& condition) {
  const Eigen::PartialPivLU<Mat9> lu(b);
  Vec9 rhs;
  rhs << wrench, Vec3::Zero();
  condition = 1.0 / lu.rcond();
  return lu.solve(rhs);
}
#pragma GCC diagnostic pop

}  // namespace wiresim
