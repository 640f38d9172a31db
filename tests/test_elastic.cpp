// The physical plant of MODEL.md §10 as pure functions: the exact Jacobian, the rope law, the
// actuator commands and their unrealisable witness, the trolley feedforward, the rig's start.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "elastic_rig.hpp"
#include "wiresim/elastic.hpp"
#include "wiresim/geometry.hpp"
#include "wiresim/rotation.hpp"

namespace wiresim {
namespace {

namespace ix = elastic_index;

struct RandomPoint {
  ElasticState y;
  ElasticInputs in;
};

// A random plant state near the rig's start: every wire stretched by 0.1-1 %, trolleys anywhere
// on their travel, body moving and turning, random commands, feedforward rates and loads.
RandomPoint random_point(std::mt19937& rng, const Geometry& g, const ElasticParams& p) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), pos(0.0, 1.0);
  RandomPoint r;
  ElasticState& y = r.y;
  y.segment<3>(ix::position) = Vec3(0.5, 1.0, 1.0) + 0.1 * Vec3(u(rng), u(rng), u(rng));
  y.segment<3>(ix::attitude) = 0.3 * Vec3(u(rng), u(rng), u(rng));
  y.segment<3>(ix::velocity) = Vec3(u(rng), u(rng), u(rng));
  y.segment<3>(ix::omega) = Vec3(u(rng), u(rng), u(rng));
  for (int i = 0; i < 3; ++i) {
    const Rail& rail = g.rails[i];
    y(ix::trolley + i) = rail.travel_min + pos(rng) * (rail.travel_max - rail.travel_min);
    y(ix::trolley_rate + i) = u(rng);
    y(ix::length + i) = 1.0;
    y(ix::length_rate + i) = 0.5 * u(rng);
  }
  const auto w = wire_kinematics(g, p, y);
  for (int i = 0; i < 3; ++i) y(ix::length + i) = w[i].length * (1.0 - 0.001 - 0.009 * pos(rng));
  for (int i = 0; i < 3; ++i) {
    const Rail& rail = g.rails[i];
    r.in.command(i) = rail.travel_min + pos(rng) * (rail.travel_max - rail.travel_min);
    r.in.command(3 + i) = 20.0 + 480.0 * pos(rng);
    r.in.trolley_rate_ff(i) = u(rng);
  }
  r.in.load.force = Vec3(30 * u(rng), 30 * u(rng), 450 + 150 * u(rng));
  r.in.load.torque = Vec3(5 * u(rng), 5 * u(rng), u(rng));
  return r;
}

// Central differences of the right-hand side in state k (or command k - 24), step
// h_k = 1e-5 max(1, |x_k|).
Eigen::Matrix<double, kElasticStates, 1> central_column(const Geometry& g, const Body& b,
                                                        const ElasticParams& p,
                                                        const ElasticModes& m,
                                                        const RandomPoint& pt, int k) {
  RandomPoint plus = pt, minus = pt;
  double h;
  if (k < kElasticStates) {
    h = 1e-5 * std::max(1.0, std::abs(pt.y(k)));
    plus.y(k) += h;
    minus.y(k) -= h;
  } else {
    const int c = k - kElasticStates;
    h = 1e-5 * std::max(1.0, std::abs(pt.in.command(c)));
    plus.in.command(c) += h;
    minus.in.command(c) -= h;
  }
  return (elastic_rhs(g, b, p, m, plus.in, plus.y) - elastic_rhs(g, b, p, m, minus.in, minus.y)) /
         (2.0 * h);
}

constexpr std::array<TrolleyMode, 7> kTrolleyModes{
    TrolleyMode::free,      TrolleyMode::stop_min,  TrolleyMode::stop_max, TrolleyMode::speed_min,
    TrolleyMode::speed_max, TrolleyMode::accel_min, TrolleyMode::accel_max};

// Mode combination `code` (0 .. 14^3 - 1): per wire, taut or slack and one of the 7 trolley
// modes.
ElasticModes mode_combination(int code) {
  ElasticModes m;
  for (int i = 0; i < 3; ++i) {
    m.wire[i] = (code % 2) ? WireMode::slack : WireMode::taut;
    code /= 2;
    m.trolley[i] = kTrolleyModes[code % 7];
    code /= 7;
  }
  return m;
}

