// Stored output of a study: what a single run and a sweep keep by default, and output.channels.
#include <gtest/gtest.h>

#include "wiresim/simulation.hpp"
#include "wiresim/study.hpp"

namespace wiresim {
namespace {

constexpr unsigned kAll = (1u << kChannelNames.size()) - 1;

TEST(OutputDefaults, SingleRunKeepsEveryChannelAt100Hz) {
  const Study s = load_study_text("[study]\nname = \"one\"\n", "one.toml");
  ASSERT_EQ(s.runs.size(), 1u);
  EXPECT_EQ(s.runs[0].scenario.output.channels, kAll);
  EXPECT_DOUBLE_EQ(s.runs[0].scenario.output.interval, 0.01);
}

TEST(OutputDefaults, SweepKeepsTheCompactSetAt50HzUnlessTheStudySaysOtherwise) {
  const std::string sweep = "[[sweep]]\nkey = \"loads.body_weight\"\nvalues = [600.0, 900.0]\n";
  const Study s = load_study_text("[study]\nname = \"sw\"\n" + sweep, "sw.toml");
  ASSERT_EQ(s.runs.size(), 2u);
  for (const auto& r : s.runs) {
    EXPECT_EQ(r.scenario.output.channels, kSweepChannels);
    EXPECT_DOUBLE_EQ(r.scenario.output.interval, 0.02);
  }
  const Study t = load_study_text(
      "[study]\nname = \"sw\"\n[output]\ninterval = 0.005\nchannels = [\"s\", \"u\"]\n" + sweep,
      "sw.toml");
  for (const auto& r : t.runs) {
    EXPECT_EQ(r.scenario.output.channels, 1u | 1u << 4 | 1u << 6);  // t, s, u
    EXPECT_DOUBLE_EQ(r.scenario.output.interval, 0.005);
  }
}

TEST(OutputDefaults, SimulateStoresExactlyTheChosenChannels) {
  const Study s = load_study_text(
      "[study]\nname = \"c\"\n[solver]\nhorizon = 1.0\n[reference]\nstart = [0.5, 1, 1, 0, 0, 0]\n"
      "goal = [0.6, 1.1, 1, 0, 0, 0]\nduration = 0.8\n[output]\nchannels = [\"e\", \"tension\"]\n",
      "c.toml");
  const RunResult r = simulate(s.runs[0].scenario);
  ASSERT_EQ(r.series.size(), 3u);
  EXPECT_EQ(r.series[0].name, "t");
  EXPECT_EQ(r.series[1].name, "e");
  EXPECT_EQ(r.series[2].name, "tension");
  EXPECT_EQ(r.series[1].samples(), r.series[0].samples());
}

TEST(OutputDefaults, UnknownChannelIsAnErrorWithTheValidNames) {
  try {
    load_study_text("[study]\nname = \"c\"\n[output]\nchannels = [\"e\", \"tensoin\"]\n", "c.toml");
    FAIL() << "accepted an unknown channel";
  } catch (const StudyError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("c.toml:4"), std::string::npos) << m;
    EXPECT_NE(m.find("output.channels"), std::string::npos) << m;
    EXPECT_NE(m.find("tension"), std::string::npos) << m;
  }
}

}  // namespace
}  // namespace wiresim
