// The order a distributed executor hands out runs in: most expensive first, ties in run order.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>

#include "wiresim/schedule.hpp"
#include "wiresim/study.hpp"

namespace wiresim {
namespace {

TEST(Schedule, SampledAndLongRunsComeFirstAndTiesKeepRunOrder) {
  // The distributed-execution tests' study (tests/data/six_runs.toml) with its own sweep: two
  // costs (sampled, horizons 1, 2, 4 s) and ties.
  std::ifstream file(WIRESIM_SOURCE_DIR "/tests/data/six_runs.toml");
  std::stringstream text;
  text << file.rdbuf();
  const std::string head = text.str().substr(0, text.str().find("[[sweep]]"));
  ASSERT_NE(head.find("horizon = 1.0"), std::string::npos);
  const Study study = load_study_text(head + R"([[sweep]]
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
