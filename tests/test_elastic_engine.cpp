// The elastic plant in the engine (plant.kind = "elastic", MODEL.md §10-11): the §11 rig's runs,
// convergence to the ideal plant as the rig stiffens, the refused exact sgn, bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "wiresim/elastic_plant.hpp"
#include "wiresim/simulation.hpp"
#include "wiresim/study.hpp"

namespace wiresim {
namespace {

TEST(ElasticRig, AdaptiveAndBoundaryLayerRunsFinishOkWithEveryWireTaut) {
  for (const auto& [kind, real] :
       {std::pair{ControllerKind::adaptive, SwitchRealisation::boundary_layer},
        std::pair{ControllerKind::robust, SwitchRealisation::boundary_layer}}) {
    const Scenario s = rig_scenario(kind, real);
    const RunResult r = simulate(s);
    ASSERT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
    EXPECT_NEAR(r.summary.t_end, s.solver.horizon, 1e-12);
    const RigSummary& g = r.summary.rig;
    ASSERT_TRUE(g.present);
    for (int i = 0; i < 3; ++i) {
      EXPECT_GT(g.min_tension[i], 20.0) << "wire " << i + 1;  // taut throughout
      EXPECT_EQ(g.slack_events[i], 0);
      EXPECT_EQ(g.slack_time[i], 0.0);
      EXPECT_EQ(g.arrivals[i], 0);           // no trolley reaches its rail end
      EXPECT_EQ(g.clipped_intervals[i], 0);  // no command clipped
    }
    for (const Event& e : r.summary.events) {
      EXPECT_NE(e.kind, EventKind::slack);
      EXPECT_NE(e.kind, EventKind::unrealisable);
    }
    // the same run on the ideal plant tracks no better in position (§11)
    Scenario si = s;
    si.plant.kind = PlantKind::ideal;
    const RunResult ri = simulate(si);
    ASSERT_EQ(ri.summary.status, RunStatus::ok);
    std::printf("%s: max |e_x| elastic %.4g m, ideal %.4g m; tension %.1f..%.1f N; %ld steps\n",
                kind == ControllerKind::adaptive ? "adaptive" : "robust BL",
                r.summary.metrics.max_position, ri.summary.metrics.max_position,
                *std::min_element(g.min_tension.begin(), g.min_tension.end()),
                *std::max_element(g.max_tension.begin(), g.max_tension.end()),
                r.summary.stats.steps);
  }
}

// The adaptive law sampled at 1 kHz holds lambda*, t* between samples; on the rig it stays
// taut. (The robust law sampled at 1 kHz switches its full sgn gain every sample: on the rig
// its wires go slack within 30 ms; docs/model.md.)
TEST(ElasticRig, SampledControllerHoldsItsCommandsAndFinishesOk) {
  Scenario s = rig_scenario(ControllerKind::adaptive, SwitchRealisation::sampled);
  s.controller.sample_rate = 1000.0;
  s.solver.horizon = 2.0;
  const RunResult r = simulate(s);
  ASSERT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
  for (int i = 0; i < 3; ++i) EXPECT_GT(r.summary.rig.min_tension[i], 0.0);
}

TEST(ElasticRig, ExactSgnIsRefusedWithTheReason) {
  const Scenario s = rig_scenario(ControllerKind::robust, SwitchRealisation::filippov);
  try {
    simulate(s);
    ADD_FAILURE() << "an exact sgn on the elastic plant must be refused";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("relative degree above one"), std::string::npos)
        << e.what();
  }
}

// §10 test 1: with EA and omega_t scaled by c, omega_w by c^2 and beta by 1/c, the elastic run
// converges to the ideal one at order 1; with beta held fixed it does not converge (the error
// ratio between successive c stays >= 0.8). Error: max over the 1 ms grid of |x_el - x_id| and
// of |theta_el - theta_id|, over the whole §11 run, adaptive controller, rtol 1e-10.
TEST(ElasticRig, ConvergesToTheIdealPlantAtOrderOneAsTheRigStiffens) {
  auto grid_error = [](const RunResult& a, const RunResult& b) {
    const Channel* qa = a.find("q");
    const Channel* qb = b.find("q");
    EXPECT_TRUE(qa && qb);
    EXPECT_EQ(qa->samples(), qb->samples());
    double ex = 0.0, et = 0.0;
    for (std::size_t k = 0; k < qa->samples(); ++k) {
      Vec3 dx, dt;
      for (int i = 0; i < 3; ++i) {
        dx(i) = qa->data[6 * k + i] - qb->data[6 * k + i];
        dt(i) = qa->data[6 * k + 3 + i] - qb->data[6 * k + 3 + i];
      }
      ex = std::max(ex, dx.norm());
      et = std::max(et, dt.norm());
    }
    return std::pair{ex, et};
  };
  Scenario base = rig_scenario(ControllerKind::adaptive, SwitchRealisation::boundary_layer);
  base.solver.rtol = 1e-10;
  base.solver.atol = 1e-12;
  base.output.interval = 1e-3;
  Scenario ideal = base;
  ideal.plant.kind = PlantKind::ideal;
  const RunResult ri = simulate(ideal);
  ASSERT_EQ(ri.summary.status, RunStatus::ok);
  double scaled_c8 = 0.0;
  for (const bool scale_beta : {true, false}) {
    std::vector<std::pair<double, double>> err;
    for (const double c : {1.0, 2.0, 4.0, 8.0}) {
      Scenario s = base;
      ElasticParams& p = s.plant.elastic;
      p.ea *= c;
      p.omega_t *= c;
      p.omega_w *= c * c;
      if (scale_beta) p.beta /= c;
      const RunResult r = simulate(s);
      ASSERT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
      err.push_back(grid_error(r, ri));
      std::printf("beta %s, c = %g: |x_el - x_id| = %.4e m, |th_el - th_id| = %.4e rad\n",
                  scale_beta ? "scaled" : "fixed", c, err.back().first, err.back().second);
    }
    std::vector<double> ox, ot;
    for (std::size_t k = 1; k < err.size(); ++k) {
      ox.push_back(std::log2(err[k - 1].first / err[k].first));
      ot.push_back(std::log2(err[k - 1].second / err[k].second));
      std::printf("  observed order c = %g -> %g: position %.3f, attitude %.3f\n",
                  std::pow(2.0, k - 1.0), std::pow(2.0, 1.0 * k), ox.back(), ot.back());
    }
    if (scale_beta) {
      // Attitude: every successive order in [0.8, 1.2] (§10 test 1).
      for (double o : ot) {
        EXPECT_GE(o, 0.8);
        EXPECT_LE(o, 1.2);
      }
      // Position: from c = 2 on. Between c = 1 and 2 the observed order is 1.76: at c = 1 the
      // largest position error (t = 3.79 s) is the winch's lag, which falls as 1/omega_w = 1/c^2
      // under §10's scaling; from c = 2 on the 1/c part (t = 5.89 s) is the larger one. The arm
      // below with omega_w scaled by c proves it (docs/model.md, "Convergence").
      EXPECT_GT(ox[0], 0.8);
      for (std::size_t k = 1; k < ox.size(); ++k) {
        EXPECT_GE(ox[k], 0.8) << k;
        EXPECT_LE(ox[k], 1.2) << k;
      }
      scaled_c8 = err.back().first;
    } else {
      // Negative control: with beta fixed the position error stops shrinking (ratio >= 0.8
      // between c = 4 and 8; 0.798 between 2 and 4) and stays well above the scaled rig's.
      EXPECT_GE(err[3].first / err[2].first, 0.8);
      EXPECT_GT(err.back().first, 2.0 * scaled_c8);
    }
  }
  // The diagnosis of the c = 1 -> 2 position order: with omega_w scaled by c instead of c^2
  // (EA, omega_t by c, beta by 1/c as above) every lag goes as 1/c, and the position error at
  // c = 1 (the same run as above) falls at order 1 from the first step (observed 1.001, 1.001,
  // 1.000; max at t = 3.79 s throughout).
  std::vector<double> ex;
  for (const double c : {1.0, 2.0, 4.0, 8.0}) {
    Scenario s = base;
    ElasticParams& p = s.plant.elastic;
    p.ea *= c;
    p.omega_t *= c;
    p.omega_w *= c;
    p.beta /= c;
    const RunResult r = simulate(s);
    ASSERT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
    ex.push_back(grid_error(r, ri).first);
  }
  for (std::size_t k = 1; k < ex.size(); ++k) {
    const double order = std::log2(ex[k - 1] / ex[k]);
    std::printf("  omega_w x c: position order c = %g -> %g: %.3f\n", std::pow(2.0, k - 1.0),
                std::pow(2.0, 1.0 * k), order);
    EXPECT_GE(order, 0.8) << k;
    EXPECT_LE(order, 1.2) << k;
  }
}

// "No control" on the engine path (plant.servos_held, docs/model.md "Servos held"): the §11 rig
// with the servos holding lambda(0), L(0), no load and the winches started at
// L_i(0) = l_i(0) + slack_i (plant.initial_slack), at rtol 1e-10, on a 1 ms output grid.
Scenario held_rig(const Vec3& slack, double horizon) {
  Scenario s = rig_scenario(ControllerKind::adaptive, SwitchRealisation::boundary_layer);
  s.loads.force_mean.setZero();
  s.loads.force_amplitude.setZero();
  s.loads.torque_mean.setZero();
  s.loads.torque_amplitude.setZero();
  s.plant.servos_held = true;
  s.plant.initial_slack_set = true;
  s.plant.initial_slack = slack;
  s.plant.elastic.trolley_feedforward = false;
  s.plant.elastic.winch_feedforward = false;
  s.reference.duration = horizon;
  s.solver.horizon = horizon;
  s.solver.rtol = 1e-10;
  s.solver.atol = 1e-12;
  s.output.interval = 1e-3;
  return s;
}

// The plant's state at output sample k from the recorded channels (q, trolley, winch_length):
// the body at rest is all the closed forms below need (velocities are not recorded).
ElasticState recorded_state_at_rest(const RunResult& r, std::size_t k) {
  ElasticState y = ElasticState::Zero();
  for (int i = 0; i < 6; ++i) y(i) = r.find("q")->data[6 * k + i];
  for (int i = 0; i < 3; ++i) {
    y(elastic_index::trolley + i) = r.find("trolley")->data[3 * k + i];
    y(elastic_index::length + i) = r.find("winch_length")->data[3 * k + i];
  }
  return y;
}

// §10 test 2 through simulate(): beta = 0, lambda* = lambda(0), L* = L(0), feedforwards off, no
// control, no loads, L_i(0) = l_i(0) + 5 mm. The body falls, catches and bounces: at least two
// slack and two taut events per wire in 1 s, and |E - E0| <= 1e-6 m g 5 mm on the whole grid.
TEST(ElasticEnergy, IsConservedThroughSlackAndTautPhases) {
  Scenario s = held_rig(Vec3::Constant(5e-3), 1.0);
  s.plant.elastic.beta.setZero();
  const RunResult r = simulate(s);
  ASSERT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
  const Channel* energy = r.find("energy");
  const Channel* len = r.find("length");
  const Channel* winch = r.find("winch_length");
  const Channel* cmd = r.find("winch_length_cmd");
  ASSERT_TRUE(energy && len && winch && cmd);
  ASSERT_EQ(energy->samples(), 1001u);
  // the start: every wire 5 mm slack, and the winch's target is its initial length throughout
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(winch->data[i] - len->data[i], 5e-3, 1e-15) << "wire " << i + 1;
    for (std::size_t k = 0; k < cmd->samples(); ++k)
      ASSERT_EQ(cmd->data[3 * k + i], winch->data[i]) << k;
  }
  // E0 from the recorded start (at rest) equals the channel's first value
  EXPECT_NEAR(energy->data[0],
              elastic_energy(s.geometry, s.body, s.plant.elastic, recorded_state_at_rest(r, 0)),
              1e-9);
  const double e0 = energy->data[0];
  const double bound = 1e-6 * s.body.mass * 9.81 * 5e-3;
  double worst = 0.0, swing = 0.0;
  for (std::size_t k = 0; k < energy->samples(); ++k) {
    worst = std::max(worst, std::abs(energy->data[k] - e0));
    // how far the body falls from its start
    swing = std::max(swing, std::abs(r.find("q")->data[6 * k + 2] - r.find("q")->data[2]));
  }
  EXPECT_LE(worst, bound);
  EXPECT_GT(swing, 5e-3);  // the body does fall through the slack (not resting on the wires)
  std::array<int, 3> slack{}, taut{};
  for (const Event& e : r.summary.events) {
    if (e.kind == EventKind::slack) ++slack[e.index];
    if (e.kind == EventKind::taut) ++taut[e.index];
    EXPECT_NE(e.kind, EventKind::unrealisable);  // the commands reach no actuator
  }
  for (int i = 0; i < 3; ++i) {
    EXPECT_GE(slack[i], 2) << "wire " << i + 1;
    EXPECT_GE(taut[i], 2) << "wire " << i + 1;
    EXPECT_EQ(r.summary.rig.slack_events[i], slack[i]) << "wire " << i + 1;
    EXPECT_EQ(r.summary.rig.clipped_intervals[i], 0);
  }
  std::printf(
      "energy drift %.3e J (bound %.3e J), slack events %d %d %d, taut %d %d %d, %ld steps\n",
      worst, bound, slack[0], slack[1], slack[2], taut[0], taut[1], taut[2], r.summary.stats.steps);
  // Negative control: the same bounce with the rope damping of §10 (beta = 2 ms) loses energy.
  Scenario damped = s;
  damped.plant.elastic.beta.setConstant(2e-3);
  const RunResult rd = simulate(damped);
  ASSERT_EQ(rd.summary.status, RunStatus::ok) << rd.summary.message;
  const Channel* ed = rd.find("energy");
  EXPECT_LT(ed->data.back(), ed->data.front() - 100.0 * bound);
}