// Parameters that differ per wire, with the trolley limits on.
ElasticParams varied_params() {
  ElasticParams p;
  p.ea = Vec3(8e3, 1e4, 1.3e4);
  p.beta = Vec3(1e-3, 2e-3, 4e-3);
  p.trolley_speed_limit = 2.0;
  p.trolley_accel_limit = 5.0;
  return p;
}

// Every combination of wire mode (taut, slack) and trolley mode (7) on every wire:
// (2 x 7)^3 = 2744 mode combinations, each at its own random state, with the winch driven by
// its tension command and with both feedforwards on; every 7th combination with the winch held
// and the feedforwards off.
TEST(ElasticJacobian, MatchesCentralDifferencesInEveryModeCombination) {
  const Geometry g = rig_geometry();
  const Body body;
  std::mt19937 rng(20261213);
  double worst = 0.0;
  int worst_row = 0, worst_col = 0;
  int combos = 0;
  for (int code = 0; code < 14 * 14 * 14; ++code) {
    const ElasticModes m = mode_combination(code);
    ElasticParams p = varied_params();
    RandomPoint pt = random_point(rng, g, p);
    if (code % 7 == 3) {
      p.trolley_feedforward = false;
      p.winch_feedforward = false;
      pt.in.winch_held = true;
      pt.in.held_length = pt.y.segment<3>(ix::length) * 1.001;
    }
    ElasticJacobian dfdy;
    ElasticCommandJacobian dfdu;
    elastic_jacobian(g, body, p, m, pt.in, pt.y, dfdy, dfdu);
    for (int k = 0; k < kElasticStates + kElasticCommands; ++k) {
      const auto fd = central_column(g, body, p, m, pt, k);
      const Eigen::Matrix<double, kElasticStates, 1> ad =
          k < kElasticStates ? ElasticState(dfdy.col(k))
                             : ElasticState(dfdu.col(k - kElasticStates));
      for (int r = 0; r < kElasticStates; ++r) {
        // Central differences: truncation h^2 |f'''| / 6 (relative, < 1e-7 here) and rounding
        // eps |f_terms| / h, with servo terms up to w_w^2 L ~ 6e4 that cancel: ~1.3e-6
        // absolute. Bound: 1e-6 relative plus 1e-5 absolute (entries are 1e0..1e4).
        const double err = std::abs(fd(r) - ad(r)) / (1e-6 * std::abs(ad(r)) + 1e-5);
        if (err > worst) worst = err, worst_row = r, worst_col = k;
        ASSERT_LT(err, 1.0) << "code " << code << " row " << r << " col " << k << " ad " << ad(r)
                            << " fd " << fd(r);
      }
    }
    ++combos;
  }
  EXPECT_EQ(combos, 2744);
  std::printf("worst Jacobian error / bound over %d mode combinations: %.2e (row %d, col %d)\n",
              combos, worst, worst_row, worst_col);
}

// Negative control: the check above can fail. The taut and slack Jacobians differ by the rope's
// stiffness EA/L in the body rows, far beyond the tolerance.
TEST(ElasticJacobian, DiffersBetweenTautAndSlackByTheRopeStiffness) {
  const Geometry g = rig_geometry();
  const Body body;
  std::mt19937 rng(7);
  const ElasticParams p;
  const RandomPoint pt = random_point(rng, g, p);
  ElasticModes taut, slack;
  slack.wire[0] = WireMode::slack;
  ElasticJacobian a, b;
  ElasticCommandJacobian ca, cb;
  elastic_jacobian(g, body, p, taut, pt.in, pt.y, a, ca);
  elastic_jacobian(g, body, p, slack, pt.in, pt.y, b, cb);
  // d(v_dot)/d(L_1) of a taut wire: about (EA/L)(1 + e/L)/m along n_hat_1, so > 100 /s^2 here
  const Vec3 col = (a - b).block<3, 1>(ix::velocity, ix::length);
  EXPECT_GT(col.norm(), 0.9 * p.ea(0) / pt.y(ix::length) / body.mass);
}

