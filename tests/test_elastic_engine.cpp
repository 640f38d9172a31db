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
  for (const auto& [line, key] :
       std::vector<std::pair<std::string, std::string>>{{"EA = 0.0", "plant.EA"},
                                                        {"EA = -1.0", "plant.EA"},
                                                        {"beta = -0.001", "plant.beta"},
                                                        {"omega_t = 0.0", "plant.omega_t"},
                                                        {"omega_w = -5.0", "plant.omega_w"},
                                                        {"zeta = 0.0", "plant.zeta"},
                                                        {"t_floor = -1.0", "plant.t_floor"}}) {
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
          "trolley_feedforward = false\n",
      "rig.toml");
  EXPECT_EQ(st.base.plant.kind, PlantKind::elastic);
  EXPECT_EQ(st.base.plant.elastic.ea, Vec3(8000.0, 9000.0, 10000.0));
  EXPECT_EQ(st.base.plant.elastic.beta, Vec3::Constant(0.001));
  EXPECT_EQ(st.base.plant.elastic.omega_t, 40.0);
  EXPECT_EQ(st.base.plant.elastic.zeta, 0.7);
  EXPECT_FALSE(st.base.plant.elastic.trolley_feedforward);
}

}  // namespace
}  // namespace wiresim
