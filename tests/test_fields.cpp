// The study field table (fields.hpp): one entry per key serves the loader, the /parameters
// writer, the tuner and `wiresim keys`. These tests check that the descriptions agree with
// what the loader does: a value set through the table equals the value loaded from a study,
// defaults are the embedded scenario's, ranges are enforced, and every enum value has a name.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <set>
#include <string>
#include <vector>

#include "cli_run.hpp"
#include "wiresim/enum_names.hpp"
#include "wiresim/fields.hpp"
#include "wiresim/study.hpp"

namespace wiresim {
namespace {

const std::string kHead = "[study]\nname = \"t\"\n";

Scenario loaded(const std::string& body) { return load_study_text(kHead + body, "t.toml").base; }

TEST(FieldTable, EveryKeyIsListedOnceAndEveryLoaderKeyIsInIt) {
  std::set<std::string> seen;
  for (const FieldInfo& f : study_fields()) EXPECT_TRUE(seen.insert(f.key).second) << f.key;
  for (const char* key : {"body.mass", "controller.kd.position", "solver.rtol", "output.channels",
                          "controller.robust_bounds.bound.torque", "geometry.rail.travel"})
    EXPECT_TRUE(seen.count(key)) << key;
  // A prefix selects the key and what lies under it, nothing that merely starts the same.
  for (const FieldInfo& f : study_fields("controller.kd"))
    EXPECT_TRUE(f.key == "controller.kd" || f.key.rfind("controller.kd.", 0) == 0) << f.key;
  EXPECT_EQ(study_fields("controller.kd").size(), 3u);
  EXPECT_TRUE(study_fields("controller.k").empty());
}

TEST(FieldTable, DefaultsAreTheEmbeddedScenarioAndParseBackToIt) {
  // Each listed default, written as `key = default`, loads to the same values as no key.
  const Scenario none = loaded("");
  int checked = 0;
  for (const FieldInfo& f : study_fields()) {
    // loads.table names a file; setting controller.projection also records that it was set.
    if (f.default_value.empty() || !f.sweepable || f.key == "loads.table" ||
        f.key == "controller.projection")
      continue;
    const auto dot = f.key.rfind('.');
    const std::string table = f.key.substr(0, dot), leaf = f.key.substr(dot + 1);
    std::string body = "[" + table + "]\n" + leaf + " = " + f.default_value + "\n";
    if (table == "reference")
      body += "start = [0.5, 1.0, 1.0, 0.0, 0.0, 0.0]\ngoal = [5.0, 6.0, 1.0, 0.1, 0.3, 0.7]\n";
    if (f.key == "reference.start" || f.key == "reference.goal") {
      body =
          "[reference]\nstart = [0.5, 1.0, 1.0, 0.0, 0.0, 0.0]\ngoal = [5.0, 6.0, 1.0, 0.1, 0.3, "
          "0.7]\n";
    }
    const bool part = f.key.find(".position") != std::string::npos ||
                      f.key.find(".attitude") != std::string::npos;
    if (part) {  // controller.kd.position = 2000.0 as a table { position = . }
      const auto d2 = table.rfind('.');
      body = "[" + table.substr(0, d2) + "]\n" + table.substr(d2 + 1) + " = { " + leaf + " = " +
             f.default_value + " }\n";
    }
    Scenario s;
    try {
      s = loaded(body);
    } catch (const StudyError& e) {
      ADD_FAILURE() << f.key << " = " << f.default_value << ": " << e.what();
      continue;
    }
    const std::vector<ParameterRecord> a = parameter_records({"run-00000", 0, {}, s});
    const std::vector<ParameterRecord> b = parameter_records({"run-00000", 0, {}, none});
    ASSERT_EQ(a.size(), b.size());
    for (std::size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].reals, b[i].reals) << f.key << " changed " << a[i].group << "/" << a[i].name;
      EXPECT_EQ(a[i].text, b[i].text) << f.key;
      EXPECT_EQ(a[i].texts, b[i].texts) << f.key;
      EXPECT_EQ(a[i].integer, b[i].integer) << f.key;
      EXPECT_EQ(a[i].flag, b[i].flag) << f.key;
    }
    ++checked;
  }
  EXPECT_GT(checked, 50);
}

TEST(FieldTable, SetFieldEqualsLoadingTheSameValue) {
  Scenario s = paper_scenario();
  set_field(s, "controller.kd.position", 1234.5);
  set_field(s, "controller.adaptation_rate.force", 7e4);
  set_field(s, "solver.max_steps", 1000);
  const Scenario t = loaded(
      "[controller]\nkd = { position = 1234.5 }\n[controller.adaptation_rate]\nforce = 7e4\n"
      "[solver]\nmax_steps = 1000\n");
  EXPECT_EQ(s.controller.kd, t.controller.kd);
  EXPECT_EQ(s.controller.adaptation_rate.force, t.controller.adaptation_rate.force);
  EXPECT_EQ(s.solver.max_steps, t.solver.max_steps);
  EXPECT_EQ(s.controller.kd[3], 50.0);  // the attitude half is untouched
}