// The forward sensitivities' exact rows (elastic_directional: N directions through one
// automatic-differentiation pass of 4 or 8 lanes, several passes beyond 8) against the full
// Jacobian times each direction, for 1, 5 and 9 directions (one 4-lane pass, one 8-lane pass,
// two 8-lane passes), in a sample of the mode combinations. Both are exact derivatives of the
// same arithmetic: they agree to rounding.
TEST(ElasticDirectional, EqualsTheJacobianTimesEachDirection) {
  const Geometry g = rig_geometry();
  const Body body;
  std::mt19937 rng(20261223);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  double worst = 0.0;
  for (int code = 0; code < 14 * 14 * 14; code += 97) {
    const ElasticModes m = mode_combination(code);
    const ElasticParams p = varied_params();
    const RandomPoint pt = random_point(rng, g, p);
    ElasticJacobian dfdy;
    ElasticCommandJacobian dfdu;
    elastic_jacobian(g, body, p, m, pt.in, pt.y, dfdy, dfdu);
    for (int n : {1, 5, 9}) {
      std::vector<ElasticState> dy(n), out(n);
      std::vector<ElasticCommandVec> du(n);
      for (int k = 0; k < n; ++k) {
        for (int r = 0; r < kElasticStates; ++r) dy[k](r) = u(rng);
        for (int r = 0; r < kElasticCommands; ++r) du[k](r) = 10.0 * u(rng);
      }
      elastic_directional(g, body, p, m, pt.in, pt.y, n, dy.data(), du.data(), out.data());
      for (int k = 0; k < n; ++k) {
        const ElasticState want = dfdy * dy[k] + dfdu * du[k];
        const double scale = dfdy.cwiseAbs().maxCoeff() + dfdu.cwiseAbs().maxCoeff();
        const double err = (out[k] - want).cwiseAbs().maxCoeff() / scale;
        worst = std::max(worst, err);
        ASSERT_LT(err, 1e-13) << "code " << code << " n " << n << " direction " << k;
      }
    }
  }
  std::printf("worst |directional - J d| / max|J| = %.2e\n", worst);
}

TEST(ElasticRope, TensionIsNeverNegativeAndIsTheForceWhenTaut) {
  const Geometry g = rig_geometry();
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  ElasticParams p;
  int taut = 0, slack_pos = 0, slack_neg = 0;
  for (int n = 0; n < 20000; ++n) {
    RandomPoint pt = random_point(rng, g, p);
    for (int i = 0; i < 3; ++i) {  // stretch from -2 % to +2 %, rates up to 2 m/s
      pt.y(ix::length + i) *= 1.0 + 0.02 * u(rng);
      pt.y(ix::length_rate + i) = 2.0 * u(rng);
    }
    const auto w = wire_kinematics(g, p, pt.y);
    for (int i = 0; i < 3; ++i) {
      ASSERT_GE(w[i].tension, 0.0);
      if (w[i].stretch > 0.0 && w[i].force > 0.0) {
        ASSERT_EQ(w[i].tension, w[i].force);
        ++taut;
      } else {
        ASSERT_EQ(w[i].tension, 0.0);
        (w[i].stretch > 0.0 ? slack_pos : slack_neg)++;
      }
    }
  }
  // every branch was exercised, including slack with positive stretch (f < 0, e > 0)
  EXPECT_GT(taut, 1000);
  EXPECT_GT(slack_pos, 100);
  EXPECT_GT(slack_neg, 1000);
}

