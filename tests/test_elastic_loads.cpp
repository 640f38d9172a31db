// Loads for the rig (MODEL.md §11): the harmonic load with the paper's load as its special case,
// and gait loads with a body-weight-support fraction, an amplitude and a small foot lever.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "wiresim/loads.hpp"

namespace wiresim {
namespace {

TEST(HarmonicLoad, PaperParametersReproduceThePaperLoadExactly) {
  LoadSpec paper;
  paper.model = LoadModel::paper;
  LoadSpec harmonic;  // the defaults are the paper's f0, f1, tau0, tau1, omega = pi
  harmonic.model = LoadModel::harmonic;
  const Load a(paper, WalkingFrame{}), b(harmonic, WalkingFrame{});
  for (int k = 0; k <= 10000; ++k) {
    const double t = k * 1.234e-3;
    const Wrench wa = a.at(t), wb = b.at(t);
    for (int i = 0; i < 3; ++i) {
      ASSERT_EQ(wa.force(i), wb.force(i)) << t;
      ASSERT_EQ(wa.torque(i), wb.torque(i)) << t;
    }
  }
}

TEST(HarmonicLoad, RigLoadHasItsMeanAmplitudeAndPeriod) {
  LoadSpec s;
  s.model = LoadModel::harmonic;
  s.force_mean = Vec3(33.45, 37.16, 450.0);  // MODEL.md §11
  s.force_amplitude = Vec3(0.0, 0.0, 150.0);
  s.torque_mean = Vec3(5.0, 5.0, 0.0);
  s.torque_amplitude = Vec3(0.0, 0.0, 2.0);
  s.frequency = std::numbers::pi;
  const Load load(s, WalkingFrame{});
  EXPECT_LT((load.at(0.0).force - s.force_mean).norm(), 1e-12);
  EXPECT_NEAR(load.at(0.5).force.z(), 600.0, 1e-12);
  EXPECT_NEAR(load.at(1.5).force.z(), 300.0, 1e-12);
  EXPECT_NEAR(load.at(0.5).torque.z(), 2.0, 1e-12);
  for (double t : {0.1, 0.7, 1.3})
    EXPECT_LT((load.at(t).force - load.at(t + 2.0).force).norm(), 1e-9);
  // the envelope is mean +- |amplitude| and holds every sample, tightly
  const auto env = load.envelope();
  EXPECT_EQ(env.centre.force, s.force_mean);
  EXPECT_EQ(env.half_width.force, Vec3(0.0, 0.0, 150.0));
  EXPECT_EQ(env.half_width.torque, Vec3(0.0, 0.0, 2.0));
  for (int k = 0; k < 2000; ++k) {
    const Wrench w = load.at(k * 1e-3);
    EXPECT_TRUE(
        ((w.force - env.centre.force).cwiseAbs().array() <= env.half_width.force.array() + 1e-9)
            .all());
  }
}

TEST(GaitLoads, SupportFractionAndAmplitudeSetTheVerticalRange) {
  LoadSpec spec;
  spec.model = LoadModel::gait;
  spec.body_weight = 800.0;
  spec.support_fraction = 0.45;  // a body-weight-support rig (MODEL.md §11)
  spec.support_amplitude = 0.15;
  spec.level = 1.0;
  spec.foot_lever = Vec3(0.0, 0.02, 0.05);  // a small lever: the harness, not the foot
  const WalkingFrame frame{Vec3(0.6, 0.8, 0), Vec3(-0.8, 0.6, 0)};
  const Load load(spec, frame);
  double vmin = 1e9, vmax = -1e9, amin = 1e9, amax = -1e9;
  for (int k = 0; k <= 100000; ++k) {
    const double t = k * 2e-5;  // two steps at cadence 1
    const Wrench w = load.at(t);
    vmin = std::min(vmin, w.force.z()), vmax = std::max(vmax, w.force.z());
    const double a = w.force.dot(frame.anterior);
    amin = std::min(amin, a), amax = std::max(amax, a);
    const Vec3 r = frame.lateral * 0.02 + Vec3::UnitZ() * 0.05;
    ASSERT_LT((w.torque - r.cross(w.force)).norm(), 1e-9);
  }
  EXPECT_NEAR(vmin, 0.30 * 800.0, 1e-3);
  EXPECT_NEAR(vmax, 0.60 * 800.0, 1e-3);
  // the horizontal envelope is unchanged
  EXPECT_NEAR(amin, -0.20 * 800.0, 1e-3);
  EXPECT_NEAR(amax, 0.25 * 800.0, 1e-3);
  // the envelope follows the fraction and amplitude (and the level scales the amplitude)
  spec.level = 0.5;
  const auto env = Load(spec, frame).envelope();
  EXPECT_NEAR(env.centre.force.z(), 0.45 * 800.0, 1e-9);
  EXPECT_NEAR(env.half_width.force.z(), 0.5 * 0.15 * 800.0, 1e-9);
}

// The defaults are the paper's gait: 1.05 W +- 0.35 W, bit for bit what the gait model gave
// before the keys existed (its golden files check the studies).
TEST(GaitLoads, DefaultSupportIsThePapersEnvelope) {
  LoadSpec spec;
  spec.model = LoadModel::gait;
  EXPECT_EQ(spec.support_fraction, 1.05);
  EXPECT_EQ(spec.support_amplitude, 0.35);
  const Load load(spec, WalkingFrame{});
  const auto env = load.envelope();
  EXPECT_EQ(env.centre.force.z(), 1.05 * spec.body_weight);
  EXPECT_EQ(env.half_width.force.z(), spec.level * 0.35 * spec.body_weight);
}

}  // namespace
}  // namespace wiresim
