// Rails, trolleys, wires and the 9x9 distribution matrix B (MODEL.md §2 and §4, paper eqs. 3-6,
// 27).
#pragma once

#include <Eigen/LU>
#include <array>

#include "wiresim/types.hpp"

namespace wiresim {

/// Rail i: the line b + lambda s (|s| = 1), trolley travel lambda in [travel_min, travel_max].
struct Rail {
  Vec3 origin = Vec3::Zero();      ///< b_i, m (world frame, z down)
  Vec3 direction = Vec3::UnitX();  ///< s_i, unit vector
  double travel_min = -3.0;        ///< lambda_min, m
  double travel_max = 10.0;        ///< lambda_max, m
};

/// The three rails and the wire attachment points rho_i (body frame, m).
struct Geometry {
  std::array<Rail, 3> rails;
  std::array<Vec3, 3> attachments;
};

/// World-frame quantities of the wires at one pose, everything B needs.
struct WireFrame {
  std::array<Vec3, 3> lever;       ///< r_i = R rho_i
  std::array<Vec3, 3> attachment;  ///< c_i = x + r_i
  std::array<Vec3, 3> normal;      ///< n_i = (b_i - c_i) x s_i  (eq. 3)
};

WireFrame wire_frame(const Geometry& geometry, const Vec3& position, const Mat3& rotation);

/// B = [[I, I, I], [S(r1), S(r2), S(r3)], [n1^T, 0, 0], [0, n2^T, 0], [0, 0, n3^T]] (eq. 5).
Mat9 distribution_matrix(const WireFrame& frame);

/// u = B^{-1} [w; 0] (eq. 27): the three tension vectors stacked.
Vec9 wire_tension_vectors(const Mat9& b, const Vec6& wrench);

/// The wrench [sum T_i; sum r_i x T_i] that tension vectors u apply (top six rows of B u).
Vec6 applied_wrench(const WireFrame& frame, const Vec9& u);

/// Why a wire's trolley/length solution is degenerate (MODEL.md §4).
enum class WireDegeneracy {
  none,
  zero_tension,      ///< |T_i| ~ 0: no wire direction is defined
  parallel_to_rail,  ///< T_i parallel to s_i: the wire never meets the rail
};

/// Solution of c_i + mu_i T_i = b_i + lambda_i s_i for one wire.
struct WireState {
  double tension = 0.0;         ///< t_i = |T_i|, N
  double signed_tension = 0.0;  ///< sign(mu_i) |T_i|: negative means the wire would have to push
  double trolley = 0.0;         ///< lambda_i, m
  double length = 0.0;          ///< l_i = |mu_i| t_i, m
  double plane_residual = 0.0;  ///< n_i . T_i / (|n_i| |T_i|), should be ~0
  WireDegeneracy degeneracy = WireDegeneracy::none;
  bool pushing() const { return signed_tension < 0.0; }
};

/// Trolley position and wire length of each wire from its tension vector (MODEL.md §4),
/// solved in the wire plane by least squares on [T_i, -s_i] [mu; lambda] = b_i - c_i.
std::array<WireState, 3> solve_wires(const Geometry& geometry, const WireFrame& frame,
                                     const Vec9& u);

/// 2-norm condition number of B (singular values).
double condition_number(const Mat9& b);

/// 1-norm condition number of B, ||B||_1 ||B^-1||_1, from its LU factors (exact, not an
/// estimate; inf if B is singular to working precision, NaN if B has a NaN entry): for
/// monitoring along a run.
double condition_one_norm(const Mat9& b);

/// wire_tension_vectors and condition_one_norm from one LU of B (the same bits as the two).
Vec9 wire_tension_vectors(const Mat9& b, const Vec6& wrench, double& condition);

/// How B is factorised for u = B^{-1} [w; 0] and cond(B) (solver.wire_solve, issue 11).
/// `reduced` (the default): the force balance T1 + T2 + T3 = f, B's identity blocks, gives
/// T3 = f - T1 - T2, and the other six rows with it a 6 x 6 system in (T1, T2),
///   [S(r1 - r3)  S(r2 - r3)] [T1]   [tau - r3 x f]
///   [n1^T        0         ] [T2] = [0           ]
///   [0           n2^T      ]        [0           ]
///   [n3^T        n3^T      ]        [n3 . f      ],
/// the Schur complement of the identity block of the first three rows in T3's columns
/// (det B = -det R), solved by Eigen's partial-pivoting LU. `full`: Eigen's partial-pivoting LU
/// of the whole 9 x 9 B (the path before; wire_tension_vectors(b, ...)'s bits). At an exactly
/// singular B both give cond = inf; `full`'s tensions may still be finite, `reduced`'s are NaN.
enum class WireSolveKind { reduced, full };

/// B at one pose, factorised once for any number of solves and its condition number.
class WireSolver {
 public:
  WireSolver() = default;
  WireSolver(const WireFrame& frame, WireSolveKind kind) { compute(frame, kind); }
  void compute(const WireFrame& frame, WireSolveKind kind);

  /// B^{-1} rhs: rhs = [force; torque; plane residuals].
  Vec9 solve(const Vec9& rhs) const;
  /// u = B^{-1} [w; 0] (eq. 27).
  Vec9 tensions(const Vec6& wrench) const;
  /// ||B||_1 ||B^-1||_1, as condition_one_norm (inf if B is singular to working precision,
  /// NaN if B has a NaN entry), from inverse().
  double condition_one_norm() const;
  /// B^{-1} from the factors (reduced: the columns solve(e_j), assembled by blocks); not
  /// meaningful for a singular B (condition_one_norm() tells).
  Mat9 inverse() const;

 private:
  WireSolveKind kind_ = WireSolveKind::reduced;
  std::array<Vec3, 3> lever_, normal_;
  Eigen::PartialPivLU<Mat6> reduced_;
  Eigen::PartialPivLU<Mat9> full_;
};

/// Largest |lambda| a trolley may take before it is reported as "off any sensible rail".
inline constexpr double kTrolleyFar = 1.0e6;

}  // namespace wiresim