// Along a path on which the wire shortens (e_dot < 0), f = (EA/L)(e + beta e_dot) reaches 0
// while e > 0, and t falls to 0 continuously: |t(s + ds) - t(s)| = O(ds) across the crossing.
TEST(ElasticRope, TautToSlackIsContinuous) {
  const test::RigStart rig = test::rig_start();
  const ElasticParams& p = rig.params;
  const auto tension_at = [&](double z) {
    ElasticState y = rig.y0;
    y(ix::position + 2) = z;  // body moving up (z down) at 0.5 m/s shortens every wire
    y(ix::velocity + 2) = -0.5;
    return wire_kinematics(rig.geometry, p, y);
  };
  // find the crossing of f_1 by bisection in z
  double lo = 0.9, hi = 1.0;  // f_1 < 0 at lo (body higher), > 0 at hi
  ASSERT_LT(tension_at(lo)[0].force, 0.0);
  ASSERT_GT(tension_at(hi)[0].force, 0.0);
  for (int k = 0; k < 200; ++k) {
    const double mid = 0.5 * (lo + hi);
    (tension_at(mid)[0].force > 0.0 ? hi : lo) = mid;
  }
  EXPECT_GT(tension_at(hi)[0].stretch, 0.0);  // it goes slack with positive stretch
  for (double dz : {1e-4, 1e-6, 1e-8}) {
    const double jump = tension_at(hi + dz)[0].tension - tension_at(hi - dz)[0].tension;
    // stiffness EA/L ~ 4e3 N/m: the change is that times 2 dz, no more
    EXPECT_LT(std::abs(jump), 2.0 * dz * 1.5 * p.ea(0) / rig.y0(ix::length)) << dz;
  }
}

// Slack -> taut through e = 0 with e_dot > 0: t jumps from 0 to (EA/L) beta e_dot, the damping
// term (MODEL.md §10).
TEST(ElasticRope, SlackToTautJumpEqualsTheDampingTerm) {
  const test::RigStart rig = test::rig_start();
  ElasticParams p = rig.params;
  ElasticState y = rig.y0;
  y(ix::velocity + 2) = 0.7;  // falling: every wire lengthens
  auto w0 = wire_kinematics(rig.geometry, p, y);
  for (int i = 0; i < 3; ++i) y(ix::length + i) = w0[i].length;  // e = 0
  for (const double de : {-1e-12, 1e-12}) {
    ElasticState yy = y;
    for (int i = 0; i < 3; ++i) yy(ix::length + i) -= de;
    const auto w = wire_kinematics(rig.geometry, p, yy);
    for (int i = 0; i < 3; ++i) {
      const double damping = p.ea(i) / yy(ix::length + i) * p.beta(i) * w[i].length_rate;
      ASSERT_GT(w[i].length_rate, 0.1);
      if (de < 0)
        EXPECT_EQ(w[i].tension, 0.0);
      else
        EXPECT_NEAR(w[i].tension, damping, 1e-6 * damping + p.ea(i) * 2e-12);
    }
  }
}

// The body rows of the right-hand side are MODEL.md §3 with sum t_i n_hat_i: checked against
// dynamics.cpp's body_acceleration with the rope wrench.
TEST(ElasticRhs, BodyRowsAreModel3WithTheRopeWrench) {
  const Geometry g = rig_geometry();
  const Body body;
  std::mt19937 rng(3);
  const ElasticParams p;
  for (int n = 0; n < 50; ++n) {
    const RandomPoint pt = random_point(rng, g, p);
    const auto w = wire_kinematics(g, p, pt.y);
    Vec3 t;
    for (int i = 0; i < 3; ++i) t(i) = w[i].force;
    const Vec6 wrench = rope_wrench(w, t);
    const Mat3 rot = rotation_matrix(pt.y.segment<3>(ix::attitude));
    const Vec6 nu = pt.y.segment<6>(ix::velocity);
    const Vec6 acc = body_acceleration(body, rot, nu, pt.in.load, wrench);
    const ElasticState f = elastic_rhs(g, body, p, ElasticModes{}, pt.in, pt.y);
    EXPECT_LT((f.segment<6>(ix::velocity) - acc).norm(), 1e-9 * (1.0 + acc.norm()));
    EXPECT_LT((f.segment<3>(ix::attitude) -
               euler_rates(pt.y.segment<3>(ix::attitude), pt.y.segment<3>(ix::omega)))
                  .norm(),
              1e-12);
    // servos: trolley and winch laws of §10
    for (int i = 0; i < 3; ++i) {
      const double k = p.ea(i) / (p.ea(i) + pt.in.command(3 + i));
      const double lw = p.omega_w * p.omega_w * (w[i].length * k - pt.y(ix::length + i)) +
                        2 * p.zeta * p.omega_w * (w[i].length_rate * k - pt.y(ix::length_rate + i));
      EXPECT_NEAR(f(ix::length_rate + i), lw, 1e-9 * (1 + std::abs(lw)));
      const double lt =
          p.omega_t * p.omega_t * (pt.in.command(i) - pt.y(ix::trolley + i)) +
          2 * p.zeta * p.omega_t * (pt.in.trolley_rate_ff(i) - pt.y(ix::trolley_rate + i));
      EXPECT_NEAR(f(ix::trolley_rate + i), lt, 1e-9 * (1 + std::abs(lt)));
    }
  }
}