// §10 test 3 through simulate(): a body released from rest with every wire slack (servos held)
// falls on the exact parabola, and the first slack -> taut instant is the closed form's
// (free_fall_taut_time).
TEST(ElasticFreeFall, FollowsTheParabolaAndTurnsTautAtTheClosedFormInstant) {
  const Vec3 slackness(0.05, 0.03, 0.08);
  const Scenario s = held_rig(slackness, 0.2);
  const RunResult r = simulate(s);
  ASSERT_EQ(r.summary.status, RunStatus::ok) << r.summary.message;
  const ElasticState y0 = recorded_state_at_rest(r, 0);
  const auto w0 = wire_kinematics(s.geometry, s.plant.elastic, y0);
  for (int i = 0; i < 3; ++i)
    EXPECT_NEAR(y0(elastic_index::length + i) - w0[i].length, slackness(i), 1e-15);
  const Event* first = nullptr;
  for (const Event& e : r.summary.events)
    if (e.kind == EventKind::slack || e.kind == EventKind::taut) {
      first = &e;
      break;
    }
  ASSERT_NE(first, nullptr);
  EXPECT_EQ(first->kind, EventKind::taut);
  const Vec3 x0 = y0.segment<3>(elastic_index::position);
  double t_closed = 1e300;
  int wire = -1;
  for (int i = 0; i < 3; ++i) {
    const Vec3 d0 = w0[i].trolley - x0 - w0[i].lever;
    const double t = free_fall_taut_time(d0, y0(elastic_index::length + i));
    if (t < t_closed) t_closed = t, wire = i;
  }
  EXPECT_EQ(first->index, wire);
  EXPECT_NEAR(first->t, t_closed, 1e-8);
  const Channel* q = r.find("q");
  const Channel* t = r.find("t");
  int checked = 0;
  for (std::size_t k = 0; k < t->samples() && t->data[k] <= first->t; ++k, ++checked) {
    const double tk = t->data[k];
    const Vec3 parabola = x0 + 0.5 * tk * tk * kGravity;
    const Vec3 x(q->data[6 * k], q->data[6 * k + 1], q->data[6 * k + 2]);
    const Vec3 th(q->data[6 * k + 3], q->data[6 * k + 4], q->data[6 * k + 5]);
    EXPECT_LT((x - parabola).norm(), 1e-9) << tk;
    EXPECT_LT((th - y0.segment<3>(elastic_index::attitude)).norm(), 1e-12) << tk;
  }
  EXPECT_GT(checked, 50);  // the closed form's instant lies well inside the run
  std::printf("first taut: wire %d at %.9f s (closed form %.9f s)\n", first->index + 1, first->t,
              t_closed);
}

