// The elastic plant's sampled controller on the §11 rig (MODEL.md §10-11, issue 9).
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <numbers>
#include <string>

#include "cli_run.hpp"
#include "wiresim/elastic_plant.hpp"
#include "wiresim/simulation.hpp"
#include "wiresim/study.hpp"

namespace wiresim {
namespace {

// Issue 9, H3's report: the robust law sampled at 1 kHz on the §11 rig switches its full sgn
// gain every sample, far beyond what the servos follow; its wires go slack within 30 ms, the
// body falls away and the commands grow to 1e5 N. The winches wind their wires in (L* =
// l EA/(EA + t*)) until the RHS divided by L_i -> 0 (CVODE CV_REPTD_RHSFUNC_ERR at 0.67 s).
// Now the run ends where a winch reaches ElasticPlant::kMinWireLength, status plant_limit,
// with a message naming the winch and the cause.
TEST(ElasticRig, RobustSampledAt1kHzEndsWhereAWinchWindsItsWireIn) {
  Scenario s = rig_scenario(ControllerKind::robust, SwitchRealisation::sampled);
  s.controller.sample_rate = 1000.0;
  s.solver.horizon = 1.0;
  const RunResult r = simulate(s);
  ASSERT_EQ(r.summary.status, RunStatus::plant_limit) << r.summary.message;
  EXPECT_NE(r.summary.message.find("wound its wire in to L = 0.01 m"), std::string::npos)
      << r.summary.message;
  EXPECT_NE(r.summary.message.find("winch "), std::string::npos);
  EXPECT_LT(r.summary.t_end, 0.67);  // before the old solver failure
  // a wire went slack within the first 30 ms
  double first_slack = 1e300;
  for (const Event& e : r.summary.events)
    if (e.kind == EventKind::slack) first_slack = std::min(first_slack, e.t);
  EXPECT_LT(first_slack, 0.03);
  // the last recorded winch lengths: one is near the limit (the grid is 1 ms ... 10 ms)
  const Channel* len = r.find("winch_length");
  ASSERT_NE(len, nullptr);
  ASSERT_GT(len->samples(), 0u);
  double shortest = 1e300;
  for (int i = 0; i < 3; ++i)
    shortest = std::min(shortest, len->data[(len->samples() - 1) * 3 + i]);
  EXPECT_LT(shortest, 0.2);
  std::printf("robust sampled 1 kHz: %s at t = %.4f s; first slack %.4f s: %s\n",
              to_string(r.summary.status), r.summary.t_end, first_slack, r.summary.message.c_str());
}

// Issue 9: the paper's scenario on the elastic plant (studies/paper_elastic.toml) is unstable at
// t = 0 (the attachments sit below the centre of mass: the body tips with the servos held) and
// its runs end within 0.1 s with the cause recorded: the robust law's (boundary layer) on the
// pitch guard, the adaptive law's where a winch has wound its wire in (plant_limit).
TEST(ElasticPaper, RunsEndOnThePitchGuardAndRecordTheCause) {
  const Study study = load_study(std::string(WIRESIM_SOURCE_DIR) + "/studies/paper_elastic.toml");
  ASSERT_EQ(study.runs.size(), 2u);
  for (const RunSpec& run : study.runs) {
    ASSERT_EQ(run.scenario.plant.kind, PlantKind::elastic);
    const RunResult r = simulate(run.scenario);
    if (run.scenario.controller.kind == ControllerKind::robust) {
      EXPECT_EQ(r.summary.status, RunStatus::pitch_guard) << run.id << ": " << r.summary.message;
      EXPECT_NE(r.summary.message.find("pitch reached the guard"), std::string::npos)
          << r.summary.message;
      EXPECT_FALSE(r.summary.assumptions.pitch_ok);
    } else {
      EXPECT_EQ(r.summary.status, RunStatus::plant_limit) << run.id << ": " << r.summary.message;
      EXPECT_NE(r.summary.message.find("wound its wire in"), std::string::npos)
          << r.summary.message;
    }
    // it tips within the first 0.1 s of an 8 s reference, far from its horizon
    EXPECT_GT(r.summary.t_end, 0.0);
    EXPECT_LT(r.summary.t_end, 0.1) << run.id;
    std::printf("%s: %s at t = %.4f s: %s\n", run.id.c_str(), to_string(r.summary.status),
                r.summary.t_end, r.summary.message.c_str());
  }
}

struct CliOutput {
  int status = -1;
  std::string text;
};

CliOutput run_cli(const std::string& args) {
  const testing::CliResult r = testing::run_wiresim(args);
  return {r.code, r.out};
}

// `wiresim check studies/paper_elastic.toml`: unstable at t = 0 with the servos active and
// held (the passive tipping mode), exit status 1. The rig's study is stable and exits 0.
TEST(ElasticPaper, CheckFindsItUnstableAtStartAndExits1) {
  const CliOutput o =
      run_cli(std::string("check ") + WIRESIM_SOURCE_DIR + "/studies/paper_elastic.toml");
  EXPECT_EQ(o.status, 1) << o.text;
  EXPECT_NE(o.text.find("verdict: unstable at t = 0 (passive mode:"), std::string::npos) << o.text;
  EXPECT_EQ(o.text.find("verdict: stable at t = 0"), std::string::npos) << o.text;
  const CliOutput rig = run_cli(std::string("check ") + WIRESIM_SOURCE_DIR + "/studies/rig.toml");
  EXPECT_EQ(rig.status, 0) << rig.text;
  EXPECT_NE(rig.text.find("verdict: stable at t = 0"), std::string::npos) << rig.text;
  EXPECT_EQ(rig.text.find("unstable"), std::string::npos) << rig.text;
}

}  // namespace
}  // namespace wiresim