// Initial state (MODEL.md §10): trolleys at lambda*(0), winches at L*(0), at rest, so each rope
// carries exactly its commanded tension and the ropes apply the controller's first wrench.
TEST(ElasticStart, RopesCarryTheCommandedTensionsAndWrench) {
  const test::RigStart rig = test::rig_start();
  const auto w = wire_kinematics(rig.geometry, rig.params, rig.y0);
  Vec3 t;
  for (int i = 0; i < 3; ++i) {
    EXPECT_FALSE(rig.commands[i].clipped);  // §11: no command clipped at the start
    EXPECT_FALSE(rig.commands[i].unrealisable());
    EXPECT_NEAR(w[i].tension, rig.commands[i].tension, 1e-9 * rig.commands[i].tension);
    t(i) = w[i].tension;
  }
  const Vec6 wr = rope_wrench(w, t);
  EXPECT_LT((wr - rig.wrench).norm(), 1e-8 * rig.wrench.norm());
}

// --------------------------------------------------------------------------------------------
// Commands and the unrealisable witness
// --------------------------------------------------------------------------------------------

TEST(ElasticCommands, AgreeWithSolveWiresAndClipAtTheFloorAndPeak) {
  const test::RigStart rig = test::rig_start();
  const Mat3 rot = Mat3::Identity();
  const WireFrame frame = wire_frame(rig.geometry, Vec3(0.5, 1, 1), rot);
  const auto ws = solve_wires(rig.geometry, frame, rig.u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(rig.commands[i].trolley_unclamped, ws[i].trolley, 1e-9);
    EXPECT_EQ(rig.commands[i].signed_tension, ws[i].signed_tension);
  }
  // a pushing wire: the command is the floor, flagged
  Vec9 u = rig.u;
  u.segment<3>(0) *= -1.0;
  ElasticParams p;
  p.winch_peak_tension = 100.0;
  const auto c = actuator_commands(rig.geometry, frame, u, p);
  EXPECT_LT(c[0].signed_tension, 0.0);
  EXPECT_EQ(c[0].tension, p.t_floor);
  EXPECT_TRUE(c[0].clipped);
  EXPECT_LT(c[0].pulling, 0.0);
  for (int i = 1; i < 3; ++i) {
    EXPECT_GT(rig.commands[i].tension, 100.0);
    EXPECT_EQ(c[i].tension, 100.0);
    EXPECT_TRUE(c[i].peak_limited);
  }
}

