// The sampled boundary layer (issue 12; docs/study-format.md, `controller.sample_switching`):
// the sampled-data controller evaluates sat(s_k / phi) instead of sgn(s_k) at each sample, so
// phi reaches a sampled robust law. The sample rate stays `controller.sample_rate`.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "wiresim/closed_loop.hpp"
#include "wiresim/elastic_plant.hpp"
#include "wiresim/fields.hpp"
#include "wiresim/simulation.hpp"
#include "wiresim/study.hpp"
#include "wiresim/sweep_check.hpp"

namespace wiresim {
namespace {

// At a sample the held switching values are exactly sat(s_k / phi) (clipped to [-1, 1]), and
// with the default switching the sgn of s_k as before.
TEST(SampledBoundaryLayer, TheHeldSwitchingValueIsSatOfSOverPhi) {
  Scenario s = rig_scenario(ControllerKind::robust, SwitchRealisation::sampled);
  s.plant.kind = PlantKind::ideal;
  s.controller.sample_switching = SampleSwitching::boundary_layer;
  // phi small on x and roll so that those components saturate, large elsewhere
  s.controller.boundary_layer << 1e-4, 0.2, 5.0, 1e-4, 2.0, 50.0;
  Scenario g = s;
  g.controller.sample_switching = SampleSwitching::sgn;
  const ClosedLoop<IdealPlant> a(s), b(g);
  auto ca = a.make_context();
  auto cb = b.make_context();
  std::vector<double> y(a.state_size());
  a.initial_state(ca, y.data());
  Vec6 dq, dnu;
  dq << 1e-3, -2e-3, 3e-3, 1e-3, -1e-3, 2e-3;
  dnu << 2e-2, -1e-2, 5e-3, -3e-2, 2e-2, 1e-2;
  for (int i = 0; i < 6; ++i) {
    y[a.layout().pose.offset + i] += dq(i);
    y[a.layout().twist.offset + i] += dnu(i);
  }
  a.sample(ca, 0.0, y.data(), 1e-3);
  b.sample(cb, 0.0, y.data(), 1e-3);
  const Eigen::Map<const Vec6> q(y.data() + a.layout().pose.offset),
      nu(y.data() + a.layout().twist.offset);
  const TrackingState ts = tracking_state(s.reference, a.law().lambda, 0.0, q, nu);
  int inside = 0, saturated = 0;
  for (int i = 0; i < 6; ++i) {
    const double phi = s.controller.boundary_layer(i);
    const double want = std::clamp(ts.s(i) / phi, -1.0, 1.0);
    EXPECT_EQ(ca.modes.sigma(i), want) << "component " << i;
    EXPECT_EQ(cb.modes.sigma(i), ts.s(i) > 0 ? 1.0 : -1.0) << "component " << i;
    (std::abs(want) < 1.0 ? inside : saturated)++;
  }
  EXPECT_GE(inside, 2);  // the test sees both branches of sat
  EXPECT_GE(saturated, 2);
  // and the held command differs from the sgn one wherever |s_k| < phi
  EXPECT_GT((ca.held_u - cb.held_u).norm(), 1e-3);
}

// The largest position difference |x_sampled(t_k) - x_continuous(t_k)| on the 10 ms grid.
double max_difference(const RunResult& a, const RunResult& b) {
  const Channel* qa = a.find("q");
  const Channel* qb = b.find("q");
  EXPECT_TRUE(qa && qb);
  EXPECT_EQ(qa->samples(), qb->samples());
  double d = 0.0;
  for (std::size_t k = 0; k < qa->samples(); ++k) {
    double s = 0.0;
    for (int i = 0; i < 3; ++i) s += std::pow(qa->data[6 * k + i] - qb->data[6 * k + i], 2);
    d = std::max(d, std::sqrt(s));
  }
  return d;
}

// As the sample rate grows, the sampled boundary-layer run approaches the continuous
// boundary-layer run (MODEL.md §7's two realisations of sat(s / phi)) at order 1 in the sample
// period h = 1/f_c (zero-order hold and the explicit Euler step of the discrete estimator are
// both O(h)): halving h halves the difference. On both plants, the rig of MODEL.md §11 with the
// robust law, over 1 s.
class SampledBoundaryLayerOrder : public ::testing::TestWithParam<PlantKind> {};

TEST_P(SampledBoundaryLayerOrder, ApproachesTheContinuousLayerAtOrderOneInTheSamplePeriod) {
  Scenario c = rig_scenario(ControllerKind::robust, SwitchRealisation::boundary_layer);
  c.plant.kind = GetParam();
  c.solver.horizon = 1.0;
  c.solver.rtol = 1e-9;
  c.solver.atol = 1e-12;
  c.output.interval = 0.01;
  // On the ideal plant started off the reference so that s is not small; the elastic rig from
  // its rest start (MODEL.md §10: from this offset the 1 kHz sampled law loses the body at
  // t = 0.91 s, a winch winding its wire in, while the continuous layer recovers).
  if (GetParam() == PlantKind::ideal)
    c.initial.pose_offset << 0.01, -0.005, 0.0075, 0.005, -0.01, 0.015;
  // the discrete estimator without projection, as the continuous one (projection is on by
  // default for a sampled controller; inside the box it is inactive anyway)
  c.controller.projection_set = true;
  c.controller.projection = false;
  const RunResult rc = simulate(c);
  ASSERT_EQ(rc.summary.status, RunStatus::ok) << rc.summary.message;
  std::vector<double> diff;
  const std::vector<double> rates{1000.0, 2000.0, 4000.0};
  for (const double f : rates) {
    Scenario s = c;
    s.controller.realisation = SwitchRealisation::sampled;
    s.controller.sample_switching = SampleSwitching::boundary_layer;
    s.controller.sample_rate = f;
    ASSERT_EQ(effective_method(s), IntegratorMethod::erk);  // the sampled runs' one-step path
    const RunResult rs = simulate(s);
    ASSERT_EQ(rs.summary.status, RunStatus::ok) << rs.summary.message;
    diff.push_back(max_difference(rs, rc));
  }
  const double o1 = std::log2(diff[0] / diff[1]), o2 = std::log2(diff[1] / diff[2]);
  std::printf(
      "%s plant: max |x_sampled - x_layer| at 1, 2, 4 kHz: %.4e %.4e %.4e m; observed "
      "orders %.3f %.3f\n",
      GetParam() == PlantKind::elastic ? "elastic" : "ideal", diff[0], diff[1], diff[2], o1, o2);
  EXPECT_NEAR(o1, 1.0, 0.15);
  EXPECT_NEAR(o2, 1.0, 0.15);
  // and it is a small difference: the sampled layer tracks like the continuous one
  EXPECT_LT(diff[2], 1e-2 * rc.summary.metrics.max_position + 1e-6);
}

INSTANTIATE_TEST_SUITE_P(BothPlants, SampledBoundaryLayerOrder,
                         ::testing::Values(PlantKind::ideal, PlantKind::elastic),
                         [](const auto& info) {
                           return std::string(info.param == PlantKind::elastic ? "elastic"
                                                                               : "ideal");
                         });

const char* kHead =
    "[study]\nname = \"t\"\n"  // lines 1-2
    "[controller]\n"           // line 3
    "kind = \"robust\"\n";     // line 4

TEST(SampledBoundaryLayerKeys, AreReadRecordedAndListed) {
  const Study st = load_study_text(std::string(kHead) +
                                       "sgn = \"sampled\"\n"
                                       "sample_switching = \"boundary_layer\"\n",
                                   "s.toml");
  EXPECT_EQ(st.base.controller.sample_switching, SampleSwitching::boundary_layer);
  EXPECT_EQ(st.base.controller.realisation, SwitchRealisation::sampled);
  // the default keeps sgn(s_k): every existing study means what it meant
  EXPECT_EQ(paper_scenario().controller.sample_switching, SampleSwitching::sgn);
  EXPECT_EQ(load_study_text(std::string(kHead) + "sgn = \"sampled\"\n", "s.toml")
                .base.controller.sample_switching,
            SampleSwitching::sgn);
  const FieldInfo f = study_field("controller.sample_switching");
  EXPECT_EQ(f.range, "one of: sgn, boundary_layer");
  EXPECT_EQ(f.default_value, "\"sgn\"");
  EXPECT_TRUE(f.sweepable);
  // with sgn = "boundary_layer" it says what that realisation does anyway: accepted
  EXPECT_NO_THROW(load_study_text(
      std::string(kHead) + "sgn = \"boundary_layer\"\nsample_switching = \"boundary_layer\"\n",
      "s.toml"));
  // a sweep over the realisation with the sampled boundary layer set once
  const Study sw = load_study_text(std::string(kHead) +
                                       "sgn = \"boundary_layer\"\n"
                                       "sample_switching = \"boundary_layer\"\n"
                                       "[[sweep]]\nkey = \"controller.sgn\"\n"
                                       "values = [\"boundary_layer\", \"sampled\"]\n",
                                   "s.toml");
  ASSERT_EQ(sw.runs.size(), 2u);
  EXPECT_EQ(sw.runs[1].scenario.controller.sample_switching, SampleSwitching::boundary_layer);
}

TEST(SampledBoundaryLayerKeys, BadCombinationsAreRefusedWithFileKeyAndLine) {
  // the exact sgn with the sampled boundary layer: a contradiction
  try {
    load_study_text(
        std::string(kHead) + "sgn = \"filippov\"\nsample_switching = \"boundary_layer\"\n",
        "s.toml");
    ADD_FAILURE() << "accepted sample_switching = boundary_layer with sgn = filippov";
  } catch (const StudyError& e) {
    EXPECT_EQ(e.file(), "s.toml");
    EXPECT_EQ(e.line(), 6) << e.what();
    EXPECT_EQ(e.key(), "controller.sample_switching") << e.what();
    EXPECT_NE(std::string(e.what()).find("contradicts controller.sgn = \"filippov\""),
              std::string::npos)
        << e.what();
  }
  // ... also when a sweep makes it (the run's own line: the sweep value's)
  try {
    load_study_text(std::string(kHead) +
                        "sgn = \"sampled\"\n"
                        "sample_switching = \"boundary_layer\"\n"
                        "[[sweep]]\nkey = \"controller.sgn\"\n"
                        "values = [\"sampled\", \"filippov\"]\n",
                    "s.toml");
    ADD_FAILURE() << "accepted a sweep to sgn = filippov with the sampled boundary layer";
  } catch (const StudyError& e) {
    EXPECT_EQ(e.file(), "s.toml");
    EXPECT_EQ(e.key(), "controller.sample_switching") << e.what();
    EXPECT_GT(e.line(), 0) << e.what();
  }
  // unknown values, with the choices
  try {
    load_study_text(std::string(kHead) + "sgn = \"sampled\"\nsample_switching = \"sat\"\n",
                    "s.toml");
    ADD_FAILURE() << "accepted sample_switching = sat";
  } catch (const StudyError& e) {
    EXPECT_EQ(e.line(), 6) << e.what();
    EXPECT_EQ(e.key(), "controller.sample_switching") << e.what();
    EXPECT_NE(std::string(e.what()).find("boundary_layer"), std::string::npos) << e.what();
  }
  // a scenario built in code gets the same refusal from the loop
  Scenario s = rig_scenario(ControllerKind::robust, SwitchRealisation::filippov);
  s.plant.kind = PlantKind::ideal;
  s.controller.sample_switching = SampleSwitching::boundary_layer;
  EXPECT_THROW(simulate(s), std::invalid_argument);
}

}  // namespace
}  // namespace wiresim