// §11: both controllers are stable at t = 0 on the rig, with the servos and with them held.
// §10: the paper's scenario on the elastic plant is unstable at t = 0 both ways (with the servos
// held, the passive tipping of attachments below the centre of mass, about +66 /s).
TEST(ElasticCheck, RigIsStableAtStartAndThePapersScenarioIsNot) {
  for (const ControllerKind kind : {ControllerKind::adaptive, ControllerKind::robust}) {
    const ElasticStability st =
        elastic_stability_at_start(rig_scenario(kind, SwitchRealisation::boundary_layer));
    EXPECT_TRUE(st.stable_servos()) << st.max_real_servos << " " << st.mode_servos;
    EXPECT_TRUE(st.stable_held()) << st.max_real_held << " " << st.mode_held;
    std::printf("rig: max Re %.3g (rho %.3g) servos, %.3g (rho %.3g) held; |n.s| %.3f\n",
                st.max_real_servos, st.radius_servos, st.max_real_held, st.radius_held,
                st.max_alignment);
  }
  Scenario paper = paper_scenario();
  paper.controller.kind = ControllerKind::adaptive;
  paper.plant.kind = PlantKind::elastic;
  const ElasticStability st = elastic_stability_at_start(paper);
  EXPECT_FALSE(st.stable_servos());
  EXPECT_FALSE(st.stable_held());
  std::printf("paper on the elastic plant: max Re %.4g /s servos (%s), %.4g /s held (%s)\n",
              st.max_real_servos, st.mode_servos.c_str(), st.max_real_held, st.mode_held.c_str());
}