// T_i turned within its wire plane through the rail direction: lambda* passes through its pole
// (from +large to -large) and the signed tension changes sign there; the `pulling` witness
// changes sign exactly at the parallel, continuously; the travel witnesses stay finite and
// continuous, negative on both sides of the parallel, and change sign exactly where lambda*
// crosses a rail end.
TEST(ElasticCommands, UnrealisableWitnessChangesSignWithoutThePole) {
  const test::RigStart rig = test::rig_start();
  const WireFrame frame = wire_frame(rig.geometry, Vec3(0.5, 1, 1), Mat3::Identity());
  const int i = 0;
  const Rail& rail = rig.geometry.rails[i];
  const Vec3& s = rail.direction;
  const Vec3 d = rail.origin - frame.attachment[i];
  const Vec3 perp = (d - d.dot(s) * s).normalized();  // in the wire plane, towards the rail
  const double mag = 300.0;
  auto command_at = [&](double alpha) {
    Vec9 u = rig.u;
    u.segment<3>(3 * i) = mag * (std::cos(alpha) * s + std::sin(alpha) * perp);
    return actuator_commands(rig.geometry, frame, u, rig.params)[i];
  };
  // the plane condition holds along the whole path
  EXPECT_LT(std::abs(frame.normal[i].dot(perp)), 1e-12 * frame.normal[i].norm());
  for (const double da : {1e-3, 1e-4, 1e-5}) {
    const WireCommand a = command_at(-da), b = command_at(da);
    // lambda* at its pole: opposite signs, magnitude ~ h / alpha
    EXPECT_GT(std::abs(a.trolley_unclamped), 0.5 / da);
    EXPECT_GT(std::abs(b.trolley_unclamped), 0.5 / da);
    EXPECT_LT(a.trolley_unclamped * b.trolley_unclamped, 0.0);
    EXPECT_LT(a.signed_tension * b.signed_tension, 0.0);  // sign change through the pole
    // pulling witness: odd in alpha, linear near 0 (h alpha / |T|)
    EXPECT_LT(a.pulling * b.pulling, 0.0);
    EXPECT_LT(std::abs(a.pulling), 2.0 * da * d.norm());
    // travel witnesses: continuous (change O(alpha)) and unrealisable on both sides
    EXPECT_LT(std::abs(a.travel_min - b.travel_min), 4.0 * da * d.norm());
    EXPECT_LT(std::abs(a.travel_max - b.travel_max), 4.0 * da * d.norm());
    EXPECT_LT(unrealisable_witness(a), 0.0);
    EXPECT_LT(unrealisable_witness(b), 0.0);
    EXPECT_TRUE(a.clamped && b.clamped);
  }
  // sign of the witness = inside the travel, at every sampled angle
  for (int k = 1; k < 2000; ++k) {
    const double alpha = -1.5 + 3.0 * k / 2000.0;
    const WireCommand c = command_at(alpha);
    if (c.parallel) continue;
    const bool inside =
        c.trolley_unclamped >= rail.travel_min && c.trolley_unclamped <= rail.travel_max;
    ASSERT_EQ(unrealisable_witness(c) >= 0.0, inside) << alpha;
  }
  // the witness's root on the pulling side is where lambda* = lambda_max: bisect on the witness
  // and compare lambda* there
  double lo = 1e-6, hi = 1.5;  // small alpha > 0: beyond the travel; large: inside
  ASSERT_LT(command_at(lo).travel_max * command_at(hi).travel_max, 0.0);
  for (int k = 0; k < 100; ++k) {
    const double mid = 0.5 * (lo + hi);
    (command_at(mid).travel_max < 0.0) == (command_at(lo).travel_max < 0.0) ? lo = mid : hi = mid;
  }
  EXPECT_NEAR(command_at(hi).trolley_unclamped, rail.travel_max, 1e-9);
  // (numerically) parallel, |sin alpha| <= 1e-6: flagged, driven to the end T points to
  EXPECT_TRUE(command_at(1e-7).parallel);
  EXPECT_TRUE(command_at(-1e-7).parallel);
  const WireCommand par = command_at(0.0);
  EXPECT_TRUE(par.parallel);
  EXPECT_TRUE(par.unrealisable());
  EXPECT_EQ(par.trolley, rail.travel_max);
}

// --------------------------------------------------------------------------------------------
// Trolley feedforward
// --------------------------------------------------------------------------------------------

TEST(TrolleyFeedforward, TableMatchesTheInPlaneSolveAndItsDerivative) {
  const Geometry g = rig_geometry();
  const ReferenceSpec ref = test::rig_reference();
  const ParamVec p0 = test::rig_initial_estimates();
  const TrolleyFeedforward ff(g, ref, ParameterLayout::paper18, p0, 800);
  double worst_value = 0.0, worst_rate = 0.0;
  for (int k = 0; k < 400; ++k) {
    const double t = 0.0137 + k * 0.01997;
    if (t >= ref.duration - 2e-3) break;
    const Vec3 exact = TrolleyFeedforward::evaluate(g, ref, ParameterLayout::paper18, p0, t);
    const double h = 1e-4;
    const Vec3 slope = (TrolleyFeedforward::evaluate(g, ref, ParameterLayout::paper18, p0, t + h) -
                        TrolleyFeedforward::evaluate(g, ref, ParameterLayout::paper18, p0, t - h)) /
                       (2 * h);
    worst_value = std::max(worst_value, (ff.value(t) - exact).cwiseAbs().maxCoeff());
    worst_rate = std::max(worst_rate, (ff.rate(t) - slope).cwiseAbs().maxCoeff());
  }
  // Hermite with fourth-order node slopes on a 10 ms grid: far below a micrometre
  EXPECT_LT(worst_value, 1e-7);
  EXPECT_LT(worst_rate, 1e-6);
  // at t = 0 the feedforward is the controller's first trolley command
  const test::RigStart rig = test::rig_start();
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(ff.value(0.0)(i), rig.commands[i].trolley, 1e-12);
}

