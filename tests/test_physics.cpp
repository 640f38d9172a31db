// Physics laws of MODEL.md §1-§5, each test one identity.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cstring>
#include <limits>
#include <random>

#include "wiresim/dynamics.hpp"
#include "wiresim/feasibility.hpp"
#include "wiresim/geometry.hpp"
#include "wiresim/regressor.hpp"
#include "wiresim/rotation.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/trajectory.hpp"

namespace wiresim {
namespace {

struct Rng {
  std::mt19937 gen{12345};
  double uniform(double lo, double hi) { return std::uniform_real_distribution<>(lo, hi)(gen); }
  Vec3 vec3(double a) { return Vec3(uniform(-a, a), uniform(-a, a), uniform(-a, a)); }
  Vec6 vec6(double a) {
    Vec6 v;
    v << vec3(a), vec3(a);
    return v;
  }
  Vec3 attitude() { return Vec3(uniform(-1, 1), uniform(-1.2, 1.2), uniform(-3, 3)); }
  Body body() {
    Body b;
    b.mass = uniform(1.0, 50.0);
    Mat3 a = Mat3::Random();
    b.inertia = a * a.transpose() + 0.1 * Mat3::Identity();  // symmetric positive definite
    return b;
  }
};

TEST(Rotation, MatrixIsOrthonormalWithUnitDeterminant) {
  Rng rng;
  for (int k = 0; k < 50; ++k) {
    const Mat3 r = rotation_matrix(rng.attitude());
    EXPECT_LT((r * r.transpose() - Mat3::Identity()).norm(), 1e-14);
    EXPECT_NEAR(r.determinant(), 1.0, 1e-14);
  }
}

TEST(Rotation, EulerRateMatrixGivesWorldAngularVelocity) {
  // R_dot R^T = S(omega) with omega = E(theta) theta_dot (MODEL.md §1), by central differences.
  Rng rng;
  for (int k = 0; k < 20; ++k) {
    const Vec3 th = rng.attitude(), thd = rng.vec3(2.0);
    const double h = 1e-6;
    const Mat3 rdot = (rotation_matrix(th + h * thd) - rotation_matrix(th - h * thd)) / (2 * h);
    const Mat3 s = rdot * rotation_matrix(th).transpose();
    const Vec3 omega = euler_rate_matrix(th) * thd;
    EXPECT_LT((s - skew(omega)).norm(), 1e-8);
    EXPECT_LT((euler_rates(th, omega) - thd).norm(), 1e-12);
  }
}

TEST(Rotation, EulerRateMatrixDerivativeMatchesFiniteDifference) {
  Rng rng;
  for (int k = 0; k < 20; ++k) {
    const Vec3 th = rng.attitude(), thd = rng.vec3(2.0);
    const double h = 1e-6;
    const Mat3 fd = (euler_rate_matrix(th + h * thd) - euler_rate_matrix(th - h * thd)) / (2 * h);
    EXPECT_LT((euler_rate_matrix_derivative(th, thd) - fd).norm(), 1e-8);
  }
}

TEST(Rotation, SkewIsTheCrossProduct) {
  Rng rng;
  const Vec3 a = rng.vec3(3), b = rng.vec3(3);
  EXPECT_LT((skew(a) * b - a.cross(b)).norm(), 1e-14);
}

class RegressorLayouts : public ::testing::TestWithParam<ParameterLayout> {};

TEST_P(RegressorLayouts, RegressorTimesParametersEqualsDynamics) {
  // Y p = M nu_r_dot + C(theta, omega) nu_r + G, against M, C, G written out directly (§3).
  Rng rng;
  const ParameterLayout layout = GetParam();
  for (int k = 0; k < 100; ++k) {
    Body body = rng.body();
    if (layout == ParameterLayout::paper18) {
      // paper18 has J0_12 and J0_21 separately; any J0 works, symmetric or not.
      body.inertia += 0.05 * Mat3::Random();
    }
    const Wrench load{rng.vec3(500), rng.vec3(100)};
    const Mat3 r = rotation_matrix(rng.attitude());
    const Vec3 omega = rng.vec3(2);
    const Vec6 nu_r = rng.vec6(3), nu_r_dot = rng.vec6(5);
    Vec6 nu;
    nu << rng.vec3(1), omega;
    const Regressor y = regressor(layout, r, omega, nu_r, nu_r_dot);
    ASSERT_EQ(y.cols(), parameter_count(layout));
    const ParamVec p = parameter_vector(layout, body, load);
    const Vec6 direct = mass_matrix(body, r) * nu_r_dot + coriolis_matrix(body, r, omega) * nu_r +
                        gravity_load_vector(body, load);
    EXPECT_LT((y * p - direct).norm(), 1e-10 * (1.0 + direct.norm())) << "sample " << k;
  }
}

INSTANTIATE_TEST_SUITE_P(BothLayouts, RegressorLayouts,
                         ::testing::Values(ParameterLayout::paper18, ParameterLayout::minimal13),
                         [](const auto& info) { return std::string(to_string(info.param)); });

TEST(Dynamics, MassMatrixDerivativeMinusTwoCoriolisIsSkewSymmetric) {
  // M_dot - 2C skew-symmetric along a motion theta(t), M_dot by central differences (§3).
  Rng rng;
  for (int k = 0; k < 30; ++k) {
    const Body body = rng.body();
    const Vec3 th = rng.attitude(), thd = rng.vec3(2);
    const double h = 1e-6;
    const Mat6 mdot = (mass_matrix(body, rotation_matrix(th + h * thd)) -
                       mass_matrix(body, rotation_matrix(th - h * thd))) /
                      (2 * h);
    const Vec3 omega = euler_rate_matrix(th) * thd;
    const Mat6 n = mdot - 2.0 * coriolis_matrix(body, rotation_matrix(th), omega);
    const double scale = mdot.norm() + 1.0;
    EXPECT_LT((n + n.transpose()).norm(), 1e-7 * scale);
    // and it is not trivially zero: C contributes
    EXPECT_GT(n.norm(), 1e-3 * scale);
  }
}

TEST(Dynamics, BodyAccelerationInvertsInverseDynamics) {
  Rng rng;
  for (int k = 0; k < 30; ++k) {
    const Body body = rng.body();
    const Wrench load{rng.vec3(500), rng.vec3(100)};
    const Mat3 r = rotation_matrix(rng.attitude());
    const Vec6 nu = rng.vec6(2), acc = rng.vec6(4);
    const Vec6 w = inverse_dynamics(body, r, nu, acc, load);
    EXPECT_LT((body_acceleration(body, r, nu, load, w) - acc).norm(), 1e-10);
  }
}

TEST(Geometry, TensionVectorsReproduceWrenchAndPlaneConditions) {
  Rng rng;
  const Geometry g = paper_geometry();
  for (int k = 0; k < 50; ++k) {
    const Vec3 x(rng.uniform(0, 5), rng.uniform(1, 6), rng.uniform(0.5, 1.5));
    const WireFrame f = wire_frame(g, x, rotation_matrix(0.3 * rng.attitude()));
    const Mat9 b = distribution_matrix(f);
    const Vec6 w = rng.vec6(800);
    const Vec9 u = wire_tension_vectors(b, w);
    EXPECT_LT((applied_wrench(f, u) - w).norm(), 1e-9 * w.norm());
    for (int i = 0; i < 3; ++i) {
      // n_i . T_i = 0 (eq. 4)
      EXPECT_NEAR(f.normal[i].dot(u.segment<3>(3 * i)), 0.0, 1e-9 * u.norm() * f.normal[i].norm());
    }
  }
}

TEST(Geometry, TrolleySolutionLiesOnRailAlongTensionDirection) {
  Rng rng;
  const Geometry g = paper_geometry();
  int pulling = 0, pushing = 0;
  for (int k = 0; k < 200; ++k) {
    const Vec3 x(rng.uniform(0, 5), rng.uniform(1, 6), rng.uniform(0.5, 1.5));
    const WireFrame f = wire_frame(g, x, rotation_matrix(0.3 * rng.attitude()));
    const Vec9 u = wire_tension_vectors(distribution_matrix(f), rng.vec6(800));
    const auto wires = solve_wires(g, f, u);
    for (int i = 0; i < 3; ++i) {
      const WireState& w = wires[i];
      ASSERT_EQ(w.degeneracy, WireDegeneracy::none);
      const Vec3 t = u.segment<3>(3 * i);
      const Vec3 trolley = g.rails[i].origin + w.trolley * g.rails[i].direction;
      const Vec3 wire = trolley - f.attachment[i];
      // the wire from c_i to a_i has length l_i and is parallel to T_i, with the sign of mu_i
      EXPECT_NEAR(wire.norm(), w.length, 1e-9 * (1 + w.length));
      EXPECT_LT(wire.normalized().cross(t.normalized()).norm(), 1e-9);
      EXPECT_NEAR(wire.dot(t) > 0 ? 1.0 : -1.0, w.signed_tension > 0 ? 1.0 : -1.0, 0.0);
      EXPECT_NEAR(std::abs(w.signed_tension), t.norm(), 1e-12 * t.norm());
      (w.pushing() ? pushing : pulling)++;
    }
  }
  // random wrenches exercise both signs
  EXPECT_GT(pulling, 0);
  EXPECT_GT(pushing, 0);
}

TEST(Geometry, DegenerateWiresAreFlagged) {
  const Geometry g = paper_geometry();
  const WireFrame f = wire_frame(g, Vec3(2, 3, 1), Mat3::Identity());
  Vec9 u = Vec9::Zero();
  u.segment<3>(3) = 100.0 * g.rails[1].direction;  // wire 2 parallel to its rail
  const auto wires = solve_wires(g, f, u);
  EXPECT_EQ(wires[0].degeneracy, WireDegeneracy::zero_tension);
  EXPECT_EQ(wires[1].degeneracy, WireDegeneracy::parallel_to_rail);
}

// The wires of `g` with all three rails and attachments made the first's: B is singular.
WireFrame coincident_frame(Geometry g) {
  g.rails[1] = g.rails[2] = g.rails[0];
  g.attachments[1] = g.attachments[2] = g.attachments[0];
  return wire_frame(g, Vec3(2, 3, 1), Mat3::Identity());
}

TEST(Geometry, ConditionNumberIsTheExactOneNormBoundedByTheEstimateAndTheTwoNorm) {
  // kappa_1(B) = ||B||_1 ||B^-1||_1 (what the monitors record) against a dynamic-size inverse
  // by full pivoting; Hager's estimate (Eigen's rcond) can only fall short of it, and norm
  // equivalence in R^9 puts it within [kappa_2 / 9, 9 kappa_2].
  Rng rng;
  const Geometry g = paper_geometry();
  int estimate_short = 0;
  for (int k = 0; k < 200; ++k) {
    const Vec3 x(rng.uniform(0, 5), rng.uniform(1, 6), rng.uniform(0.5, 1.5));
    const WireFrame f = wire_frame(g, x, rotation_matrix(0.3 * rng.attitude()));
    const Mat9 b = distribution_matrix(f);
    const Eigen::MatrixXd inv = Eigen::MatrixXd(b).fullPivLu().inverse();
    const double exact =
        b.cwiseAbs().colwise().sum().maxCoeff() * inv.cwiseAbs().colwise().sum().maxCoeff();
    const double kappa = condition_one_norm(b);
    EXPECT_NEAR(kappa, exact, 1e-12 * exact);
    double from_solve = 0.0;
    const Vec6 w = rng.vec6(800);
    const Vec9 u = wire_tension_vectors(b, w, from_solve);
    EXPECT_EQ(from_solve, kappa);  // the same LU, the same bits
    EXPECT_EQ(u, wire_tension_vectors(b, w));
    const double estimate = 1.0 / b.partialPivLu().rcond();
    EXPECT_LE(estimate, kappa * (1.0 + 1e-12));
    if (estimate < kappa * (1.0 - 1e-9)) ++estimate_short;
    const double k2 = condition_number(b);
    EXPECT_GE(kappa, k2 / 9.0);
    EXPECT_LE(kappa, 9.0 * k2);
  }
  std::printf("Hager's estimate fell short of kappa_1 in %d of 200 poses\n", estimate_short);
  // Coincident rails: a zero row block, B singular
  const Mat9 singular = distribution_matrix(coincident_frame(g));
  EXPECT_TRUE(std::isinf(condition_one_norm(singular)));
  // singular to working precision (a row of 1e-310: the inverse overflows), and a NaN entry
  Mat9 tiny = distribution_matrix(wire_frame(g, Vec3(2, 3, 1), Mat3::Identity()));
  tiny.row(4) *= 1e-310;
  EXPECT_TRUE(std::isinf(condition_one_norm(tiny)));
  double k = 0.0;
  wire_tension_vectors(tiny, Vec6::Ones(), k);
  EXPECT_TRUE(std::isinf(k));
  Mat9 nan = tiny;
  nan(2, 3) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(std::isnan(condition_one_norm(nan)));
}
// solver.wire_solve = "reduced" (the default): T3 eliminated through the force balance, a 6 x 6
// LU, against "full", Eigen's LU of the whole 9 x 9 B (the path before, wire_tension_vectors'
// bits): both backward stable, so they agree within a small multiple of kappa(B) eps.
TEST(Geometry, ReducedWireSolveAgreesWithTheFullLuWithinKappaEps) {
  Rng rng;
  const Geometry g = paper_geometry();
  constexpr double eps = std::numeric_limits<double>::epsilon();
  double worst = 0.0;
  for (int k = 0; k < 200; ++k) {
    const Vec3 x(rng.uniform(0, 5), rng.uniform(1, 6), rng.uniform(0.5, 1.5));
    const WireFrame f = wire_frame(g, x, rotation_matrix(0.3 * rng.attitude()));
    const Mat9 b = distribution_matrix(f);
    const WireSolver reduced(f, WireSolveKind::reduced), full(f, WireSolveKind::full);
    const Vec6 w = rng.vec6(800);
    const Vec9 uf = full.tensions(w);
    EXPECT_EQ(uf, wire_tension_vectors(b, w));  // "full" is the present path, bit for bit
    EXPECT_EQ(full.condition_one_norm(), condition_one_norm(b));
    const double kappa = condition_one_norm(b);
    const Vec9 ur = reduced.tensions(w);
    EXPECT_LT((ur - uf).norm(), 10.0 * kappa * eps * uf.norm());
    worst = std::max(worst, (ur - uf).norm() / (kappa * eps * uf.norm()));
    EXPECT_LT((applied_wrench(f, ur) - w).norm(), 1e-12 * w.norm());
    for (int i = 0; i < 3; ++i)  // n_i . T_i = 0 (eq. 4)
      EXPECT_NEAR(f.normal[i].dot(ur.segment<3>(3 * i)), 0.0,
                  1e-12 * ur.norm() * f.normal[i].norm());
    // a general right-hand side [f; tau; c] (the sensitivities' first-order correction)
    Vec9 rhs;
    rhs << rng.vec6(800), rng.vec6(10).head<3>();
    const Vec9 xr = reduced.solve(rhs);
    EXPECT_LT((b * xr - rhs).norm(), 1e-12 * (b.norm() * xr.norm()));
    EXPECT_LT((xr - full.solve(rhs)).norm(), 10.0 * kappa * eps * xr.norm());
    // cond(B) from the reduced inverse: the same number to rounding
    EXPECT_NEAR(reduced.condition_one_norm(), kappa, 10.0 * kappa * eps * kappa);
    // ... whose columns are B^{-1}'s, each one (a sign slipped in one column of the assembly
    // would leave the 1-norm as it is)
    const Mat9 inv_r = reduced.inverse(), inv_f = full.inverse();
    const double inv_norm = inv_f.cwiseAbs().colwise().sum().maxCoeff();
    for (int j = 0; j < 9; ++j) {
      EXPECT_LT((inv_r.col(j) - inv_f.col(j)).lpNorm<1>(), 10.0 * kappa * eps * inv_norm)
          << "column " << j;
      // the same factors' solve of e_j, to rounding (the 6 x 9 solve and the vector solve
      // round differently, and so do (e_j - a) - b there and (-a - b) + e_j here)
      EXPECT_LT((inv_r.col(j) - reduced.solve(Vec9::Unit(j))).lpNorm<1>(),
                10.0 * kappa * eps * inv_norm)
          << "column " << j;
    }
    EXPECT_LT((inv_r * b - Mat9::Identity()).lpNorm<Eigen::Infinity>(), 100.0 * kappa * eps);
  }
  std::printf("|u_reduced - u_full| <= %.2f kappa_1(B) eps |u|\n", worst);
  // Coincident rails and attachments: B singular, exactly (an exact zero pivot of R)
  const WireFrame coincident = coincident_frame(g);
  EXPECT_TRUE(std::isinf(WireSolver(coincident, WireSolveKind::reduced).condition_one_norm()));
  EXPECT_TRUE(std::isinf(WireSolver(coincident, WireSolveKind::full).condition_one_norm()));
  // singular to working precision (a plane normal of 1e-310: the inverse overflows), and NaN
  WireFrame tiny = wire_frame(g, Vec3(2, 3, 1), Mat3::Identity());
  tiny.normal[1] *= 1e-310;
  EXPECT_TRUE(std::isinf(WireSolver(tiny, WireSolveKind::reduced).condition_one_norm()));
  WireFrame nan = tiny;
  nan.lever[0](1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(std::isnan(WireSolver(nan, WireSolveKind::reduced).condition_one_norm()));
  EXPECT_TRUE(std::isnan(WireSolver(nan, WireSolveKind::full).condition_one_norm()));
}

TEST(Trajectory, QuinticIsRestToRestAndDerivativesAreConsistent) {
  const Scenario s = paper_scenario();
  const auto p0 = reference_at(s.reference, 0.0), p1 = reference_at(s.reference, 8.0);
  EXPECT_LT((p0.q - s.reference.start).norm(), 1e-15);
  EXPECT_LT((p1.q - s.reference.goal).norm(), 1e-14);
  EXPECT_LT(p0.q_dot.norm() + p0.q_ddot.norm() + p1.q_dot.norm() + p1.q_ddot.norm(), 1e-12);
  for (double t : {0.7, 2.1, 4.0, 6.3}) {
    const double h = 1e-5;
    const auto a = reference_at(s.reference, t - h), b = reference_at(s.reference, t + h),
               c = reference_at(s.reference, t);
    EXPECT_LT(((b.q - a.q) / (2 * h) - c.q_dot).norm(), 1e-8);
    EXPECT_LT(((b.q_dot - a.q_dot) / (2 * h) - c.q_ddot).norm(), 1e-8);
  }
  EXPECT_LT((reference_at(s.reference, 9.5).q - s.reference.goal).norm(), 1e-14);
  // the metric grid's pose-only evaluation: the same bits, before, during and after the move
  for (int k = -10; k <= 10010; ++k) {
    const double t = 1e-3 * k;
    const Vec6 q = reference_pose_at(s.reference, t), full = reference_at(s.reference, t).q;
    ASSERT_EQ(std::memcmp(q.data(), full.data(), sizeof(double) * 6), 0) << "t " << t;
  }
}

TEST(Feedforward, PlantAccelerationUnderFeedforwardTensionsIsTheReference) {
  // u = B^{-1}[w_ff; 0], applied to the rigid body, gives nu_dot = nu_d_dot (§3, §4).
  const Scenario s = paper_scenario();
  const Load load(s.loads, walking_frame(s.reference.start, s.reference.goal));
  for (double t : {0.3, 1.49, 3.0, 5.5, 7.9}) {
    const ReferencePoint ref = reference_at(s.reference, t);
    const Vec3 th = ref.q.tail<3>(), thd = ref.q_dot.tail<3>();
    const Mat3 r = rotation_matrix(th);
    const WireFrame f = wire_frame(s.geometry, ref.q.head<3>(), r);
    const Vec9 u = wire_tension_vectors(distribution_matrix(f), feedforward_wrench(s, load, t));
    Vec6 nu, nu_dot;
    nu << ref.q_dot.head<3>(), euler_rate_matrix(th) * thd;
    nu_dot << ref.q_ddot.head<3>(),
        euler_rate_matrix_derivative(th, thd) * thd + euler_rate_matrix(th) * ref.q_ddot.tail<3>();
    const Vec6 acc = body_acceleration(s.body, r, nu, load.at(t), applied_wrench(f, u));
    EXPECT_LT((acc - nu_dot).norm(), 1e-9) << "t = " << t;
  }
}

TEST(Feasibility, PaperScenarioIsFeasibleWithTheIndependentFigures) {
  // Independent feedforward (true parameters, inertia included, 1 ms over 10 s): minimum
  // tension 289.5 N on wire 3 near t = 1.49 s, worst cond(B) 14.6 (issue #2).
  const Scenario s = paper_scenario();
  const FeasibilityReport r = check_feasibility(s, 1e-3, 10.0);
  EXPECT_TRUE(r.feasible());
  int worst = 0;
  for (int i = 1; i < 3; ++i)
    if (r.wires[i].min_tension < r.wires[worst].min_tension) worst = i;
  EXPECT_EQ(worst, 2);
  EXPECT_NEAR(r.wires[2].min_tension, 289.5, 0.5);
  EXPECT_NEAR(r.wires[2].min_tension_time, 1.49, 0.02);
  EXPECT_NEAR(r.worst_condition, 14.6, 0.05);
  for (int i = 0; i < 3; ++i) {
    EXPECT_GE(r.wires[i].trolley_min, s.geometry.rails[i].travel_min);
    EXPECT_LE(r.wires[i].trolley_max, s.geometry.rails[i].travel_max);
  }
}

TEST(Feasibility, UpwardLoadBeyondTheWeightNeedsPushingWires) {
  // An upward external force (z down: f_z < 0) larger than m g can only be balanced by wires
  // that push: every tension must come out negative somewhere and be reported.
  Scenario s = paper_scenario();
  s.loads.model = LoadModel::table;
  s.loads.table = {{0.0, Vec3(0, 0, -500.0), Vec3::Zero()},
                   {10.0, Vec3(0, 0, -500.0), Vec3::Zero()}};
  const FeasibilityReport r = check_feasibility(s, 1e-2, 10.0);
  EXPECT_FALSE(r.every_wire_taut);
  EXPECT_FALSE(r.feasible());
  ASSERT_FALSE(r.violations.empty());
  EXPECT_NE(r.violations.front().find("would have to push"), std::string::npos);
  double total = 0.0;
  for (const auto& w : r.wires) total += w.min_tension;
  EXPECT_LT(total, 0.0);
}

TEST(Feasibility, SingularDistributionMatrixIsRefused) {
  // All three rails identical and attachments coincident: B loses rank.
  Scenario s = paper_scenario();
  for (int i = 0; i < 3; ++i) {
    s.geometry.rails[i] = s.geometry.rails[0];
    s.geometry.attachments[i] = Vec3(0, 0, 0.3);
  }
  EXPECT_THROW(check_feasibility(s, 1e-2, 10.0), std::domain_error);
}

}  // namespace
}  // namespace wiresim
