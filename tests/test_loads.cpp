// Load models of MODEL.md §8: bounds, period, torques.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <fstream>
#include <string>

#include "wiresim/loads.hpp"
#include "wiresim/rotation.hpp"
#include "scratch_dir.hpp"

namespace wiresim {
namespace {

TEST(GaitLoads, StayWithinThePaperEnvelopeAndReachIt) {
  LoadSpec spec;
  spec.model = LoadModel::gait;
  spec.body_weight = 800.0;
  spec.cadence = 1.7;
  const WalkingFrame frame = walking_frame((Vec6() << 0, 0, 1, 0, 0, 0).finished(),
                                           (Vec6() << 3, 4, 1, 0, 0, 0).finished());
  const Load load(spec, frame);
  double vmin = 1e9, vmax = -1e9, amin = 1e9, amax = -1e9, lmin = 1e9, lmax = -1e9;
  for (int k = 0; k <= 200000; ++k) {
    const double t = k * 1e-5 * 2.0 / spec.cadence;  // two full steps (one stride)
    const Vec3 f = load.at(t).force;
    const double v = f.z(), a = f.dot(frame.anterior), l = f.dot(frame.lateral);
    vmin = std::min(vmin, v), vmax = std::max(vmax, v);
    amin = std::min(amin, a), amax = std::max(amax, a);
    lmin = std::min(lmin, l), lmax = std::max(lmax, l);
  }
  const double w = spec.body_weight;
  EXPECT_NEAR(vmin, 0.7 * w, 1e-3);
  EXPECT_NEAR(vmax, 1.4 * w, 1e-3);
  EXPECT_NEAR(amin, -0.20 * w, 1e-3);
  EXPECT_NEAR(amax, 0.25 * w, 1e-3);
  EXPECT_NEAR(lmin, -0.025 * w, 1e-3);
  EXPECT_NEAR(lmax, 0.025 * w, 1e-3);
}

TEST(GaitLoads, AreHarmonicAndPeriodicWithTheStride) {
  LoadSpec spec;
  spec.model = LoadModel::gait;
  spec.cadence = 2.0;  // steps per second: vertical/anterior period 0.5 s, lateral 1 s
  const Load load(spec, WalkingFrame{});
  for (double t : {0.013, 0.21, 0.77, 1.3}) {
    const Wrench a = load.at(t), b = load.at(t + 1.0);
    EXPECT_LT((a.force - b.force).norm(), 1e-9);
    EXPECT_NEAR(load.at(t).force.z(), load.at(t + 0.5).force.z(), 1e-9);
    EXPECT_NEAR(load.at(t).force.x(), load.at(t + 0.5).force.x(), 1e-9);
  }
  // more than one harmonic: the vertical profile is not a pure sine of the step rate
  const double v0 = load.at(0.0).force.z(), v1 = load.at(0.125).force.z(),
               v2 = load.at(0.25).force.z(), v3 = load.at(0.375).force.z();
  EXPECT_GT(std::abs((v1 - v0) + (v3 - v2)), 1.0);
}

TEST(GaitLoads, TorqueIsFootLeverCrossForce) {
  LoadSpec spec;
  spec.model = LoadModel::gait;
  const WalkingFrame frame{Vec3(0.6, 0.8, 0), Vec3(-0.8, 0.6, 0)};
  const Load load(spec, frame);
  const Vec3 r = frame.anterior * 0.0 + frame.lateral * 0.3 + Vec3::UnitZ() * 1.0;
  const Wrench w = load.at(0.31);
  EXPECT_LT((w.torque - r.cross(w.force)).norm(), 1e-9);
}

TEST(GaitLoads, EnvelopeHoldsEverySample) {
  LoadSpec spec;
  spec.model = LoadModel::gait;
  spec.body_weight = 1100.0;
  spec.level = 0.6;
  const WalkingFrame frame{Vec3(0.6, 0.8, 0), Vec3(-0.8, 0.6, 0)};
  const Load load(spec, frame);
  const auto env = load.envelope();
  for (int k = 0; k < 5000; ++k) {
    const Wrench w = load.at(k * 1e-3);
    EXPECT_TRUE(
        ((w.force - env.centre.force).cwiseAbs().array() <= env.half_width.force.array() + 1e-6)
            .all());
    EXPECT_TRUE(
        ((w.torque - env.centre.torque).cwiseAbs().array() <= env.half_width.torque.array() + 1e-6)
            .all());
  }
}

TEST(PaperLoads, AreTheLiteralNumbersAndSitOnTheEnvelope) {
  const Load load(LoadSpec{}, WalkingFrame{});
  const Wrench w = load.at(0.5);
  EXPECT_NEAR(w.force.z(), 1400.0, 1e-9);
  EXPECT_LT((w.torque - Vec3(250, 25, 0)).norm(), 1e-12);
  const auto env = load.envelope();
  EXPECT_NEAR(env.centre.force.x() + env.half_width.force.x(), 250.0, 1e-12);
  EXPECT_NEAR(env.centre.force.z() + env.half_width.force.z(), 1400.0, 1e-12);
}

TEST(Loads, ComponentsDeclaredConstantHaveOneValueAndTheOthersVary) {
  // The bounds monitor takes the components constant_components() names once (issue 11);
  // each must be the same value at every t (a -0 mean may come back +0, which leaves
  // |value - nominal| as it was), and each component it leaves out must move.
  LoadSpec paper;
  LoadSpec harmonic;
  harmonic.model = LoadModel::harmonic;
  harmonic.force_amplitude = Vec3(0.0, -40.0, 0.0);
  harmonic.torque_amplitude = Vec3(5.0, 0.0, 0.0);
  harmonic.force_mean = Vec3(0.0, 10.0, -0.0);
  LoadSpec material;
  material.model = LoadModel::material;
  LoadSpec gait;
  gait.model = LoadModel::gait;
  const std::array<bool, 6> expected[] = {{true, true, false, true, true, true},
                                          {true, false, true, false, true, true},
                                          {true, true, true, true, true, true},
                                          {false, false, false, false, false, false}};
  const LoadSpec* specs[] = {&paper, &harmonic, &material, &gait};
  for (int m = 0; m < 4; ++m) {
    const Load load(*specs[m], WalkingFrame{});
    const std::array<bool, 6> c = load.constant_components();
    EXPECT_EQ(c, expected[m]) << "model " << m;
    const Wrench w0 = load.at(0.0);
    std::array<bool, 6> moved{};
    for (int k = 1; k <= 997; ++k) {
      const double t = 0.01 * k + 1e-3 * std::sin(k);
      const Wrench w = load.at(t);
      for (int j = 0; j < 6; ++j) {
        const double a = j < 3 ? w.force(j) : w.torque(j - 3);
        const double b = j < 3 ? w0.force(j) : w0.torque(j - 3);
        if (c[j]) {
          EXPECT_EQ(a, b) << "model " << m << " component " << j << " t " << t;
        }
        moved[j] = moved[j] || a != b;
      }
    }
    for (int j = 0; j < 6; ++j) {
      if (m != 3) {
        EXPECT_NE(moved[j], c[j]) << "model " << m << " component " << j;
      }
    }
  }
}

TEST(TableLoads, InterpolateLinearlyAndRejectMalformedRows) {
  const std::string dir = wiresim::testing::test_scratch_dir("wiresim_loads").string();
  const std::string path = dir + "/loads_ok.csv";
  {
    std::ofstream f(path);
    f << "t,fx,fy,fz,tx,ty,tz\n0,0,0,1000,0,0,0\n1,10,0,1200,2,0,0\n";
  }
  LoadSpec spec;
  spec.model = LoadModel::table;
  spec.table = read_load_table(path);
  const Load load(spec, WalkingFrame{});
  EXPECT_NEAR(load.at(0.25).force.z(), 1050.0, 1e-9);
  EXPECT_NEAR(load.at(0.5).torque.x(), 1.0, 1e-12);
  EXPECT_NEAR(load.at(3.0).force.x(), 10.0, 1e-12);

  const std::string bad = dir + "/loads_bad.csv";
  {
    std::ofstream f(bad);
    f << "t,fx,fy,fz,tx,ty,tz\n0,0,0,1000,0,0,0\n1,10,zero,1200,2,0,0\n";
  }
  try {
    read_load_table(bad);
    FAIL() << "malformed row accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("loads_bad.csv:3"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("column 3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(read_load_table(dir + "/missing.csv"), std::runtime_error);
}

}  // namespace
}  // namespace wiresim
