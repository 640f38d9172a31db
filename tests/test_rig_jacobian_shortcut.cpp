// The rig's exact Jacobian forms its estimate columns with ClosedLoop::evaluate_at_estimates
// (issue 11): the unperturbed evaluation's tracking state, frame and wire factorisation, and
// only the controller's output, the command and u again. That is a claim of bit-for-bit
// equality with evaluate() at the perturbed estimates, checked here at a state off the
// reference (so that every regressor column and every estimate matters).
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstring>
#include <string>

#include "wiresim/closed_loop.hpp"
#include "wiresim/elastic_plant.hpp"
#include "wiresim/scenario.hpp"

using namespace wiresim;

namespace {

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

}  // namespace

struct Case {
  const char* name;
  ControllerKind kind;
};
class RigJacobian : public ::testing::TestWithParam<Case> {};

// Adaptive, and robust with a boundary layer (robust-adaptive: its adapted groups are states,
// and its k o sigma term reads the estimates' regressor columns too).
TEST_P(RigJacobian, EstimateColumnsShortcutGivesEvaluatesBitsForEveryEstimate) {
  const Scenario s = rig_scenario(GetParam().kind, SwitchRealisation::boundary_layer);
  ClosedLoop<ElasticPlant> sys(s, ElasticPlant(s));
  auto ctx = sys.make_context();
  const int n = sys.state_size();
  ASSERT_GT(n, kElasticStates) << "the adaptive rig keeps its estimates in the state";
  std::array<double, kElasticStates + kMaxParameters> y{};
  ASSERT_LE(n, static_cast<int>(y.size()));
  sys.initial_state(ctx, y.data());
  ModeChange changes[6];
  sys.decide_modes(ctx, 0.0, y.data(), 0, true, changes);
  sys.initialise_plant(ctx, y.data());
  // Off the reference and off the nominal estimates.
  for (int k = 0; k < 12; ++k) y[k] += 1e-3 * (k + 1) * (k % 2 ? -1.0 : 1.0);
  for (int k = kElasticStates; k < n; ++k) y[k] *= 1.0 + 0.05 * (k - kElasticStates + 1);
  const double t = 0.37;

  const Evaluation base = sys.evaluate(ctx, t, y.data(), true);
  const WireSolver wires = sys.wire_solver(base);
  int moved = 0;
  for (int col = kElasticStates; col < n; ++col) {
    auto yy = y;
    yy[col] += 1e-7 * std::max(1.0, std::abs(y[col]));
    const Evaluation full = sys.evaluate(ctx, t, yy.data(), true);
    const Evaluation fast = sys.evaluate_at_estimates(ctx, base, wires, yy.data());
    for (int i = 0; i < 6; ++i)
      EXPECT_TRUE(same_bits(fast.command(i), full.command(i))) << "column " << col << " w" << i;
    for (int i = 0; i < 9; ++i)
      EXPECT_TRUE(same_bits(fast.u(i), full.u(i))) << "column " << col << " u" << i;
    ASSERT_EQ(fast.ctrl.p_hat_dot.size(), full.ctrl.p_hat_dot.size());
    for (int a = 0; a < full.ctrl.p_hat_dot.size(); ++a)
      EXPECT_TRUE(same_bits(fast.ctrl.p_hat_dot(a), full.ctrl.p_hat_dot(a)))
          << "column " << col << " estimate rate " << a;
    // The perturbation reached the command (the comparison is not of two copies of base).
    if (!(full.u - base.u).isZero(0.0)) ++moved;
  }
  EXPECT_GT(moved, (n - kElasticStates) / 2);
  if (GetParam().kind == ControllerKind::robust) {
    EXPECT_FALSE(base.sigma.isZero(0.0)) << "the switching term is exercised";
  }
}

INSTANTIATE_TEST_SUITE_P(Controllers, RigJacobian,
                         ::testing::Values(Case{"adaptive", ControllerKind::adaptive},
                                           Case{"robust_layer", ControllerKind::robust}),
                         [](const auto& info) { return std::string(info.param.name); });