// The runs of a process share a table made from the same inputs (elastic.cpp): a shared table
// has the bits of the one each run would make, and any changed input makes its own.
TEST(TrolleyFeedforward, SharedTableIsTheOneTheInputsMake) {
  const Geometry g = rig_geometry();
  const ReferenceSpec ref = test::rig_reference();
  const ParamVec p0 = test::rig_initial_estimates();
  const int n = 97;  // a node count no other test uses: the first table is made here
  const TrolleyFeedforward first(g, ref, ParameterLayout::paper18, p0, n);
  const TrolleyFeedforward again(g, ref, ParameterLayout::paper18, p0, n);
  const double h = ref.duration / n;
  for (int k = 0; k <= n; ++k) {
    const double t = k == n ? ref.duration - 1e-9 : k * h + 0.3 * h;
    EXPECT_EQ(again.value(t), first.value(t)) << t;
    EXPECT_EQ(again.rate(t), first.rate(t)) << t;
  }
  // at the nodes the table holds the in-plane solve itself (to the rounding of u = t/h - k)
  for (int k = 0; k < n; ++k)
    EXPECT_LT((again.value(k * h) -
               TrolleyFeedforward::evaluate(g, ref, ParameterLayout::paper18, p0, k * h))
                  .cwiseAbs()
                  .maxCoeff(),
              1e-13)
        << k;
  // each input changed: a table of its own, not the shared one
  Geometry g2 = g;
  g2.rails[1].origin.x() += 1e-6;
  ReferenceSpec ref2 = ref;
  ref2.goal(0) += 1e-6;
  ParamVec p2 = p0;
  p2(5) *= 1.0 + 1e-6;
  const double t = 0.37 * ref.duration;
  for (const TrolleyFeedforward& other :
       {TrolleyFeedforward(g2, ref, ParameterLayout::paper18, p0, n),
        TrolleyFeedforward(g, ref2, ParameterLayout::paper18, p0, n),
        TrolleyFeedforward(g, ref, ParameterLayout::paper18, p2, n)})
    EXPECT_NE(other.value(t), first.value(t));
}