// The element keys of J0 through the field table: set_field and ParameterVector set one entry
// (a product of inertia both of its symmetric entries), as loading the key does.
TEST(FieldTable, InertiaElementKeysGetAndSetOneEntryOfJ0) {
  Scenario s = paper_scenario();
  set_field(s, "body.inertia_zz", 0.4);
  set_field(s, "body.inertia_xy", 0.01);
  const Scenario t = loaded("[body]\ninertia_zz = 0.4\ninertia_xy = 0.01\n");
  EXPECT_EQ(s.body.inertia, t.body.inertia);
  EXPECT_EQ(s.body.inertia(1, 0), 0.01);
  EXPECT_EQ(s.body.inertia(0, 0), 0.225);
  const ParameterVector p({"body.inertia_xx", "body.inertia_yy", "body.inertia_zz",
                           "body.inertia_xy", "body.inertia_xz", "body.inertia_yz"});
  EXPECT_EQ(p.get(s), (std::vector<double>{0.225, 0.225, 0.4, 0.01, 0.0, 0.0}));
  EXPECT_THROW(set_field(s, "body.inertia_yy", 0.0), StudyError);  // > 0
  const FieldInfo f = study_field("body.inertia_zz");
  EXPECT_TRUE(f.sweepable);
  EXPECT_EQ(f.unit, "kg m^2");
  EXPECT_EQ(f.default_value, "0.45");
}

TEST(FieldTable, SetFieldRefusesWhatTheLoaderRefuses) {
  Scenario s = paper_scenario();
  try {
    set_field(s, "controller.kd.position", -1.0);
    FAIL() << "expected a StudyError";
  } catch (const StudyError& e) {
    EXPECT_EQ(e.key(), "controller.kd.position");
    EXPECT_NE(std::string(e.what()).find("must be >= 0, found -1"), std::string::npos) << e.what();
  }
  EXPECT_THROW(set_field(s, "solver.rtol", 0.5), StudyError);  // (0, 1e-2]
  EXPECT_THROW(set_field(s, "solver.max_steps", 1.5), std::invalid_argument);
  EXPECT_THROW(set_field(s, "controller.kind", 1.0), std::invalid_argument);
  EXPECT_THROW(set_field(s, "controller.kdd", 1.0), std::invalid_argument);
  EXPECT_EQ(s.controller.kd[0], 2000.0);
}

TEST(FieldTable, ParameterVectorGetsWhatItSetsAndRefusesMixedAxes) {
  const ParameterVector p({"controller.kd.position", "controller.eta.attitude", "body.mass"});
  Scenario s = paper_scenario();
  EXPECT_EQ(p.get(s), (std::vector<double>{2000.0, 1.0, 10.0}));
  p.set(s, {321.0, 0.25, 12.0});
  EXPECT_EQ(p.get(s), (std::vector<double>{321.0, 0.25, 12.0}));
  EXPECT_EQ(s.body.mass, 12.0);
  EXPECT_THROW(p.set(s, {1.0}), std::invalid_argument);
  s.controller.kd[1] = 7.0;  // kd.position now differs between x and y
  EXPECT_THROW(p.get(s), std::invalid_argument);
  EXPECT_THROW(ParameterVector({"controller.kind"}), std::invalid_argument);
}

TEST(FieldTable, RecordsNameEveryParameterOnceWithTheStudySpellingOfEnums) {
  Scenario s = paper_scenario();
  s.controller.kind = ControllerKind::robust;
  s.controller.realisation = SwitchRealisation::sampled;
  std::set<std::string> names;
  for (const ParameterRecord& r : parameter_records({"run-00000", 0, {}, s})) {
    EXPECT_TRUE(names.insert(r.group + "/" + r.name).second) << r.group << "/" << r.name;
    if (r.name == "kind") {
      EXPECT_EQ(r.text, "robust");
    }
    if (r.name == "realisation") {
      EXPECT_EQ(r.text, "sampled");
    }
  }
  EXPECT_TRUE(names.count("controller/adaptation_rate/force"));
  EXPECT_TRUE(names.count("geometry/rail_origin"));
}

template <class E>
void expect_one_to_one() {
  std::set<std::string_view> names;
  for (const auto& n : enum_names(E{})) {
    EXPECT_TRUE(names.insert(n.name).second) << n.name;
    EXPECT_EQ(enum_name(n.value), n.name);
    EXPECT_EQ(enum_value<E>(n.name), n.value);
  }
}

TEST(EnumNames, EachTableIsOneToOneAndAnUnnamedValueIsAnError) {
  expect_one_to_one<ControllerKind>();
  expect_one_to_one<SwitchRealisation>();
  expect_one_to_one<RobustBoundsSource>();
  expect_one_to_one<IntegratorMethod>();
  expect_one_to_one<LoadModel>();
  expect_one_to_one<ParameterLayout>();
  expect_one_to_one<ParameterGroup>();
  // A value past the table (what a third controller without a name would be) is not recorded
  // under another value's name.
  EXPECT_THROW(enum_name(static_cast<ControllerKind>(2)), std::logic_error);
  EXPECT_FALSE(enum_value<ControllerKind>("robust ").has_value());
}

