// The elastic plant integrated on its own (tests/elastic_driver.hpp: CVODE BDF, Newton, the
// exact Jacobian, located mode events), for what needs inputs as a function of time that the
// engine's controller cannot be told to give: a winch step (slack with positive stretch), a
// ramped trolley command past the rail end (MODEL.md §10 test 4), a step into the speed limit.
// §10 tests 2 (energy) and 3 (free fall) run through the engine (test_elastic_engine.cpp, with
// plant.servos_held).
#include <gtest/gtest.h>

#include <cmath>

#include "elastic_driver.hpp"
#include "elastic_rig.hpp"

namespace wiresim {
namespace {

namespace ix = elastic_index;

// A wire that goes slack with e > 0 (the winch pays out faster than the rope can follow:
// f = (EA/L)(e + beta (l_dot - L_dot)) falls through 0 with e > 0) and turns taut again through
// f = 0 with e still positive: both events are located (f = 0 there, e > 0).
TEST(ElasticEvents, SlackWithPositiveStretchAndTautAgainThroughTheForce) {
  ElasticParams p;
  p.beta.setConstant(0.08);
  p.trolley_feedforward = false;
  test::RigStart rig = test::rig_start(p);
  test::PlantDriver d;
  d.geometry = rig.geometry;
  d.params = p;
  d.body.mass = 8.0;  // the controller's estimate: the start is then an exact equilibrium
  Wrench load;
  load.force = Vec3(33.45, 37.16, 450.0);
  load.torque = Vec3(5.0, 5.0, 0.0);
  ElasticInputs in;
  in.load = load;
  in.command.head<3>() = rig.y0.segment<3>(ix::trolley);
  in.winch_held = true;
  in.held_length = rig.y0.segment<3>(ix::length);
  // at rest in equilibrium
  const ElasticState f0 = elastic_rhs(d.geometry, d.body, p, ElasticModes{}, in, rig.y0);
  ASSERT_LT(f0.segment<6>(ix::velocity).norm(), 1e-9);
  in.held_length(0) += 0.04;  // the winch of wire 1 pays out 40 mm at once
  d.inputs = [in](double) { return in; };
  d.atol.setConstant(1e-12);
  const test::PlantRun run = d.run(rig.y0, 0.3, 1e-3);
  const test::PlantEvent* slack = nullptr;
  const test::PlantEvent* taut = nullptr;
  for (const auto& ev : run.events) {
    if (ev.index != 0) continue;
    if (!slack && ev.kind == test::PlantEvent::slack) slack = &ev;
    if (slack && !taut && ev.kind == test::PlantEvent::taut) taut = &ev;
  }
  ASSERT_NE(slack, nullptr);
  ASSERT_NE(taut, nullptr);
  for (const test::PlantEvent* ev : {slack, taut}) {
    const auto w = wire_witnesses(d.geometry, p, ev->y);
    EXPECT_GT(w[0].stretch, 1e-3) << ev->t;          // e > 0: not through e = 0
    EXPECT_LT(std::abs(w[0].force), 1e-9) << ev->t;  // located on f = 0 (metres)
  }
  EXPECT_GT(taut->t, slack->t);
  std::printf("slack at %.6f s, taut at %.6f s, stretch %.4f / %.4f m\n", slack->t, taut->t,
              wire_witnesses(d.geometry, p, slack->y)[0].stretch,
              wire_witnesses(d.geometry, p, taut->y)[0].stretch);
}

// Step response of the trolley servo from rest, lambda(0) = lambda* - A:
// lambda(t) = lambda* - A e^{-zeta w t} (cos w_d t + zeta / sqrt(1 - zeta^2) sin w_d t),
// lambda_dot(t) = A w / sqrt(1 - zeta^2) e^{-zeta w t} sin w_d t.
struct StepResponse {
  double omega, zeta, amplitude;
  double offset(double t) const {  // lambda* - lambda(t)
    const double r = std::sqrt(1 - zeta * zeta), wd = omega * r;
    return amplitude * std::exp(-zeta * omega * t) *
           (std::cos(wd * t) + zeta / r * std::sin(wd * t));
  }
  double speed(double t) const {
    const double r = std::sqrt(1 - zeta * zeta), wd = omega * r;
    return amplitude * omega / r * std::exp(-zeta * omega * t) * std::sin(wd * t);
  }
};

template <class F>
double bisect(F f, double lo, double hi) {
  const bool slo = f(lo) < 0;
  for (int k = 0; k < 200; ++k) {
    const double mid = 0.5 * (lo + hi);
    ((f(mid) < 0) == slo ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

ElasticInputs equilibrium_inputs(const test::RigStart& rig) {
  ElasticInputs in;
  in.load.force = Vec3(33.45, 37.16, 450.0);
  in.load.torque = Vec3(5.0, 5.0, 0.0);
  in.command.head<3>() = rig.y0.segment<3>(ix::trolley);
  in.winch_held = true;
  in.held_length = rig.y0.segment<3>(ix::length);
  return in;
}

// §10 test 4: a trolley driven past its rail end arrives exactly where its servo's step response
// reaches lambda_max, stays at the stop while the servo pushes into it, and leaves exactly where
// the (ramped) command comes back to lambda_max; lambda never leaves its travel.
TEST(ElasticRailEnds, ArrivalAndDepartureAreLocatedAndLambdaStaysOnTheRail) {
  ElasticParams p;
  p.trolley_feedforward = false;
  test::RigStart rig = test::rig_start(p);
  const int i = 0;
  const Rail& rail = rig.geometry.rails[i];
  const double gap = 0.5, beyond = 0.2, t1 = 0.1, ramp = 2.0;
  ElasticState y0 = rig.y0;
  y0(ix::trolley + i) = rail.travel_max - gap;
  const ElasticInputs base = equilibrium_inputs(rig);
  test::PlantDriver d;
  d.geometry = rig.geometry;
  d.params = p;
  d.body.mass = 8.0;
  d.inputs = [&](double t) {
    ElasticInputs in = base;
    in.command(i) = rail.travel_max + beyond - (t > t1 ? ramp * (t - t1) : 0.0);
    return in;
  };
  d.atol.setConstant(1e-12);
  const test::PlantRun run = d.run(y0, 0.3, 1e-3);
  const StepResponse sr{p.omega_t, p.zeta, gap + beyond};
  const double t_arrive = bisect([&](double t) { return sr.offset(t) - beyond; }, 0.0, 0.05);
  const double t_leave = t1 + beyond / ramp;
  int arrivals = 0, departures = 0;
  for (const auto& ev : run.events) {
    if (ev.index != i) continue;
    if (ev.kind == test::PlantEvent::stop_arrive) {
      ++arrivals;
      EXPECT_NEAR(ev.t, t_arrive, 1e-8);
      EXPECT_EQ(ev.y(ix::trolley + i), rail.travel_max);
      EXPECT_EQ(ev.y(ix::trolley_rate + i), 0.0);
    }
    if (ev.kind == test::PlantEvent::stop_leave) {
      ++departures;
      EXPECT_NEAR(ev.t, t_leave, 1e-8);
    }
  }
  EXPECT_EQ(arrivals, 1);
  EXPECT_EQ(departures, 1);
  for (std::size_t k = 0; k < run.t.size(); ++k) {
    ASSERT_LE(run.y[k](ix::trolley + i), rail.travel_max) << run.t[k];
    ASSERT_GE(run.y[k](ix::trolley + i), rail.travel_min) << run.t[k];
    if (run.t[k] > t_arrive + 1e-6 && run.t[k] < t_leave - 1e-6) {
      EXPECT_EQ(run.y[k](ix::trolley + i), rail.travel_max);
    }
  }
}

// The speed limit engages exactly where the free step response reaches v_max, and holds the
// trolley at v_max (never above) until the servo asks for less.
TEST(ElasticLimits, SpeedLimitEngagesWhereTheStepResponseReachesIt) {
  ElasticParams p;
  p.trolley_feedforward = false;
  p.trolley_speed_limit = 1.0;
  test::RigStart rig = test::rig_start(p);
  const int i = 1;
  const double step = 0.5;
  ElasticState y0 = rig.y0;
  const ElasticInputs base = equilibrium_inputs(rig);
  test::PlantDriver d;
  d.geometry = rig.geometry;
  d.params = p;
  d.body.mass = 8.0;
  d.inputs = [&](double) {
    ElasticInputs in = base;
    in.command(i) = y0(ix::trolley + i) + step;
    return in;
  };
  d.atol.setConstant(1e-12);
  const test::PlantRun run = d.run(y0, 0.6, 1e-3);
  const StepResponse sr{p.omega_t, p.zeta, step};
  const double t_enter = bisect([&](double t) { return sr.speed(t) - 1.0; }, 0.0, 0.01);
  int enters = 0, leaves = 0;
  double t_in = 0.0, t_out = 0.0;
  for (const auto& ev : run.events) {
    if (ev.index != i) continue;
    if (ev.kind == test::PlantEvent::limit_enter) ++enters, t_in = ev.t;
    if (ev.kind == test::PlantEvent::limit_leave) ++leaves, t_out = ev.t;
  }
  EXPECT_EQ(enters, 1);
  EXPECT_EQ(leaves, 1);
  EXPECT_NEAR(t_in, t_enter, 1e-8);
  // leaves where w_t^2 (lambda* - lambda) = 2 zeta w_t v_max, i.e. the remaining distance
  // 2 zeta v_max / w_t; the distance covered at v_max is the rest of the step
  double max_speed = 0.0;
  for (std::size_t k = 0; k < run.t.size(); ++k) {
    max_speed = std::max(max_speed, run.y[k](ix::trolley_rate + i));
    if (run.t[k] > t_in + 1e-6 && run.t[k] < t_out - 1e-6) {
      EXPECT_EQ(run.y[k](ix::trolley_rate + i), 1.0);
    }
  }
  EXPECT_LE(max_speed, 1.0 + 1e-12);
  const double lam_enter = y0(ix::trolley + i) + step - sr.offset(t_enter);
  const double remaining = 2 * p.zeta * 1.0 / p.omega_t;
  EXPECT_NEAR(t_out, t_in + (y0(ix::trolley + i) + step - remaining - lam_enter) / 1.0, 1e-8);
}

}  // namespace
}  // namespace wiresim
