// The order a distributed executor hands out runs in: most expensive first, ties in run order.
#include <gtest/gtest.h>

#include "wiresim/schedule.hpp"
#include "wiresim/study.hpp"

namespace wiresim {
namespace {

TEST(Schedule, SampledAndLongRunsComeFirstAndTiesKeepRunOrder) {
  const Study study = load_study_text(R"(
[study]
name = "order"
[reference]
start = [0.5, 1.0, 1.0, 0.0, 0.0, 0.0]
goal = [1.0, 1.5, 1.0, 0.02, 0.05, 0.1]
duration = 1.0
[solver]
horizon = 1.0
[[sweep]]
keys = ["controller.kind", "controller.sgn", "solver.horizon"]
values = [["adaptive", "filippov", 1.0], ["robust", "sampled", 1.0], ["robust", "filippov", 4.0],
          ["adaptive", "filippov", 1.0], ["robust", "sampled", 2.0], ["robust", "boundary_layer", 4.0]]
)",
                                      "order.toml");
  ASSERT_EQ(study.runs.size(), 6u);
  // Sampled at 1 kHz: horizon x 101; the others: horizon.
  EXPECT_DOUBLE_EQ(predicted_cost(study.runs[4].scenario), 2.0 * 101.0);
  EXPECT_DOUBLE_EQ(predicted_cost(study.runs[2].scenario), 4.0);
  EXPECT_EQ(order_by_predicted_cost(study, {0, 1, 2, 3, 4, 5}),
            (std::vector<int>{4, 1, 2, 5, 0, 3}));
  EXPECT_EQ(order_by_predicted_cost(study, {5, 3, 0}), (std::vector<int>{5, 3, 0}));
}

}  // namespace
}  // namespace wiresim