// lambda^ff depends on the reference acceleration, whose rate (the jerk 60 dq / T_f^3) drops
// to 0 at T_f: the rate jumps there from its left limit to 0, and lambda^ff is continuous.
TEST(TrolleyFeedforward, RateJumpsAtTheEndOfTheManoeuvre) {
  const Geometry g = rig_geometry();
  const ReferenceSpec ref = test::rig_reference();
  const ParamVec p0 = test::rig_initial_estimates();
  const TrolleyFeedforward ff(g, ref, ParameterLayout::paper18, p0, 800);
  const double tf = ref.duration, h = 1e-5;
  const Vec3 left =
      (TrolleyFeedforward::evaluate(g, ref, ParameterLayout::paper18, p0, tf - h) -
       TrolleyFeedforward::evaluate(g, ref, ParameterLayout::paper18, p0, tf - 2 * h)) /
      h;
  EXPECT_GT(left.cwiseAbs().maxCoeff(), 1e-3);  // a real jump, not a kink
  EXPECT_LT((ff.rate(tf - 1e-9) - left).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_EQ(ff.rate(tf), Vec3::Zero());
  EXPECT_EQ(ff.rate(tf + 1.0), Vec3::Zero());
  EXPECT_LT((ff.value(tf - 1e-9) - ff.value(tf)).norm(), 1e-8);
}

// --------------------------------------------------------------------------------------------
// Trolley modes and witnesses
// --------------------------------------------------------------------------------------------

TEST(TrolleyModes, ArrivalIsPlasticAndTheStopHoldsWhileTheServoPushes) {
  const Rail rail = rig_geometry().rails[0];
  ElasticParams p;
  // arriving at lambda_max with the command beyond: stop, projected, at rest
  TrolleyDecision d = decide_trolley_mode(rail, p, rail.travel_max - 1e-12, 0.3, 7.0, 0.0, 1e-9);
  EXPECT_EQ(d.mode, TrolleyMode::stop_max);
  EXPECT_EQ(d.lambda, rail.travel_max);
  EXPECT_EQ(d.lambda_dot, 0.0);
  // the servo pulls back (command inside the travel): it arrives and leaves at once
  d = decide_trolley_mode(rail, p, rail.travel_max, 0.3, 4.0, 0.0, 1e-9);
  EXPECT_EQ(d.mode, TrolleyMode::free);
  EXPECT_EQ(d.lambda_dot, 0.0);
  // the feedforward rate alone pushes into the stop: held; the exit witness is the push
  d = decide_trolley_mode(rail, p, rail.travel_max, 0.0, rail.travel_max, 0.2, 1e-9);
  EXPECT_EQ(d.mode, TrolleyMode::stop_max);
  const double a = servo_acceleration(p.omega_t, p.zeta, rail.travel_max, rail.travel_max, 0.2, 0);
  const auto w = trolley_witness(TrolleyMode::stop_max, rail, p, rail.travel_max, 0.0, a);
  EXPECT_DOUBLE_EQ(w[6], 2 * p.zeta * p.omega_t * 0.2);
  for (int k = 0; k < 6; ++k) EXPECT_EQ(w[k], 1.0);
  // at the minimum end likewise
  d = decide_trolley_mode(rail, p, rail.travel_min + 1e-12, -0.5, -4.0, 0.0, 1e-9);
  EXPECT_EQ(d.mode, TrolleyMode::stop_min);
  EXPECT_EQ(d.lambda, rail.travel_min);
  // limits
  p.trolley_speed_limit = 1.0;
  p.trolley_accel_limit = 3.0;
  d = decide_trolley_mode(rail, p, 1.0, 1.0 - 1e-10, 3.0, 0.0, 1e-9);
  EXPECT_EQ(d.mode, TrolleyMode::speed_max);
  EXPECT_EQ(d.lambda_dot, 1.0);
  d = decide_trolley_mode(rail, p, 1.0, 0.0, 3.0, 0.0, 1e-9);  // a = 7200 m/s^2 > 3
  EXPECT_EQ(d.mode, TrolleyMode::accel_max);
  d = decide_trolley_mode(rail, p, 1.0, 0.0, 1.0 + 1e-5, 0.0, 1e-9);  // a = 0.036 m/s^2
  EXPECT_EQ(d.mode, TrolleyMode::free);
  const auto wf = trolley_witness(TrolleyMode::free, rail, p, 1.0, 0.5, 2.0);
  EXPECT_DOUBLE_EQ(wf[0], 1.0 - rail.travel_min);
  EXPECT_DOUBLE_EQ(wf[1], rail.travel_max - 1.0);
  EXPECT_DOUBLE_EQ(wf[2], 1.5);
  EXPECT_DOUBLE_EQ(wf[3], 0.5);
  EXPECT_DOUBLE_EQ(wf[4], 5.0);
  EXPECT_DOUBLE_EQ(wf[5], 1.0);
}

TEST(FreeFall, TautTimeClosedFormSolvesTheWireLength) {
  // |d0 - (g t^2/2) z| = L at the closed-form time, for trolleys above and beside the body
  for (const Vec3& d0 : {Vec3(0.3, -0.2, -2.0), Vec3(1.5, 0.7, -0.4), Vec3(0, 0, -1)}) {
    const double len = d0.norm() * 1.01;
    const double t = free_fall_taut_time(d0, len);
    const Vec3 d = d0 - 0.5 * 9.81 * t * t * Vec3::UnitZ();
    EXPECT_NEAR(d.norm(), len, 1e-12);
    // and no earlier time: the length grows monotonically while falling below the trolley
    const Vec3 dm = d0 - 0.5 * 9.81 * (0.999 * t) * (0.999 * t) * Vec3::UnitZ();
    EXPECT_LT(dm.norm(), len);
  }
}

}  // namespace
}  // namespace wiresim
