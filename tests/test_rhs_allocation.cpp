// The right-hand side and the root functions allocate nothing (fixed-size Eigen types).
// This file replaces the global operator new for the test executable with a counting one.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdlib>
#include <new>

#include "wiresim/closed_loop.hpp"
#include "wiresim/elastic_plant.hpp"
#include "wiresim/integrator.hpp"
#include "wiresim/simulator.hpp"

// operator delete below frees what operator new below malloc'ed; GCC cannot see the pairing.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

namespace {
thread_local bool g_counting = false;
thread_local long g_allocations = 0;
}  // namespace

// Every unaligned form is replaced, so that what one allocates the matching delete frees
// (AddressSanitizer checks the pairing).
void* counted_alloc(std::size_t n) {
  if (g_counting) ++g_allocations;
  return std::malloc(n ? n : 1);
}
void* operator new(std::size_t n) {
  if (void* p = counted_alloc(n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  if (void* p = counted_alloc(n)) return p;
  throw std::bad_alloc();
}
void* operator new(std::size_t n, const std::nothrow_t&) noexcept { return counted_alloc(n); }
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { return counted_alloc(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }

namespace wiresim {
namespace {

long allocations_during(const std::function<void()>& f) {
  g_allocations = 0;
  g_counting = true;
  f();
  g_counting = false;
  return g_allocations;
}

TEST(RhsAllocation, CounterSeesAnAllocation) {
  // The counter works: a vector growing allocates.
  EXPECT_GT(allocations_during([] {
              std::vector<double> v(100, 1.0);
              (void)v;
            }),
            0);
}

class RhsAllocation : public ::testing::TestWithParam<SwitchRealisation> {};

TEST_P(RhsAllocation, RightHandSideAndRootsAllocateNothing) {
  Scenario s = paper_scenario();
  s.controller.kind = ControllerKind::robust;
  s.controller.realisation = GetParam();
  s.loads.model = LoadModel::gait;  // table lookups, walking frame, lever arms
  ClosedLoop sys(s);
  auto ctx = sys.make_context();
  std::array<double, 32> y{}, ydot{}, g{};
  sys.initial_state(ctx, y.data());
  ModeChange changes[6];
  sys.decide_modes(ctx, 0.0, y.data(), 0, true, changes);  // sliding set (Filippov) non-empty
  if (GetParam() == SwitchRealisation::filippov) {
    EXPECT_NE(ctx.modes.sliding, 0u);
  }
  if (sys.sampled()) sys.sample(ctx, 0.0, y.data(), 1e-3);
  sys.rhs(ctx, 0.1, y.data(), ydot.data());  // warm-up: statics
  const long n = allocations_during([&] {
    for (int k = 0; k < 200; ++k) {
      sys.rhs(ctx, 0.01 * k, y.data(), ydot.data());
      sys.roots(ctx, 0.01 * k, y.data(), g.data());
    }
  });
  EXPECT_EQ(n, 0);
}

INSTANTIATE_TEST_SUITE_P(EveryRealisation, RhsAllocation,
                         ::testing::Values(SwitchRealisation::filippov,
                                           SwitchRealisation::boundary_layer,
                                           SwitchRealisation::sampled),
                         [](const auto& info) {
                           switch (info.param) {
                             case SwitchRealisation::filippov:
                               return std::string("filippov");
                             case SwitchRealisation::boundary_layer:
                               return std::string("layer");
                             default:
                               return std::string("sampled");
                           }
                         });

// The same on the §11 rig (the elastic plant, MODEL.md §10-11, 42 states with adapted
// estimates): its right-hand side solves the wire distribution and the winch and trolley
// commands in every call, and its exact Jacobian (CVODE's setups) is ours too.
struct RigCase {
  const char* name;
  ControllerKind kind;
  SwitchRealisation realisation;
};

class RigRhsAllocation : public ::testing::TestWithParam<RigCase> {};

TEST_P(RigRhsAllocation, RightHandSideRootsAndJacobianAllocateNothing) {
  const Scenario s = rig_scenario(GetParam().kind, GetParam().realisation);
  ClosedLoop<ElasticPlant> sys(s, ElasticPlant(s));
  auto ctx = sys.make_context();
  const int n = sys.state_size();
  ASSERT_LE(n, 42);
  // continuous controllers adapt their estimates in the state: the Jacobian's controller
  // block (differences of the commands and the estimates' rates) is exercised too
  if (!sys.sampled()) {
    EXPECT_GT(n, kElasticStates);
  }
  std::array<double, 42> y{}, ydot{};
  std::array<double, kMaxWitnesses> g{};
  std::array<double, 42 * 42> jac{};
  ASSERT_LE(sys.witness_count(), static_cast<int>(g.size()));
  sys.initial_state(ctx, y.data());
  ModeChange changes[6];
  sys.decide_modes(ctx, 0.0, y.data(), 0, true, changes);
  if (sys.sampled()) sys.sample(ctx, 0.0, y.data(), 1e-3);
  sys.initialise_plant(ctx, y.data());
  sys.rhs(ctx, 0.1, y.data(), ydot.data());  // warm-up: statics
  for (int i = 0; i < n; ++i) EXPECT_TRUE(std::isfinite(ydot[i])) << "state " << i;
  const long in_rhs = allocations_during([&] {
    for (int k = 0; k < 200; ++k) sys.rhs(ctx, 0.01 * k, y.data(), ydot.data());
  });
  const long in_roots = allocations_during([&] {
    for (int k = 0; k < 200; ++k) sys.roots(ctx, 0.01 * k, y.data(), g.data());
  });
  const long in_jacobian = allocations_during([&] {
    for (int k = 0; k < 10; ++k) sys.jacobian(ctx, 0.01 * k, y.data(), jac.data());
  });
  EXPECT_EQ(in_rhs, 0);
  EXPECT_EQ(in_roots, 0);
  EXPECT_EQ(in_jacobian, 0);
  // The Jacobian was computed (not a no-op): the body's rows read its twist (qdot = nu).
  static_assert(ClosedLoop<ElasticPlant>::kExactJacobian);
  const int po = 0, to = 6;  // pose and twist come first (state_layout.hpp)
  EXPECT_EQ(jac[static_cast<std::size_t>(to) * n + po], 1.0);
}

INSTANTIATE_TEST_SUITE_P(
    EveryController, RigRhsAllocation,
    ::testing::Values(RigCase{"adaptive", ControllerKind::adaptive, SwitchRealisation::boundary_layer},
                      RigCase{"layer", ControllerKind::robust, SwitchRealisation::boundary_layer},
                      RigCase{"sampled", ControllerKind::robust, SwitchRealisation::sampled}),
    [](const auto& info) { return std::string(info.param.name); });

// The integrator paths of a sampled run (issue 11): steps to the next sample, the sample, the
// reset, over 200 samples, with every integrator. Nothing on our side of the callbacks (RHS,
// roots, Jacobian) allocates, nor does the integrator layer's step/restart/interpolate.
class IntegratorAllocation : public ::testing::TestWithParam<IntegratorMethod> {};

TEST_P(IntegratorAllocation, SampledSegmentsAllocateNothing) {
  Scenario s = paper_scenario();
  s.controller.kind = ControllerKind::robust;
  s.controller.realisation = SwitchRealisation::sampled;
  s.loads.model = LoadModel::gait;
  ClosedLoop sys(s);
  auto ctx = sys.make_context();
  detail::Bound<ClosedLoop<IdealPlant>> bound{&sys, &ctx};
  OdeSystem o;
  o.size = sys.state_size();
  o.roots = sys.witness_count();
  o.rhs = &detail::Bound<ClosedLoop<IdealPlant>>::rhs;
  o.root_values = &detail::Bound<ClosedLoop<IdealPlant>>::roots;
  o.user = &bound;
  IntegratorOptions opt;
  opt.method = GetParam();
  const auto integ = make_integrator(o, opt);
  double* y = integ->state();
  sys.initial_state(ctx, y);
  ModeChange changes[6];
  sys.decide_modes(ctx, 0.0, y, 0, true, changes);
  const double dt = 1e-3;
  sys.sample(ctx, 0.0, y, dt);
  integ->initialise(0.0);
  WitnessSet ws;
  sys.declare_witnesses(ctx, ws);
  int dir[kMaxWitnesses];
  for (int i = 0; i < ws.size(); ++i) dir[i] = ws[i].direction;
  integ->set_root_directions(dir);
  double t = 0.0;
  auto segment = [&](long k) {
    const double t1 = static_cast<double>(k + 1) * dt;
    integ->set_stop_time(t1);
    StepResult r;
    do {
      r = integ->step(10.0, t);
      ASSERT_NE(r.outcome, StepOutcome::failure) << r.flag_name;
      if (r.outcome == StepOutcome::step) (void)integ->interpolate(0.5 * (t + r.t));
      t = r.t;
    } while (r.outcome != StepOutcome::stop_time);
    sys.sample(ctx, t1, y, dt);
    integ->restart(t1);
    if (is_one_step(GetParam())) integ->set_initial_step(dt);
  };
  for (long k = 0; k < 5; ++k) segment(k);  // warm-up
  const long n = allocations_during([&] {
    for (long k = 5; k < 205; ++k) segment(k);
  });
  EXPECT_EQ(n, 0);
  EXPECT_GT(integ->total_steps(), 200);
}

INSTANTIATE_TEST_SUITE_P(EveryMethod, IntegratorAllocation,
                         ::testing::Values(IntegratorMethod::bdf, IntegratorMethod::erk,
                                           IntegratorMethod::dirk),
                         [](const auto& info) {
                           switch (info.param) {
                             case IntegratorMethod::bdf:
                               return std::string("bdf");
                             case IntegratorMethod::erk:
                               return std::string("erk");
                             default:
                               return std::string("dirk");
                           }
                         });

}  // namespace
}  // namespace wiresim
