// `wiresim check` end to end: the verdict on the paper scenario, and bad geometry reported
// with file, key and line.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdio>
#include <fstream>
#include <string>

#include "cli_run.hpp"
#include "scratch_dir.hpp"

namespace {

struct Output {
  int status = -1;
  std::string text;
};

// This test's directory for the files it writes.
std::string scratch() { return wiresim::testing::test_scratch_dir("wiresim_cli_check").string(); }

Output run(const std::string& args) {
  const wiresim::testing::CliResult r = wiresim::testing::run_wiresim(args);
  return {r.code, r.out};
}

TEST(CliCheck, PaperStudyIsFeasibleWithItsFigures) {
  const Output o = run(std::string("check ") + WIRESIM_SOURCE_DIR + "/studies/paper.toml");
  EXPECT_EQ(o.status, 0) << o.text;
  EXPECT_NE(o.text.find("verdict: FEASIBLE"), std::string::npos) << o.text;
  EXPECT_NE(o.text.find("289.5"), std::string::npos) << o.text;  // min tension, wire 3
  EXPECT_NE(o.text.find("worst cond_2(B) 14.5"), std::string::npos) << o.text;
}

TEST(CliCheck, SingularGeometryNamesFileKeyAndLine) {
  const std::string path = scratch() + "/singular.toml";
  {
    std::ofstream f(path);
    f << "[study]\nname = \"singular\"\n\n[geometry]\n";
    for (int i = 0; i < 3; ++i)
      f << "[[geometry.rail]]\norigin = [0.0, 0.0, -1.5]\ndirection = [1.0, 0.0, 0.0]\n"
           "travel = [-3.0, 10.0]\nattachment = [0.0, 0.0, 0.3]\n";
  }
  const Output o = run("check " + path);
  EXPECT_EQ(o.status, 2) << o.text;
  EXPECT_NE(o.text.find("singular.toml:4"), std::string::npos) << o.text;
  EXPECT_NE(o.text.find("key 'geometry'"), std::string::npos) << o.text;
  EXPECT_NE(o.text.find("singular"), std::string::npos) << o.text;
}

TEST(CliCheck, InfeasibleLoadSaysWhichWirePushes) {
  const std::string dir = scratch();
  {
    std::ofstream f(dir + "/up.csv");
    f << "t,fx,fy,fz,tx,ty,tz\n0,0,0,-500,0,0,0\n10,0,0,-500,0,0,0\n";
    std::ofstream s(dir + "/up.toml");
    s << "[study]\nname = \"up\"\n[loads]\nmodel = \"table\"\ntable = \"up.csv\"\n";
  }
  const Output o = run("check " + dir + "/up.toml");
  EXPECT_EQ(o.status, 1) << o.text;
  EXPECT_NE(o.text.find("INFEASIBLE"), std::string::npos) << o.text;
  EXPECT_NE(o.text.find("would have to push"), std::string::npos) << o.text;
}

TEST(CliInspect, ShowsProvenanceAndEveryRunOfAStudyFile) {
  const std::string dir = scratch();
  {
    std::ofstream s(dir + "/insp.toml");
    s << "[study]\nname = \"insp\"\n[reference]\nstart = [0.5, 1, 1, 0, 0, 0]\n"
         "goal = [0.7, 1.2, 1, 0, 0, 0.1]\nduration = 0.5\n[solver]\nhorizon = 0.5\n"
         "[[sweep]]\nkey = \"controller.kind\"\nvalues = [\"adaptive\", \"robust\"]\n";
  }
  const std::string out = dir + "/insp.h5";
  std::remove(out.c_str());
  const Output r = run("run " + dir + "/insp.toml -o " + out + " -q");
  ASSERT_EQ(r.status, 0) << r.text;
  const Output o = run("inspect " + out + " --study");
  EXPECT_EQ(o.status, 0) << o.text;
  EXPECT_NE(o.text.find("wiresim-study-4, 2 runs"), std::string::npos) << o.text;
  EXPECT_NE(o.text.find("run-00000  adaptive"), std::string::npos) << o.text;
  EXPECT_NE(o.text.find("run-00001  robust/filippov"), std::string::npos) << o.text;
  EXPECT_NE(o.text.find("name = \"insp\""), std::string::npos) << o.text;  // the study text
  const Output bad = run("inspect " + dir + "/insp.toml");
  EXPECT_EQ(bad.status, 2) << bad.text;
  EXPECT_NE(bad.text.find("insp.toml"), std::string::npos) << bad.text;
}

}  // namespace

// Issue 10: every command-line error exits 2 (CLI11's own codes were 105 and 109).
TEST(CliExitCodes, MissingStudyFileExits2NamingTheFile) {
  const Output o = run("run /nonexistent/dir/missing_study.toml");
  EXPECT_EQ(o.status, 2) << o.text;
  EXPECT_NE(o.text.find("/nonexistent/dir/missing_study.toml"), std::string::npos) << o.text;
  const Output c = run("check missing_check.toml");
  EXPECT_EQ(c.status, 2) << c.text;
  EXPECT_NE(c.text.find("missing_check.toml"), std::string::npos) << c.text;
}

TEST(CliExitCodes, EveryParseErrorExits2AndHelpExits0) {
  for (const char* args :
       {"run --no-such-option", "run -j -1", "run -j many", "frobnicate", "keys a b", "inspect"}) {
    const Output o = run(args);
    EXPECT_EQ(o.status, 2) << args << "\n" << o.text;
    EXPECT_FALSE(o.text.empty()) << args;  // CLI11 says what is wrong
  }
  EXPECT_EQ(run("--help").status, 0);
  EXPECT_EQ(run("run --help").status, 0);
  EXPECT_EQ(run("--version").status, 0);
}
