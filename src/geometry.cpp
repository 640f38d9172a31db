#include "wiresim/geometry.hpp"

#include <Eigen/LU>
#include <Eigen/SVD>
#include <cmath>
#include <limits>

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

Vec9 wire_tension_vectors(const Mat9& b, const Vec6& wrench) {
  Vec9 rhs;
  rhs << wrench, Vec3::Zero();
  return b.partialPivLu().solve(rhs);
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

namespace {
// ||B||_1 ||B^-1||_1; a product that is not finite (an inverse that overflowed) is inf, or NaN
// when B itself has a NaN entry. `inverse` null: B is singular (an exact zero pivot).
double one_norm_condition(const Mat9& b, const Mat9* inverse) {
  double k = std::numeric_limits<double>::infinity();
  if (inverse)
    k = b.cwiseAbs().colwise().sum().maxCoeff<Eigen::PropagateNaN>() *
        inverse->cwiseAbs().colwise().sum().maxCoeff<Eigen::PropagateNaN>();
  if (std::isfinite(k)) return k;
  return b.allFinite() ? std::numeric_limits<double>::infinity()
                       : std::numeric_limits<double>::quiet_NaN();
}

template <class Lu>
bool has_zero_pivot(const Lu& lu) {
  return (lu.matrixLU().diagonal().array() == 0.0).any();
}

// kappa_1(B) = ||B||_1 ||B^-1||_1 from the LU of B, exactly: the inverse's columns are the LU's
// solves of the unit vectors. Eigen's rcond() estimates ||B^-1||_1 from below by Hager's
// iteration (LAPACK's xGECON) through its generic triangular solves and cost more than the LU
// and the solve together (542 ns against 395 ns); the explicit inverse costs 377 ns
// (BM_WireDistribution*, issue 11) and is the number the estimate approximates. A singular B
// gives inf: an exact zero pivot, or an inverse that overflows (inf - inf makes NaNs in it); a
// B with a NaN entry gives NaN.
double condition_from(const Eigen::PartialPivLU<Mat9>& lu, const Mat9& b) {
  if (has_zero_pivot(lu)) return one_norm_condition(b, nullptr);
  const Mat9 inverse = lu.inverse();
  return one_norm_condition(b, &inverse);
}
}  // namespace

double condition_one_norm(const Mat9& b) { return condition_from(Eigen::PartialPivLU<Mat9>(b), b); }

// The same factorisation serves both (issue 11: one 9 x 9 LU per output point instead of two).
Vec9 wire_tension_vectors(const Mat9& b, const Vec6& wrench, double& condition) {
  const Eigen::PartialPivLU<Mat9> lu(b);
  Vec9 rhs;
  rhs << wrench, Vec3::Zero();
  condition = condition_from(lu, b);
  return lu.solve(rhs);
}

void WireSolver::compute(const WireFrame& frame, WireSolveKind kind) {
  kind_ = kind;
  lever_ = frame.lever;
  normal_ = frame.normal;
  if (kind == WireSolveKind::full) {
    full_.compute(distribution_matrix(frame));
    return;
  }
  Mat6 r = Mat6::Zero();
  r.block<3, 3>(0, 0) = skew(lever_[0] - lever_[2]);
  r.block<3, 3>(0, 3) = skew(lever_[1] - lever_[2]);
  r.block<1, 3>(3, 0) = normal_[0].transpose();
  r.block<1, 3>(4, 3) = normal_[1].transpose();
  r.block<1, 3>(5, 0) = normal_[2].transpose();
  r.block<1, 3>(5, 3) = normal_[2].transpose();
  reduced_.compute(r);
}

Vec9 WireSolver::solve(const Vec9& rhs) const {
  if (kind_ == WireSolveKind::full) return full_.solve(rhs);
  const Vec3 f = rhs.head<3>();
  Vec6 r;
  r.head<3>() = rhs.segment<3>(3) - lever_[2].cross(f);
  r(3) = rhs(6);
  r(4) = rhs(7);
  r(5) = normal_[2].dot(f) - rhs(8);
  const Vec6 x = reduced_.solve(r);
  Vec9 u;
  u << x, f - x.head<3>() - x.tail<3>();
  return u;
}

Vec9 WireSolver::tensions(const Vec6& wrench) const {
  Vec9 rhs;
  rhs << wrench, Vec3::Zero();
  return solve(rhs);
}

Mat9 WireSolver::inverse() const {
  if (kind_ == WireSolveKind::full) return full_.inverse();
  // B^{-1} column by column, solve(e_j): the nine reduced right-hand sides, solved one by one
  // (Eigen's path for a 6 x 9 right-hand side, a blocked triangular solve that packs its
  // operands, cost more than the nine vector solves: BM_WireSolve/0/1 569 -> 463 ns)
  Eigen::Matrix<double, 6, 9> rhs = Eigen::Matrix<double, 6, 9>::Zero();
  rhs.block<3, 3>(0, 0) = -skew(lever_[2]);
  rhs.block<3, 3>(0, 3).setIdentity();
  rhs(3, 6) = 1.0;
  rhs(4, 7) = 1.0;
  rhs.block<1, 3>(5, 0) = normal_[2].transpose();
  rhs(5, 8) = -1.0;
  Eigen::Matrix<double, 6, 9> x;
  for (int j = 0; j < 9; ++j) x.col(j) = reduced_.solve(Vec6(rhs.col(j)));
  Mat9 inverse;
  inverse.topRows<6>() = x;
  inverse.bottomRows<3>() = -x.topRows<3>() - x.bottomRows<3>();
  inverse.block<3, 3>(6, 0) += Mat3::Identity();
  return inverse;
}

double WireSolver::condition_one_norm() const {
  WireFrame frame;
  frame.lever = lever_;
  frame.normal = normal_;
  const Mat9 b = distribution_matrix(frame);
  if (kind_ == WireSolveKind::full) return condition_from(full_, b);
  if (has_zero_pivot(reduced_)) return one_norm_condition(b, nullptr);
  const Mat9 b_inverse = inverse();
  return one_norm_condition(b, &b_inverse);
}

}  // namespace wiresim