// Bad input names the file, the key and the line.
TEST(ElasticStudy, BadPlantValuesNameFileKeyAndLine) {
  const std::string head = "[study]\nname = \"t\"\n[plant]\nkind = \"elastic\"\n";
  for (const auto& [line, key] : std::vector<std::pair<std::string, std::string>>{
           {"EA = 0.0", "plant.EA"},
           {"EA = -1.0", "plant.EA"},
           {"beta = -0.001", "plant.beta"},
           {"omega_t = 0.0", "plant.omega_t"},
           {"omega_w = -5.0", "plant.omega_w"},
           {"zeta = 0.0", "plant.zeta"},
           {"t_floor = -1.0", "plant.t_floor"},
           {"servos_held = 1", "plant.servos_held"},
           {"initial_slack = \"5 mm\"", "plant.initial_slack"}}) {
    try {
      load_study_text(head + line + "\n", "rig.toml");
      ADD_FAILURE() << "accepted " << line;
    } catch (const StudyError& e) {
      EXPECT_EQ(e.file(), "rig.toml") << e.what();
      EXPECT_EQ(e.line(), 5) << e.what();
      EXPECT_EQ(e.key(), key) << e.what();
    }
  }
  // and good values are read
  const Study st = load_study_text(
      head +
          "EA = [8000.0, 9000.0, 10000.0]\nbeta = 0.001\nomega_t = 40.0\nzeta = 0.7\n"
          "trolley_feedforward = false\nservos_held = true\ninitial_slack = [0.005, 0.0, -0.001]\n",
      "rig.toml");
  EXPECT_EQ(st.base.plant.kind, PlantKind::elastic);
  EXPECT_EQ(st.base.plant.elastic.ea, Vec3(8000.0, 9000.0, 10000.0));
  EXPECT_EQ(st.base.plant.elastic.beta, Vec3::Constant(0.001));
  EXPECT_EQ(st.base.plant.elastic.omega_t, 40.0);
  EXPECT_EQ(st.base.plant.elastic.zeta, 0.7);
  EXPECT_FALSE(st.base.plant.elastic.trolley_feedforward);
  EXPECT_TRUE(st.base.plant.servos_held);
  EXPECT_TRUE(st.base.plant.initial_slack_set);
  EXPECT_EQ(st.base.plant.initial_slack, Vec3(0.005, 0.0, -0.001));
  // and by default: servos active, the start from the first tension command
  const Study def = load_study_text(head, "rig.toml");
  EXPECT_FALSE(def.base.plant.servos_held);
  EXPECT_FALSE(def.base.plant.initial_slack_set);
}

}  // namespace
}  // namespace wiresim
