// studies/rig.toml and rig_scenario() describe the same §11 rig (MODEL.md §11): the study file
// users run and the scenario the tests and benchmarks build must not drift apart. Compared
// through everything /parameters records of a run (the field table), key by key.
#include <gtest/gtest.h>

#include <sstream>
#include <string>

#include "wiresim/fields.hpp"
#include "wiresim/study.hpp"

namespace wiresim {
namespace {

std::string record_text(const ParameterRecord& r) {
  std::ostringstream t;
  t << r.text;
  for (const std::string& s : r.texts) t << '|' << s;
  for (double v : r.reals) t << ' ' << toml_float_text(v);
  t << ' ' << r.integer << (r.flag ? " true" : " false");
  return t.str();
}

TEST(RigStudy, StudyFileRunsAreRigScenarioOnTheElasticPlant) {
  const Study study = load_study(std::string(WIRESIM_SOURCE_DIR) + "/studies/rig.toml");
  int compared = 0;
  for (const RunSpec& run : study.runs) {
    if (run.scenario.plant.kind != PlantKind::elastic) continue;
    RunSpec built;
    built.scenario = rig_scenario(run.scenario.controller.kind, SwitchRealisation::boundary_layer);
    const auto from_file = parameter_records(run);
    const auto from_code = parameter_records(built);
    for (const ParameterRecord& f : from_file) {
      // the run's name and swept values, and the recording grid, are the study's, not the rig's
      if (f.group.empty() && (f.name == "name" || f.name == "swept")) continue;
      if (f.group == "output" && f.name == "interval") continue;
      bool found = false;
      for (const ParameterRecord& c : from_code) {
        if (c.group != f.group || c.name != f.name) continue;
        found = true;
        EXPECT_EQ(record_text(f), record_text(c)) << run.id << " " << f.group << "/" << f.name;
        ++compared;
      }
      EXPECT_TRUE(found) << run.id << " " << f.group << "/" << f.name << " not in rig_scenario()";
    }
  }
  EXPECT_GT(compared, 50);  // both elastic runs, every recorded key
}

}  // namespace
}  // namespace wiresim
