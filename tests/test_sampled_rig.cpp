// The sampled controller on the rig (issue 9; docs/model.md, "The sampled controller on the
// rig"): a computation delay of one sample and seeded measurement noise on pose and twist, both
// keys, off by default, on either plant, refused for a continuous controller.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "wiresim/closed_loop.hpp"
#include "wiresim/elastic_plant.hpp"
#include "wiresim/fields.hpp"
#include "wiresim/simulation.hpp"
#include "wiresim/study.hpp"

namespace wiresim {
namespace {

// A sequence of states to sample at: the loop's initial state (plant from the first commands)
// moved by a different pose and twist offset at every k, so that successive commands differ.
template <class Plant>
std::vector<std::vector<double>> sample_states(const ClosedLoop<Plant>& loop, int n) {
  auto c = loop.make_context();
  std::vector<double> y0(loop.state_size());
  loop.initial_state(c, y0.data());
  std::vector<std::vector<double>> ys;
  for (int k = 0; k < n; ++k) {
    std::vector<double> y = y0;
    for (int i = 0; i < 6; ++i) {
      y[loop.layout().pose.offset + i] += 1e-3 * std::sin(1.0 + k + 0.7 * i);
      y[loop.layout().twist.offset + i] += 1e-2 * std::cos(2.0 + 1.3 * k + i);
    }
    ys.push_back(std::move(y));
  }
  return ys;
}

// With computation_delay = "one_sample" the plant holds, during [t_k, t_{k+1}), exactly the
// command (u, the plant's held inputs, sgn(s)) that the undelayed controller computed at t_{k-1}
// from the same measurements, and u_0 during [t_0, t_1); the estimates are not delayed.
template <class Plant>
void check_delay_on(ControllerKind kind) {
  Scenario plain = rig_scenario(kind, SwitchRealisation::sampled);
  plain.plant.kind = Plant::kName == std::string("elastic") ? PlantKind::elastic : PlantKind::ideal;
  Scenario delayed = plain;
  delayed.controller.computation_delay = ComputationDelay::one_sample;
  const ClosedLoop<Plant> a(plain), b(delayed);
  ASSERT_FALSE(a.delayed());
  ASSERT_TRUE(b.delayed());
  auto ca = a.make_context();
  auto cb = b.make_context();
  const int n = 12;
  const auto ys = sample_states(a, n);
  const double dt = 1.0 / plain.controller.sample_rate;
  Vec9 prev_u = Vec9::Zero();
  Vec6 prev_sigma = Vec6::Zero();
  typename Plant::Input prev_input{};
  int distinct = 0;
  for (int k = 0; k < n; ++k) {
    const double t = k * dt;
    a.sample(ca, t, ys[k].data(), dt);
    b.sample(cb, t, ys[k].data(), dt);
    const Vec9& want_u = k == 0 ? ca.held_u : prev_u;
    EXPECT_EQ(cb.held_u, want_u) << "k = " << k;
    EXPECT_EQ(cb.modes.sigma, k == 0 ? ca.modes.sigma : prev_sigma) << "k = " << k;
    if constexpr (std::is_same_v<Plant, ElasticPlant>) {
      const auto& want = k == 0 ? ca.held_input : prev_input;
      EXPECT_EQ(cb.held_input.command, want.command) << "k = " << k;
      for (int i = 0; i < 3; ++i) {
        EXPECT_EQ(cb.held_input.wires[i].trolley, want.wires[i].trolley);
        EXPECT_EQ(cb.held_input.wires[i].tension, want.wires[i].tension);
      }
    }
    EXPECT_EQ(cb.p_hat, ca.p_hat) << "k = " << k;  // the estimator runs undelayed
    if (k > 0 && ca.held_u != prev_u) ++distinct;
    prev_u = ca.held_u;
    prev_sigma = ca.modes.sigma;
    prev_input = ca.held_input;
  }
  EXPECT_EQ(distinct, n - 1);  // every sample commanded something new: the check can fail
}

TEST(SampledDelay, TheHeldCommandIsTheOneComputedOneSampleBefore) {
  check_delay_on<ElasticPlant>(ControllerKind::robust);
  check_delay_on<ElasticPlant>(ControllerKind::adaptive);
  check_delay_on<IdealPlant>(ControllerKind::robust);
  check_delay_on<IdealPlant>(ControllerKind::adaptive);
}

// A run with the delay: the elastic plant starts at the same first commands (u_{-1} = u_0), so
// the delayed run and the undelayed one agree exactly at t = 0 and up to the first sample
// (both hold u_0 during [t_0, t_1)), then differ. The recorded u at t_k is the held command.
TEST(SampledDelay, RunsStartFromTheSameCommandsAndThenDiffer) {
  for (const PlantKind plant : {PlantKind::elastic, PlantKind::ideal}) {
    Scenario s = rig_scenario(ControllerKind::adaptive, SwitchRealisation::sampled);
    s.plant.kind = plant;
    s.controller.sample_rate = 1000.0;
    s.solver.horizon = 0.05;
    s.output.interval = 1e-3;
    Scenario d = s;
    d.controller.computation_delay = ComputationDelay::one_sample;
    const RunResult r0 = simulate(s), r1 = simulate(d);
    ASSERT_EQ(r0.summary.status, RunStatus::ok) << r0.summary.message;
    ASSERT_EQ(r1.summary.status, RunStatus::ok) << r1.summary.message;
    const Channel* u0 = r0.find("u");
    const Channel* u1 = r1.find("u");
    const Channel* q0 = r0.find("q");
    const Channel* q1 = r1.find("q");
    ASSERT_TRUE(u0 && u1 && q0 && q1);
    ASSERT_EQ(u0->samples(), 51u);
    for (int i = 0; i < 9; ++i) EXPECT_EQ(u1->data[i], u0->data[i]) << "t = 0, entry " << i;
    for (int i = 0; i < 6; ++i) EXPECT_EQ(q1->data[6 + i], q0->data[6 + i]) << "t = 1 ms";
    // at t = 1 ms the delayed run still holds u_0
    for (int i = 0; i < 9; ++i) EXPECT_EQ(u1->data[9 + i], u0->data[i]) << "t = 1 ms, " << i;
    double du = 0.0;
    for (std::size_t k = 2; k < u0->samples(); ++k)
      for (int i = 0; i < 9; ++i)
        du = std::max(du, std::abs(u1->data[9 * k + i] - u0->data[9 * k + i]));
    EXPECT_GT(du, 1e-6);
  }
}

// The delay on the rig's sampled run (adaptive law; the robust one loses the body at 1 kHz
// without any delay, docs/verdict.md). At 1 kHz one sample (1 ms) of delay costs attitude
// tracking; at 100 Hz the undelayed run is ok and one sample (10 ms) of delay loses the body.
TEST(SampledDelay, MakesTheRigsSampledRunWorseAndAt100HzLosesTheBody) {
  Scenario s = rig_scenario(ControllerKind::adaptive, SwitchRealisation::sampled);
  s.controller.sample_rate = 1000.0;
  Scenario d = s;
  d.controller.computation_delay = ComputationDelay::one_sample;
  const RunResult r0 = simulate(s), r1 = simulate(d);
  ASSERT_EQ(r0.summary.status, RunStatus::ok) << r0.summary.message;
  ASSERT_EQ(r1.summary.status, RunStatus::ok) << r1.summary.message;
  const TrackingMetrics& m0 = r0.summary.metrics;
  const TrackingMetrics& m1 = r1.summary.metrics;
  std::printf(
      "rig, adaptive sampled at 1 kHz: rms |e_x| %.6e -> %.6e m, rms |e_th| %.6e -> %.6e rad, "
      "max |e_th| %.6e -> %.6e rad (no delay -> one sample)\n",
      m0.rms_position, m1.rms_position, m0.rms_attitude, m1.rms_attitude, m0.max_attitude,
      m1.max_attitude);
  EXPECT_GT(m1.rms_attitude, 1.01 * m0.rms_attitude);
  EXPECT_GT(m1.max_attitude, 1.01 * m0.max_attitude);

  s.controller.sample_rate = d.controller.sample_rate = 100.0;
  const RunResult r2 = simulate(s), r3 = simulate(d);
  ASSERT_EQ(r2.summary.status, RunStatus::ok) << r2.summary.message;
  EXPECT_NE(r3.summary.status, RunStatus::ok);
  EXPECT_LT(r3.summary.t_end, 5.0);
  std::printf(
      "rig, adaptive sampled at 100 Hz: no delay ok (rms |e_th| %.6e rad); one sample: "
      "%s at t = %.4f s (%s)\n",
      r2.summary.metrics.rms_attitude, to_string(r3.summary.status), r3.summary.t_end,
      r3.summary.message.c_str());
}

// --- measurement noise ------------------------------------------------------------------------

Scenario noisy_rig() {
  Scenario s = rig_scenario(ControllerKind::adaptive, SwitchRealisation::sampled);
  s.controller.noise_pose << 1e-3, 2e-3, 3e-3, 1e-3, 2e-3, 5e-3;
  s.controller.noise_twist << 1e-2, 2e-2, 0.0, 3e-2, 1e-2, 2e-2;  // v_z exact
  s.controller.noise_seed = 42;
  return s;
}

// The noise the controller reads: zero-mean normal with the keys' standard deviations,
// uncorrelated between components, zero where the key is 0, and a pure function of
// (seed, stream, k, component) (order of the calls does not matter).
TEST(MeasurementNoise, EmpiricalStandardDeviationsMatchTheKeys) {
  const Scenario s = noisy_rig();
  const ClosedLoop<ElasticPlant> loop(s);
  ASSERT_TRUE(loop.noisy());
  auto c = loop.make_context();
  std::vector<double> y(loop.state_size());
  loop.initial_state(c, y.data());
  const int n = 40000;
  Eigen::Matrix<double, 12, 1> sd;
  sd << s.controller.noise_pose, s.controller.noise_twist;
  Eigen::Matrix<double, 12, 1> sum = Eigen::Matrix<double, 12, 1>::Zero(), sum2 = sum;
  Eigen::Matrix<double, 12, 12> cross = Eigen::Matrix<double, 12, 12>::Zero();
  for (int k = 0; k < n; ++k) {
    Vec6 q, nu;
    loop.measure(k, y.data(), q, nu);
    Eigen::Matrix<double, 12, 1> z;
    for (int i = 0; i < 6; ++i) {
      z(i) = q(i) - y[loop.layout().pose.offset + i];
      z(6 + i) = nu(i) - y[loop.layout().twist.offset + i];
    }
    sum += z;
    sum2 += z.cwiseProduct(z);
    cross += z * z.transpose();
  }
  for (int c2 = 0; c2 < 12; ++c2) {
    if (sd(c2) == 0.0) {
      EXPECT_EQ(sum2(c2), 0.0) << "component " << c2 << " has no noise";
      continue;
    }
    const double mean = sum(c2) / n;
    const double var = sum2(c2) / n - mean * mean;
    const double ratio = std::sqrt(var) / sd(c2);
    // 4 standard errors: the mean's sd/sqrt(n), the sd's ratio 1/sqrt(2n)
    EXPECT_LT(std::abs(mean), 4.0 * sd(c2) / std::sqrt(n)) << "component " << c2;
    EXPECT_NEAR(ratio, 1.0, 4.0 / std::sqrt(2.0 * n)) << "component " << c2;
    std::printf("component %2d: sd %.4g, empirical %.6g (ratio %.5f), mean/sd %+.5f\n", c2, sd(c2),
                std::sqrt(var), ratio, mean / sd(c2));
    for (int j = 0; j < c2; ++j) {
      if (sd(j) == 0.0) continue;
      const double r = cross(c2, j) / n / (sd(c2) * sd(j));
      EXPECT_LT(std::abs(r), 4.0 / std::sqrt(n)) << "components " << c2 << ", " << j;
    }
  }
  // a pure function of k: the same value whenever and in whatever order it is asked for
  Vec6 qa, na, qb, nb;
  loop.measure(7, y.data(), qa, na);
  loop.measure(123456, y.data(), qb, nb);
  loop.measure(7, y.data(), qb, nb);
  EXPECT_EQ(qa, qb);
  EXPECT_EQ(na, nb);
}

// The same seed reproduces a run exactly; another seed, or another stream (Monte Carlo sample),
// gives another run. Noise changes only what the controller measures: the run's tracking error
// is measured on the true pose.
TEST(MeasurementNoise, SameSeedReproducesTheRunAndAnotherSeedDiffers) {
  Scenario s = noisy_rig();
  s.solver.horizon = 1.0;
  const RunResult a = simulate(s), b = simulate(s);
  ASSERT_EQ(a.summary.status, RunStatus::ok) << a.summary.message;
  EXPECT_EQ(a.summary.metrics.rms_position, b.summary.metrics.rms_position);
  EXPECT_EQ(a.summary.metrics.rms_attitude, b.summary.metrics.rms_attitude);
  const Channel* qa = a.find("q");
  const Channel* qb = b.find("q");
  ASSERT_TRUE(qa && qb);
  EXPECT_EQ(qa->data, qb->data);
  Scenario other_seed = s;
  other_seed.controller.noise_seed = 43;
  Scenario other_stream = s;
  other_stream.controller.noise_stream = 1;
  Scenario quiet = s;
  quiet.controller.noise_pose.setZero();
  quiet.controller.noise_twist.setZero();
  const RunResult c = simulate(other_seed), d = simulate(other_stream), e = simulate(quiet);
  EXPECT_NE(c.summary.metrics.rms_position, a.summary.metrics.rms_position);
  EXPECT_NE(d.summary.metrics.rms_position, a.summary.metrics.rms_position);
  EXPECT_NE(c.summary.metrics.rms_position, d.summary.metrics.rms_position);
  EXPECT_NE(e.summary.metrics.rms_position, a.summary.metrics.rms_position);
  // at t = 0 the plant is the same (the commands differ, the state does not)
  const Channel* qe = e.find("q");
  for (int i = 0; i < 6; ++i) EXPECT_EQ(qa->data[i], qe->data[i]);
  std::printf("noise seed 42 / 43 / stream 1 / none: rms |e_x| %.6e / %.6e / %.6e / %.6e m\n",
              a.summary.metrics.rms_position, c.summary.metrics.rms_position,
              d.summary.metrics.rms_position, e.summary.metrics.rms_position);
}

// What the noise does to the rig's sampled run over the whole horizon (reported; the attitude
// noise reaches the body through K_D and the wire distribution at the measured pose).
TEST(MeasurementNoise, DegradesTheRigsSampledTracking) {
  Scenario quiet = rig_scenario(ControllerKind::adaptive, SwitchRealisation::sampled);
  Scenario noisy = quiet;
  noisy.controller.noise_pose << 1e-3, 1e-3, 1e-3, 2e-3, 2e-3, 2e-3;
  noisy.controller.noise_twist << 1e-2, 1e-2, 1e-2, 2e-2, 2e-2, 2e-2;
  noisy.controller.noise_seed = 1;
  const RunResult r0 = simulate(quiet), r1 = simulate(noisy);
  ASSERT_EQ(r0.summary.status, RunStatus::ok) << r0.summary.message;
  ASSERT_EQ(r1.summary.status, RunStatus::ok) << r1.summary.message;
  std::printf(
      "rig adaptive sampled 1 kHz, noise 1 mm, 2 mrad, 1 cm/s, 20 mrad/s: rms |e_x| "
      "%.6e -> %.6e m, rms |e_th| %.6e -> %.6e rad; min tension %.2f -> %.2f N\n",
      r0.summary.metrics.rms_position, r1.summary.metrics.rms_position,
      r0.summary.metrics.rms_attitude, r1.summary.metrics.rms_attitude,
      *std::min_element(r0.summary.rig.min_tension.begin(), r0.summary.rig.min_tension.end()),
      *std::min_element(r1.summary.rig.min_tension.begin(), r1.summary.rig.min_tension.end()));
  EXPECT_GT(r1.summary.metrics.rms_attitude, r0.summary.metrics.rms_attitude);
}

// `wiresim check` linearises a sampled controller as its continuous law, which has no samples:
// the delay and the noise are ignored there (not refused), so the verdict is the undelayed one.
TEST(SampledDelay, CheckLinearisesTheContinuousLawIgnoringDelayAndNoise) {
  Scenario s = rig_scenario(ControllerKind::adaptive, SwitchRealisation::sampled);
  Scenario d = s;
  d.controller.computation_delay = ComputationDelay::one_sample;
  d.controller.noise_pose.setConstant(1e-3);
  d.controller.noise_twist.setConstant(1e-2);
  const ElasticStability a = elastic_stability_at_start(s);
  ElasticStability b;
  ASSERT_NO_THROW(b = elastic_stability_at_start(d));
  EXPECT_EQ(b.max_real_servos, a.max_real_servos);
  EXPECT_EQ(b.max_real_held, a.max_real_held);
  EXPECT_TRUE(b.stable_servos());
}

// --- the keys ---------------------------------------------------------------------------------

const char* kHead =
    "[study]\nname = \"t\"\n"  // lines 1-2
    "[controller]\n";          // line 3

TEST(SampledRigKeys, AreReadForTheSampledControllerAndListedByKeys) {
  const Study st = load_study_text(std::string(kHead) +
                                       "sgn = \"sampled\"\n"
                                       "computation_delay = \"one_sample\"\n"
                                       "noise_pose = { position = 0.001, attitude = 0.002 }\n"
                                       "noise_twist = [0.01, 0.01, 0.01, 0.03, 0.03, 0.04]\n"
                                       "noise_seed = 7\n",
                                   "s.toml");
  const ControllerSpec& c = st.base.controller;
  EXPECT_EQ(c.computation_delay, ComputationDelay::one_sample);
  EXPECT_EQ(c.noise_pose, (Vec6() << 1e-3, 1e-3, 1e-3, 2e-3, 2e-3, 2e-3).finished());
  EXPECT_EQ(c.noise_twist, (Vec6() << 0.01, 0.01, 0.01, 0.03, 0.03, 0.04).finished());
  EXPECT_EQ(c.noise_seed, 7);
  EXPECT_EQ(c.noise_stream, 0);
  // the defaults: off
  const Scenario d = paper_scenario();
  EXPECT_EQ(d.controller.computation_delay, ComputationDelay::none);
  EXPECT_EQ(d.controller.noise_pose, Vec6::Zero());
  EXPECT_EQ(d.controller.noise_twist, Vec6::Zero());
  // `wiresim keys` lists them from the field table
  for (const auto& [key, def] : std::vector<std::pair<std::string, std::string>>{
           {"controller.computation_delay", "\"none\""},
           {"controller.noise_pose", "0.0"},
           {"controller.noise_pose.position", ""},
           {"controller.noise_twist", "0.0"},
           {"controller.noise_twist.attitude", ""},
           {"controller.noise_seed", "0"}}) {
    const FieldInfo f = study_field(key);
    EXPECT_EQ(f.key, key);
    if (!def.empty()) {
      EXPECT_EQ(f.default_value, def) << key;
    }
  }
  EXPECT_EQ(study_field("controller.computation_delay").range, "one of: none, one_sample");
  EXPECT_EQ(study_field("controller.noise_pose").unit, "m, rad");
}

TEST(SampledRigKeys, AreRefusedForAContinuousControllerWithFileKeyAndLine) {
  for (const auto& [line, key] : std::vector<std::pair<std::string, std::string>>{
           {"computation_delay = \"one_sample\"", "controller.computation_delay"},
           {"noise_pose = 0.001", "controller.noise_pose"},
           {"noise_twist = { attitude = 0.01 }", "controller.noise_twist"},
           {"noise_seed = 3", "controller.noise_seed"}}) {
    for (const std::string sgn : {"filippov", "boundary_layer"}) {
      try {
        load_study_text(std::string(kHead) + "sgn = \"" + sgn + "\"\n" + line + "\n", "s.toml");
        ADD_FAILURE() << "accepted " << line << " with sgn = " << sgn;
      } catch (const StudyError& e) {
        EXPECT_EQ(e.file(), "s.toml") << e.what();
        EXPECT_EQ(e.line(), 5) << e.what();
        EXPECT_EQ(e.key(), key) << e.what();
        EXPECT_NE(std::string(e.what()).find("sgn = \"sampled\""), std::string::npos) << e.what();
      }
    }
  }
  // bad values
  for (const auto& [line, key] : std::vector<std::pair<std::string, std::string>>{
           {"computation_delay = \"two_samples\"", "controller.computation_delay"},
           {"noise_pose = -0.001", "controller.noise_pose"},
           {"noise_twist = { position = -1.0 }", "controller.noise_twist.position"},
           {"noise_seed = -1", "controller.noise_seed"}}) {
    try {
      load_study_text(std::string(kHead) + "sgn = \"sampled\"\n" + line + "\n", "s.toml");
      ADD_FAILURE() << "accepted " << line;
    } catch (const StudyError& e) {
      EXPECT_EQ(e.line(), 5) << e.what();
      EXPECT_EQ(e.key(), key) << e.what();
    }
  }
  // a scenario built in code gets the same refusal from the loop
  Scenario s = rig_scenario(ControllerKind::adaptive, SwitchRealisation::boundary_layer);
  s.controller.computation_delay = ComputationDelay::one_sample;
  EXPECT_THROW(simulate(s), std::invalid_argument);
}

// Monte Carlo: sample j's runs read noise stream j (the same noise at every sweep point).
TEST(SampledRigKeys, MonteCarloSamplesGetTheirOwnNoiseStream) {
  const Study st = load_study_text(std::string(kHead) +
                                       "sgn = \"sampled\"\nnoise_pose = 0.001\n"
                                       "[monte_carlo]\nsamples = 3\nseed = 5\n"
                                       "[[sample]]\nkey = \"body.mass\"\n"
                                       "distribution = \"uniform\"\nlow = 9.0\nhigh = 11.0\n"
                                       "[[sweep]]\nkey = \"controller.kind\"\n"
                                       "values = [\"adaptive\", \"robust\"]\n",
                                   "mc.toml");
  ASSERT_EQ(st.runs.size(), 6u);
  for (const RunSpec& r : st.runs) EXPECT_EQ(r.scenario.controller.noise_stream, r.sample);
}

}  // namespace
}  // namespace wiresim
