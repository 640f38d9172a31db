// The right-hand side and the root functions allocate nothing (fixed-size Eigen types).
// This file replaces the global operator new for the test executable with a counting one.
#include <gtest/gtest.h>

#include <array>
#include <cstdlib>
#include <new>

#include "wiresim/closed_loop.hpp"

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

}  // namespace
}  // namespace wiresim