TEST(FieldRanges, OutputIntervalBeyondTheHorizonIsRefusedAtTheInterval) {
  try {
    // (9e15 s, the interval of issue 10's report, is now out of the field's range itself:
    // test_hostile.cpp, FieldRanges.HorizonAndOutputIntervalAreBounded...)
    load_study_text(kHead + "[solver]\nhorizon = 10.0\n[output]\ninterval = 20.0\n", "t.toml");
    FAIL() << "expected a StudyError";
  } catch (const StudyError& e) {
    EXPECT_EQ(e.key(), "output.interval") << e.what();
    EXPECT_EQ(e.line(), 6) << e.what();
    EXPECT_NE(std::string(e.what()).find("must be <= solver.horizon (10 s)"), std::string::npos)
        << e.what();
  }
  EXPECT_NO_THROW(loaded("[output]\ninterval = 10.0\n"));
}

int run(const std::string& cmd, std::string& out) {
  const wiresim::testing::CliResult r = wiresim::testing::run_shell(cmd);
  out += r.out;
  return r.code;
}

TEST(KeysCommand, ListsUnitRangeDefaultAndSweepabilityFromTheFieldTable) {
  std::string out;
  ASSERT_EQ(run(std::string("'") + WIRESIM_BINARY + "' keys controller.kd", out), 0) << out;
  EXPECT_NE(out.find("controller.kd.position"), std::string::npos) << out;
  EXPECT_NE(out.find("N s/m"), std::string::npos) << out;
  EXPECT_NE(out.find(">= 0"), std::string::npos) << out;
  EXPECT_NE(out.find("2000.0"), std::string::npos) << out;
  EXPECT_EQ(out.find("controller.eta"), std::string::npos) << out;
  out.clear();
  ASSERT_EQ(run(std::string("'") + WIRESIM_BINARY + "' keys", out), 0);
  for (const FieldInfo& f : study_fields()) EXPECT_NE(out.find(f.key), std::string::npos) << f.key;
  // "study.name" cannot be swept; "body.mass" can.
  EXPECT_NE(out.find("study.name"), std::string::npos);
  out.clear();
  EXPECT_EQ(run(std::string("'") + WIRESIM_BINARY + "' keys contrller", out), 2);
  EXPECT_NE(out.find("did you mean 'controller'"), std::string::npos) << out;
}

// The tuning file's keys are declared with the study keys' builder (tune_fields): each once,
// none a study key or sweepable, the tables' key lists the tuner checks against
// (tune_table_keys), and `wiresim keys tune` lists them with unit and default.
TEST(Fields, TuneKeysAreDeclaredOnceAndListedByKeysTune) {
  std::set<std::string> study, tune;
  for (const FieldInfo& f : study_fields()) study.insert(f.key);
  for (const FieldInfo& f : tune_fields()) {
    EXPECT_TRUE(tune.insert(f.key).second) << f.key;
    EXPECT_FALSE(study.count(f.key)) << f.key;
    EXPECT_FALSE(f.sweepable) << f.key;
    EXPECT_TRUE(f.key == "tune" || f.key.rfind("tune.", 0) == 0) << f.key;
  }
  EXPECT_EQ(tune_table_keys(""), (std::vector<std::string>{"tune"}));
  const std::vector<std::string> objective = tune_table_keys("tune.objective");
  EXPECT_EQ(objective.size(), 11u);
  for (const char* k : {"kind", "sample_interval", "tension_min", "failure_penalty",
                        "stability_weight", "stability_margin"})
    EXPECT_NE(std::find(objective.begin(), objective.end(), k), objective.end()) << k;
  EXPECT_EQ(tune_table_keys("tune.variable"),
            (std::vector<std::string>{"key", "lower", "upper", "log", "start", "reference"}));
  const std::vector<std::string> top = tune_table_keys("tune");
  for (const char* k : {"name", "study", "validation", "rtol", "gradient", "variable", "objective"})
    EXPECT_NE(std::find(top.begin(), top.end(), k), top.end()) << k;
  EXPECT_EQ(tune_fields("tune.rtol").at(0).default_value, "1e-10");
  EXPECT_TRUE(tune_fields("tune.variable.key").at(0).required);

  std::string out;
  ASSERT_EQ(run(std::string("'") + WIRESIM_BINARY + "' keys tune", out), 0) << out;
  for (const std::string& k : tune) EXPECT_NE(out.find(k), std::string::npos) << k;
  EXPECT_NE(out.find("sample_interval"), std::string::npos) << out;
  out.clear();
  ASSERT_EQ(run(std::string("'") + WIRESIM_BINARY + "' keys tune.objective", out), 0) << out;
  EXPECT_EQ(out.find("tune.rtol"), std::string::npos) << out;
  EXPECT_NE(out.find("tune.objective.tension_weight"), std::string::npos) << out;
  EXPECT_NE(out.find("1/N"), std::string::npos) << out;
}

}  // namespace
}  // namespace wiresim
