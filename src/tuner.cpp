// Offline gain tuning with Ceres Solver (tuner.hpp, docs/tuning.md).
//
//   1. load_tune: the tuning file (toml++) -> TuneSpec; the training and validation studies are
//      ordinary study files (load_study); the start values are checked by resolving every run.
//   2. resolve_runs: gains -> scenarios, by setting the gains (and the tuning rtol) on each
//      resolved run through the field table (fields.hpp: set_field, ParameterVector), so a tuned
//      value is validated and applied by exactly the code that reads the fragment.
//   3. tune: one Ceres residual block per training run: a DynamicNumericDiffCostFunction
//      (CENTRAL) around simulate() (tune.gradient = "central"), or an analytic cost function
//      whose Jacobian comes from CVODES forward sensitivities (simulate_sensitivities,
//      "sensitivities"); bounds on x; Solver::Options::num_threads.
#include "wiresim/tuner.hpp"

#include <ceres/ceres.h>
#include <toml++/toml.h>

#include <algorithm>
#include <atomic>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <mutex>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string_view>

#include "wiresim/elastic_plant.hpp"
#include "wiresim/fields.hpp"
#include "wiresim/results_file.hpp"
#include "wiresim/simulation.hpp"
#include "wiresim/simulator.hpp"
#include "wiresim/version.hpp"

namespace wiresim {

namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

/// How often the start's objective and gradients are timed for the report's cost of one
/// gradient (the least time of each is kept: one timing on a shared machine is off by 10 %).
constexpr int kTimingRepeats = 3;

/// The process's CPU time, every thread (s).
double cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

/// Runs f(k) for k = 0 .. repeats - 1 and keeps its least wall and CPU time (s).
template <class F>
void least_times(int repeats, F&& f, double& wall, double& cpu) {
  wall = cpu = std::numeric_limits<double>::infinity();
  for (int k = 0; k < repeats; ++k) {
    const auto t0 = Clock::now();
    const double c0 = cpu_seconds();
    f(k);
    wall = std::min(wall, seconds_since(t0));
    cpu = std::min(cpu, cpu_seconds() - c0);
  }
}

std::string float_text(double v) { return toml_float_text(v); }

std::string fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

std::string nearest(std::string_view key, const std::vector<std::string>& valid) {
  return nearest_key(key, valid);
}

// ---------------------------------------------------------------------------------------------
// The tuning file
// ---------------------------------------------------------------------------------------------

/// Error helpers bound to one tuning file.
struct Reader {
  std::string path;

  [[noreturn]] void fail(const toml::node* at, const std::string& key,
                         const std::string& what) const {
    int line = 0, col = 0;
    if (at) {
      line = static_cast<int>(at->source().begin.line);
      col = static_cast<int>(at->source().begin.column);
    }
    throw StudyError(path, line, col, key, what);
  }

  void check_keys(const toml::table& t, const std::string& at,
                  const std::vector<std::string>& valid) const {
    for (const auto& [k, node] : t) {
      const std::string key(k.str());
      if (std::find(valid.begin(), valid.end(), key) != valid.end()) continue;
      const std::string full = at.empty() ? key : at + "." + key;
      fail(&node, full,
           "unknown key '" + full + "'; did you mean '" + (at.empty() ? "" : at + ".") +
               nearest(key, valid) + "'?");
    }
  }

  double real(const toml::table& t, const std::string& at, const char* key, double fallback,
              bool allow_infinite = false) const {
    const toml::node* n = t.get(key);
    if (!n) return fallback;
    const std::string full = at + "." + key;
    double v = 0.0;
    if (const auto* f = n->as_floating_point())
      v = f->get();
    else if (const auto* i = n->as_integer())
      v = static_cast<double>(i->get());
    else
      fail(n, full, "expected a number");
    if (std::isnan(v) || (!allow_infinite && std::isinf(v)))
      fail(n, full, "must be finite, found " + float_text(v));
    return v;
  }

  bool flag(const toml::table& t, const std::string& at, const char* key, bool fallback) const {
    const toml::node* n = t.get(key);
    if (!n) return fallback;
    const auto* b = n->as_boolean();
    if (!b) fail(n, at + "." + key, "expected true or false");
    return b->get();
  }

  std::optional<std::string> text(const toml::table& t, const std::string& at,
                                  const char* key) const {
    const toml::node* n = t.get(key);
    if (!n) return std::nullopt;
    const auto* s = n->as_string();
    if (!s) fail(n, at + "." + key, "expected a string");
    if (s->get().empty()) fail(n, at + "." + key, "must not be empty");
    return s->get();
  }

  const toml::node* node(const toml::table& t, const char* key) const { return t.get(key); }
};

fs::path relative_to(const std::string& file, const std::string& name) {
  const fs::path p(name);
  if (p.is_absolute()) return p;
  return fs::path(file).parent_path() / p;
}

std::vector<double> encode(const std::vector<TuneVariable>& vars, const std::vector<double>& g) {
  std::vector<double> x(g.size());
  for (std::size_t i = 0; i < g.size(); ++i) x[i] = vars[i].log ? std::log(g[i]) : g[i];
  return x;
}

std::vector<double> decode(const std::vector<TuneVariable>& vars, const double* x) {
  std::vector<double> g(vars.size());
  for (std::size_t i = 0; i < vars.size(); ++i) g[i] = vars[i].log ? std::exp(x[i]) : x[i];
  return g;
}

std::vector<double> starts(const TuneSpec& spec) {
  std::vector<double> v;
  for (const TuneVariable& var : spec.variables) v.push_back(var.start);
  return v;
}

}  // namespace

// Tunable keys are the field table's gains (fields.hpp): read with field_values, set with
// set_field, exactly as the loader reads and checks them.
const std::vector<std::string>& tunable_keys() {
  static const std::vector<std::string> keys = [] {
    std::vector<std::string> k;
    for (const FieldInfo& f : study_fields())
      if (f.gain) k.push_back(f.key);
    return k;
  }();
  return keys;
}

double gain_of(const Scenario& scenario, const std::string& key) {
  const std::vector<std::string>& valid = tunable_keys();
  if (std::find(valid.begin(), valid.end(), key) == valid.end())
    throw std::invalid_argument("'" + key + "' is not a tunable gain");
  try {
    return ParameterVector({key}).get(scenario)[0];
  } catch (const std::invalid_argument&) {
    throw std::invalid_argument("'" + key +
                                "' differs between the axes it covers; give the "
                                "variable a 'start'");
  }
}

ParameterVector TuneSpec::parameters() const {
  std::vector<std::string> keys;
  for (const TuneVariable& v : variables) keys.push_back(v.key);
  return ParameterVector(std::move(keys));
}

std::vector<RunSpec> resolve_runs(const Study& study, const std::vector<TuneVariable>& variables,
                                  const std::vector<double>& values, double rtol) {
  std::vector<std::string> keys;
  for (const TuneVariable& v : variables) keys.push_back(v.key);
  // A key the study sweeps cannot also be a decision variable (nor the tuning tolerance):
  // the tuned value would silently replace the swept ones.
  keys.push_back("solver.rtol");
  keys.push_back("solver.atol");
  const auto covers = [](const std::string& a, const std::string& b) {
    return b.compare(0, a.size(), a) == 0 && (b.size() == a.size() || b[a.size()] == '.');
  };
  for (const std::string& k : keys)
    for (const std::string& swept : study.swept_keys)
      if (covers(k, swept) || covers(swept, k))
        throw StudyError(study.path, study.line_of(swept), 0, swept,
                         "'" + swept + "' is swept by the study and set by the tuner ('" + k +
                             "'): a tuned key or solver.rtol/atol cannot be swept");
  keys.resize(keys.size() - 2);
  const ParameterVector parameters(std::move(keys));
  std::vector<RunSpec> runs = study.runs;
  for (RunSpec& run : runs) {
    parameters.set(run.scenario, values);
    set_field(run.scenario, "solver.rtol", rtol);
    set_field(run.scenario, "solver.atol", rtol * 1e-3);
  }
  return runs;
}

TuneSpec load_tune(const std::string& path) {
  std::string text;
  try {
    text = read_study_text(path);
  } catch (const StudyError&) {
    throw StudyError(path, 0, 0, "", "cannot read the tuning file");
  }
  return load_tune_text(text, path);
}

TuneSpec load_tune_text(const std::string& text, const std::string& path) {
  const Reader rd{path};
  toml::table root;
  try {
    root = toml::parse(std::string_view(text), std::string_view(path));
  } catch (const toml::parse_error& e) {
    throw StudyError(path, static_cast<int>(e.source().begin.line),
                     static_cast<int>(e.source().begin.column), "", std::string(e.description()));
  }
  // The keys of each table are the field table's (fields.hpp, tune_table_keys).
  rd.check_keys(root, "", tune_table_keys(""));
  const toml::table* tune = root["tune"].as_table();
  if (!tune) {
    if (const toml::node* n = root.get("tune")) rd.fail(n, "tune", "expected a table [tune]");
    throw StudyError(path, 1, 0, "tune", "missing table [tune]");
  }
  rd.check_keys(*tune, "tune", tune_table_keys("tune"));
  const auto missing = [&](const char* key, const std::string& why) {
    throw StudyError(path, static_cast<int>(tune->source().begin.line), 0,
                     std::string("tune.") + key, "missing required key" + why);
  };

  TuneSpec spec;
  spec.path = path;
  spec.text = text;
  const auto name = rd.text(*tune, "tune", "name");
  if (!name) missing("name", "");
  spec.name = *name;
  rd.text(*tune, "tune", "description");

  spec.rtol = rd.real(*tune, "tune", "rtol", spec.rtol);
  if (!(spec.rtol > 0 && spec.rtol <= 1e-2))
    rd.fail(tune->get("rtol"), "tune.rtol", "must be in (0, 1e-2], found " + float_text(spec.rtol));
  spec.relative_step = rd.real(*tune, "tune", "relative_step", spec.relative_step);
  spec.check_step = rd.real(*tune, "tune", "check_step", spec.check_step);
  for (const char* k : {"relative_step", "check_step"}) {
    const double v = std::string(k) == "relative_step" ? spec.relative_step : spec.check_step;
    if (!(v > 0 && v < 1))
      rd.fail(tune->get(k), std::string("tune.") + k, "must be in (0, 1), found " + float_text(v));
  }
  spec.function_tolerance = rd.real(*tune, "tune", "function_tolerance", spec.function_tolerance);
  if (!(spec.function_tolerance > 0))
    rd.fail(tune->get("function_tolerance"), "tune.function_tolerance", "must be > 0");
  spec.gradient_tolerance = rd.real(*tune, "tune", "gradient_tolerance", spec.gradient_tolerance);
  if (!(spec.gradient_tolerance > 0))
    rd.fail(tune->get("gradient_tolerance"), "tune.gradient_tolerance", "must be > 0");
  spec.parameter_tolerance =
      rd.real(*tune, "tune", "parameter_tolerance", spec.parameter_tolerance);
  if (!(spec.parameter_tolerance > 0))
    rd.fail(tune->get("parameter_tolerance"), "tune.parameter_tolerance", "must be > 0");
  spec.initial_trust_region_radius =
      rd.real(*tune, "tune", "initial_trust_region_radius", spec.initial_trust_region_radius);
  if (!(spec.initial_trust_region_radius > 0))
    rd.fail(tune->get("initial_trust_region_radius"), "tune.initial_trust_region_radius",
            "must be > 0, found " + float_text(spec.initial_trust_region_radius));
  spec.bounds_line_search = rd.flag(*tune, "tune", "bounds_line_search", spec.bounds_line_search);
  spec.sensitivity_error_control =
      rd.flag(*tune, "tune", "sensitivity_error_control", spec.sensitivity_error_control);
  if (const auto g = rd.text(*tune, "tune", "gradient")) {
    if (*g == "central")
      spec.gradient = TuneGradient::central;
    else if (*g == "sensitivities")
      spec.gradient = TuneGradient::sensitivities;
    else
      rd.fail(tune->get("gradient"), "tune.gradient",
              "expected \"central\" or \"sensitivities\", found \"" + *g + "\"; did you mean \"" +
                  nearest(*g, {"central", "sensitivities"}) + "\"?");
  }
  if (const toml::node* n = tune->get("max_iterations")) {
    const auto* i = n->as_integer();
    if (!i || i->get() < 0 || i->get() > 10000)
      rd.fail(n, "tune.max_iterations", "expected an integer in [0, 10000]");
    spec.max_iterations = static_cast<int>(i->get());
  }
  spec.output =
      relative_to(path, rd.text(*tune, "tune", "output").value_or(spec.name + "_gains.toml"))
          .string();
  if (const auto r = rd.text(*tune, "tune", "results"))
    spec.results = relative_to(path, *r).string();

  // The objective.
  TuneObjective& ob = spec.objective;
  if (const toml::node* n = tune->get("objective")) {
    const toml::table* o = n->as_table();
    if (!o) rd.fail(n, "tune.objective", "expected a table [tune.objective]");
    const std::string at = "tune.objective";
    rd.check_keys(*o, at, tune_table_keys(at));
    if (const auto k = rd.text(*o, at, "kind")) {
      if (*k == "tracking")
        ob.kind = ObjectiveKind::tracking;
      else if (*k == "trajectory")
        ob.kind = ObjectiveKind::trajectory;
      else
        rd.fail(o->get("kind"), at + ".kind",
                "expected \"tracking\" or \"trajectory\", found \"" + *k + "\"; did you mean \"" +
                    nearest(*k, {"tracking", "trajectory"}) + "\"?");
    }
    ob.position_weight = rd.real(*o, at, "position_weight", ob.position_weight);
    ob.attitude_weight = rd.real(*o, at, "attitude_weight", ob.attitude_weight);
    ob.sample_interval = rd.real(*o, at, "sample_interval", ob.sample_interval);
    ob.tension_max = rd.real(*o, at, "tension_max", ob.tension_max, true);
    ob.tension_min = rd.real(*o, at, "tension_min", ob.tension_min, true);
    ob.tension_weight = rd.real(*o, at, "tension_weight", ob.tension_weight);
    ob.effort_weight = rd.real(*o, at, "effort_weight", ob.effort_weight);
    ob.failure_penalty = rd.real(*o, at, "failure_penalty", ob.failure_penalty);
    ob.stability_weight = rd.real(*o, at, "stability_weight", ob.stability_weight);
    ob.stability_margin = rd.real(*o, at, "stability_margin", ob.stability_margin);
    for (const char* k : {"stability_weight", "stability_margin"})
      if (rd.real(*o, at, k, 0.0) < 0) rd.fail(o->get(k), at + "." + k, "must be >= 0");
    if (ob.stability_weight > 0 && ob.kind == ObjectiveKind::trajectory)
      rd.fail(o->get("stability_weight"), at + ".stability_weight",
              "the stability penalty belongs to the tracking objective");
    for (const char* k : {"position_weight", "attitude_weight", "tension_weight", "effort_weight"})
      if (rd.real(*o, at, k, 0.0) < 0) rd.fail(o->get(k), at + "." + k, "must be >= 0");
    if (!(ob.sample_interval > 0))
      rd.fail(o->get("sample_interval"), at + ".sample_interval", "must be > 0");
    if (!(ob.failure_penalty > 0))
      rd.fail(o->get("failure_penalty"), at + ".failure_penalty", "must be > 0");
    if (!(ob.tension_min < ob.tension_max))
      rd.fail(o->get("tension_min"), at + ".tension_min",
              "must be < tension_max (" + float_text(ob.tension_max) + "), found " +
                  float_text(ob.tension_min));
  }

  // The training and validation studies.
  const auto study_of = [&](const char* key) {
    const auto file = rd.text(*tune, "tune", key);
    if (!file)
      missing(key, std::string(": a study file whose runs are the ") +
                       (std::string(key) == "study" ? "training" : "validation") + " scenarios");
    return load_study(relative_to(path, *file).string());
  };
  spec.training = study_of("study");
  spec.validation = study_of("validation");
  if (spec.training.runs.empty())
    rd.fail(tune->get("study"), "tune.study", "the training set is empty");
  if (spec.validation.runs.empty())
    rd.fail(tune->get("validation"), "tune.validation", "the validation set is empty");
  if (const auto file = rd.text(*tune, "tune", "sampled_validation")) {
    if (ob.kind == ObjectiveKind::trajectory)
      rd.fail(tune->get("sampled_validation"), "tune.sampled_validation",
              "a second validation set is for the tracking objective (a trajectory objective "
              "has no stored reference for it)");
    spec.sampled_validation = load_study(relative_to(path, *file).string());
    if (spec.sampled_validation.runs.empty())
      rd.fail(tune->get("sampled_validation"), "tune.sampled_validation",
              "the sampled validation set is empty");
  }

  // The decision variables.
  const toml::node* vnode = tune->get("variable");
  if (!vnode) missing("variable", ": at least one [[tune.variable]]");
  const toml::array* vars = vnode->as_array();
  if (!vars || !vars->is_array_of_tables())
    rd.fail(vnode, "tune.variable", "expected an array of tables ([[tune.variable]])");
  if (vars->empty()) rd.fail(vnode, "tune.variable", "is empty: name at least one gain");
  for (std::size_t i = 0; i < vars->size(); ++i) {
    const toml::table& v = *(*vars)[i].as_table();
    const std::string at = "tune.variable[" + std::to_string(i) + "]";
    rd.check_keys(v, at, tune_table_keys("tune.variable"));
    TuneVariable var;
    var.line = static_cast<int>(v.source().begin.line);
    const auto key = rd.text(v, at, "key");
    if (!key) rd.fail(&v, at + ".key", "missing required key");
    var.key = *key;
    const std::vector<std::string>& valid = tunable_keys();
    if (std::find(valid.begin(), valid.end(), var.key) == valid.end())
      rd.fail(v.get("key"), at + ".key",
              "'" + var.key + "' names no tunable gain; did you mean '" + nearest(var.key, valid) +
                  "'? (tunable: controller.{lambda,kd,eta,boundary_layer}[.position|.attitude], "
                  "controller.adaptation_rate.{mass,force,torque,inertia})");
    for (const TuneVariable& other : spec.variables)
      if (other.key == var.key)
        rd.fail(v.get("key"), at + ".key", "'" + var.key + "' is tuned twice");
    if (!v.get("lower")) rd.fail(&v, at + ".lower", "missing required key");
    if (!v.get("upper")) rd.fail(&v, at + ".upper", "missing required key");
    var.lower = rd.real(v, at, "lower", 0.0);
    var.upper = rd.real(v, at, "upper", 0.0);
    if (!(var.lower < var.upper))
      rd.fail(v.get("upper"), at + ".upper",
              "the bounds are inverted or empty: lower " + float_text(var.lower) +
                  " must be < upper " + float_text(var.upper));
    var.log = rd.flag(v, at, "log", var.log);
    if (var.log && !(var.lower > 0))
      rd.fail(v.get("lower"), at + ".lower",
              "a log variable needs lower > 0, found " + float_text(var.lower));
    if (v.get("start")) {
      var.start = rd.real(v, at, "start", 0.0);
    } else {
      try {
        var.start = gain_of(spec.training.base, var.key);
      } catch (const std::invalid_argument& e) {
        rd.fail(v.get("key"), at + ".key", e.what());
      }
    }
    if (!(var.start >= var.lower && var.start <= var.upper))
      rd.fail(v.get("start") ? v.get("start") : v.get("key"),
              at + (v.get("start") ? ".start" : ".key"),
              "the start value " + float_text(var.start) + " is outside [" + float_text(var.lower) +
                  ", " + float_text(var.upper) + "]");
    if (v.get("reference")) {
      if (ob.kind != ObjectiveKind::trajectory)
        rd.fail(v.get("reference"), at + ".reference",
                "a reference gain needs tune.objective.kind = \"trajectory\"");
      var.reference = rd.real(v, at, "reference", 0.0);
    } else if (ob.kind == ObjectiveKind::trajectory) {
      rd.fail(&v, at + ".reference",
              "missing required key: a trajectory objective needs every variable's reference "
              "gain (the reference trajectory is simulated with it)");
    }
    spec.variables.push_back(var);
  }

  // Every run must resolve at the start values and store what the objective samples.
  for (const Study* st : {&spec.training, &spec.validation, &spec.sampled_validation}) {
    if (st->runs.empty()) continue;  // no sampled validation set
    const char* name = st == &spec.training     ? "study"
                       : st == &spec.validation ? "validation"
                                                : "sampled_validation";
    const std::string key = std::string("tune.") + name;
    std::vector<RunSpec> runs;
    try {
      runs = resolve_runs(*st, spec.variables, starts(spec), spec.rtol);
    } catch (const StudyError& e) {
      rd.fail(tune->get(name), key,
              std::string("setting the decision variables in this study fails: ") + e.what());
    }
    for (const RunSpec& r : runs) {
      const double ratio = ob.sample_interval / r.scenario.output.interval;
      if (std::abs(ratio - std::round(ratio)) > 1e-9 || std::round(ratio) < 1)
        rd.fail(tune->get("objective"), "tune.objective.sample_interval",
                "must be a multiple of output.interval (" + float_text(r.scenario.output.interval) +
                    " s in " + st->path + ", " + r.id + "), found " +
                    float_text(ob.sample_interval));
    }
  }
  // Exact gradients need a smooth realisation in every training run. (The stability penalty
  // is differenced by itself: stability_jacobian_row.)
  if (spec.gradient == TuneGradient::sensitivities)
    for (const RunSpec& r : spec.training.runs) {
      const std::string why = sensitivity_refusal(r.scenario);
      if (!why.empty())
        rd.fail(tune->get("gradient"), "tune.gradient",
                "\"sensitivities\" needs a differentiable run, but run " + r.id + " of " +
                    spec.training.path + " " + why + "; use gradient = \"central\"");
    }

  // The stored reference trajectories of a trajectory objective: every run simulated with
  // the variables at their reference gains, q sampled on the objective's grid.
  if (ob.kind == ObjectiveKind::trajectory) {
    std::vector<double> refs;
    for (const TuneVariable& v : spec.variables) refs.push_back(v.reference);
    for (const Study* st : {&spec.training, &spec.validation}) {
      std::vector<RunSpec> runs;
      try {
        runs = resolve_runs(*st, spec.variables, refs, spec.rtol);
      } catch (const StudyError& e) {
        rd.fail(tune->get("variable"), "tune.variable",
                std::string("setting the reference gains fails: ") + e.what());
      }
      auto& out = st == &spec.training ? spec.training_reference : spec.validation_reference;
      out.resize(runs.size());
      for (std::size_t i = 0; i < runs.size(); ++i) {
        RunOptions opt;
        opt.id = runs[i].id;
        opt.record_series = true;
        const RunResult res = simulate(runs[i].scenario, opt);
        if (res.summary.status != RunStatus::ok)
          rd.fail(tune->get("objective"), "tune.objective.kind",
                  "the reference run " + runs[i].id + " of " + st->path +
                      " fails at the "
                      "reference gains (" +
                      to_string(res.summary.status) + ": " + res.summary.message + ")");
        out[i] = sampled_pose(runs[i].scenario, res, ob);
      }
    }
  }
  if (spec.results.empty()) spec.results = "results/" + spec.name + "_tune.h5";
  return spec;
}

// ---------------------------------------------------------------------------------------------
// The objective
// ---------------------------------------------------------------------------------------------

namespace {
constexpr int kPerSample = 6;  // |e_x|, |e_th|, three tension hinges, effort

int sample_count(const Scenario& s, const TuneObjective& ob) {
  return static_cast<int>(std::floor(s.solver.horizon / ob.sample_interval + 1e-9)) + 1;
}
}  // namespace

int residual_count(const Scenario& scenario, const TuneObjective& objective) {
  return kPerSample * sample_count(scenario, objective) + (objective.stability_weight > 0 ? 1 : 0);
}

namespace {
// The stability residual of a scenario with its gains set: w max(0, max Re(eig) + margin) of
// the closed loop at t = 0 on the elastic plant (its max Re(eig) in *max_real), 0 elsewhere.
double stability_hinge(const TuneObjective& ob, const Scenario& s, double* max_real = nullptr) {
  if (s.plant.kind != PlantKind::elastic) return 0.0;
  const double e = elastic_stability_at_start(s).max_real_servos;
  if (max_real) *max_real = e;
  return ob.stability_weight * std::max(0.0, e + ob.stability_margin);
}
}  // namespace

ScenarioScore score_run(const Scenario& scenario, const RunResult& result, const TuneObjective& ob,
                        double* residuals, const std::vector<double>* reference,
                        const SensitivityResult* sens, double* jacobian) {
  ScenarioScore sc;
  sc.id = result.summary.id;
  sc.status = result.summary.status;
  sc.message = result.summary.message;
  sc.wall_time = result.summary.wall_time;
  sc.run_rms_position = result.summary.metrics.rms_position;
  sc.run_rms_attitude = result.summary.metrics.rms_attitude;
  const int n = sample_count(scenario, ob);
  const int m = residual_count(scenario, ob);
  const int np = sens ? sens->n() : 0;
  if (jacobian) std::fill(jacobian, jacobian + static_cast<std::size_t>(m) * np, 0.0);
  const bool trajectory = ob.kind == ObjectiveKind::trajectory;
  const long stride = std::lround(ob.sample_interval / scenario.output.interval);
  const std::size_t last = static_cast<std::size_t>((n - 1) * stride);
  const Channel* e = result.find("e");
  const Channel* ten = result.find("tension");
  const Channel* q = result.find("q");
  bool complete = e && ten && e->samples() > last && ten->samples() > last;
  if (trajectory) {
    if (!reference || reference->size() != static_cast<std::size_t>(6 * n))
      throw std::invalid_argument("score_run: a trajectory objective needs its reference poses");
    complete = complete && q && q->samples() > last;
  }
  if (jacobian && sens) complete = complete && sens->t.size() > last;
  if (sc.status != RunStatus::ok || !complete) {
    if (sc.status == RunStatus::ok) {
      sc.status = RunStatus::invalid;
      sc.message = "the run did not store the 'e', 'q' and 'tension' channels on the sample grid";
    }
    const double r = ob.failure_penalty / std::sqrt(static_cast<double>(m));
    if (residuals) std::fill(residuals, residuals + m, r);
    sc.cost = sc.penalty_cost = 0.5 * ob.failure_penalty * ob.failure_penalty;
    return sc;
  }
  const double scale = 1.0 / std::sqrt(static_cast<double>(n));
  double sp = 0.0, sa = 0.0, cost = 0.0, pen = 0.0;
  sc.max_tension = -1e300;
  sc.min_tension = 1e300;
  for (int k = 0; k < n; ++k) {
    const std::size_t ks = static_cast<std::size_t>(k * stride);
    const double* ek = e->data.data() + ks * 6;
    const double* tk = ten->data.data() + ks * 3;
    const double ex = std::sqrt(ek[0] * ek[0] + ek[1] * ek[1] + ek[2] * ek[2]);
    const double eth = std::sqrt(ek[3] * ek[3] + ek[4] * ek[4] + ek[5] * ek[5]);
    double r[kPerSample];
    // dr/dp_j = sum over i of a[i] dq_i/dp_j + sum over i of b[i] dt_i/dp_j per residual:
    // the chain rule through the norms and hinges (de/dp = dq/dp: q_d does not depend on p).
    double a[kPerSample][6] = {}, b[kPerSample][3] = {};
    double t2 = 0.0;
    for (int i = 0; i < 3; ++i) {
      sc.max_tension = std::max(sc.max_tension, tk[i]);
      sc.min_tension = std::min(sc.min_tension, tk[i]);
      t2 += tk[i] * tk[i];
    }
    if (trajectory) {
      const double* qk = q->data.data() + ks * 6;
      const double* rk = reference->data() + static_cast<std::size_t>(k) * 6;
      for (int i = 0; i < 6; ++i) {
        const double w = (i < 3 ? ob.position_weight : ob.attitude_weight) * scale;
        r[i] = w * (qk[i] - rk[i]);
        a[i][i] = w;
      }
    } else {
      r[0] = ob.position_weight * ex * scale;
      r[1] = ob.attitude_weight * eth * scale;
      for (int i = 0; i < 3; ++i) {
        if (ex > 0) a[0][i] = ob.position_weight * scale * ek[i] / ex;
        if (eth > 0) a[1][3 + i] = ob.attitude_weight * scale * ek[3 + i] / eth;
      }
      const double tn = std::sqrt(t2);
      for (int i = 0; i < 3; ++i) {
        const double t = tk[i];
        const bool over_on = std::isfinite(ob.tension_max) && t > ob.tension_max;
        const bool under_on = std::isfinite(ob.tension_min) && t < ob.tension_min;
        const double over = over_on ? t - ob.tension_max : 0.0;
        const double under = under_on ? ob.tension_min - t : 0.0;
        r[2 + i] = ob.tension_weight * (over + under) * scale;
        b[2 + i][i] = ob.tension_weight * scale * ((over_on ? 1.0 : 0.0) - (under_on ? 1.0 : 0.0));
        if (tn > 0) b[5][i] = ob.effort_weight * scale * t / tn;
      }
      r[5] = ob.effort_weight * tn * scale;
    }
    sp += ex * ex;
    sa += eth * eth;
    for (int i = 0; i < kPerSample; ++i) {
      cost += 0.5 * r[i] * r[i];
      if (i >= 2 && !trajectory) pen += 0.5 * r[i] * r[i];
    }
    if (residuals) std::copy(r, r + kPerSample, residuals + k * kPerSample);
    if (jacobian)
      for (int row = 0; row < kPerSample; ++row)
        for (int j = 0; j < np; ++j) {
          double d = 0.0;
          for (int i = 0; i < 6; ++i) d += a[row][i] * sens->pose(ks, j, i);
          for (int i = 0; i < 3; ++i) d += b[row][i] * sens->tension(ks, j, i);
          jacobian[static_cast<std::size_t>(k * kPerSample + row) * np + j] = d;
        }
  }
  if (ob.stability_weight > 0) {
    // The last residual: the closed loop at t = 0 (elastic plant; 0 on the ideal one).
    const double r = stability_hinge(ob, scenario, &sc.max_real_at_start);
    if (residuals) residuals[m - 1] = r;
    cost += 0.5 * r * r;
    pen += 0.5 * r * r;
  }
  sc.rms_position = std::sqrt(sp / n);
  sc.rms_attitude = std::sqrt(sa / n);
  sc.cost = cost;
  sc.penalty_cost = pen;
  return sc;
}

std::vector<double> sampled_pose(const Scenario& scenario, const RunResult& result,
                                 const TuneObjective& ob) {
  const int n = sample_count(scenario, ob);
  const long stride = std::lround(ob.sample_interval / scenario.output.interval);
  const Channel* q = result.find("q");
  if (!q || q->samples() <= static_cast<std::size_t>((n - 1) * stride))
    throw std::invalid_argument("the run did not store 'q' on the objective's sample grid");
  std::vector<double> out(static_cast<std::size_t>(6 * n));
  for (int k = 0; k < n; ++k)
    std::copy_n(q->data.data() + static_cast<std::size_t>(k * stride) * 6, 6, out.data() + 6 * k);
  return out;
}

std::string sensitivity_refusal(const Scenario& s) {
  if (s.controller.realisation == SwitchRealisation::sampled)
    return s.controller.sample_switching == SampleSwitching::boundary_layer
               ? "uses the sampled-data controller (held commands; with sat(s_k / phi) the run "
                 "is differentiable, but sensitivities through the controller samples are not "
                 "implemented)"
               : "uses the sampled-data controller (sgn(s_k) at each sample and held commands: "
                 "the run is a staircase in the gains, not differentiable)";
  if (s.controller.kind == ControllerKind::robust &&
      s.controller.realisation != SwitchRealisation::boundary_layer)
    return "uses the exact sgn (Filippov sliding: not differentiable in the gains); the "
           "boundary-layer realisation is";
  return "";
}

namespace {

// Counts `n` more of `what` in a list of (reason, count), first seen first.
template <class Count>
void count_reason(std::vector<std::pair<std::string, Count>>& seen, const std::string& what,
                  Count n) {
  for (auto& [w, c] : seen)
    if (w == what) return void(c += n);
  seen.emplace_back(what, n);
}

// Counts of named reasons, in the order first seen ("a, b x2, c").
struct Reasons {
  std::vector<std::pair<std::string, int>> seen;
  void add(const std::string& what) { count_reason(seen, what, 1); }
  std::string text() const {
    std::string why;
    for (const auto& [w, n] : seen) {
      if (!why.empty()) why += ", ";
      why += w + (n > 1 ? " x" + std::to_string(n) : "");
    }
    return why;
  }
};

// What the elastic sensitivities are validated through (tests/test_sensitivities.cpp,
// ElasticPlant/* and ElasticCommandPoles; tests/test_tuner.cpp), by settings:
//  - always: roots of a command's unrealisable witness where lambda_i* leaves or re-enters the
//    travel (the clamp, f continuous: TunerSensitivities.ElasticAdaptiveJacobian..., with the
//    tuner's settings);
//  - with the sensitivities in CVODES' error test (tune.sensitivity_error_control = true, the
//    engine's default): slack <-> taut roots (elastic_slack_taut_adaptive,
//    elastic_slack_taut_boundary_layer) and command poles, i.e. roots of a command's clip
//    witness and a command along its rail (elastic_boundary_layer, ElasticCommandPoles). Without
//    error control (the tuner's default) the slack release is not validated (its test,
//    ..._staggered_no_errcon, is DISABLED: the uncontrolled error depends on the step sequence)
//    and no pole passage was tested.
//    With error control also a trolley's arrival at its rail end (a state reset: roots of
//    `trolley i min|max`, elastic_rail_stop_*); without it that is untested.
//  - never: the other trolley witnesses (speed and acceleration limits, leaving a stop), a
//    winch winding in.
// What a run's summary shows (a plain run's too): arrivals, commands along their rail.
void summary_reasons(const RunSummary& sum, bool error_control, Reasons& r) {
  if (error_control) return;
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < sum.rig.arrivals[i]; ++k)
      r.add("trolley " + std::to_string(i + 1) + " arrival at its rail end (a state reset)");
  for (const Event& e : sum.events)
    if (e.kind == EventKind::unrealisable && std::isnan(e.value))
      r.add("command " + std::to_string(e.index + 1) + " along its rail (a command pole)");
  if (sum.stats.recorded_events > static_cast<long>(sum.events.size()))
    r.add("an event log cut at " + std::to_string(sum.events.size()) +
          " events (RunOptions::max_recorded_events: a command pole could not be ruled out)");
}

std::string plain_run_unvalidated(const Scenario& s, const RunSummary& sum, bool error_control) {
  if (s.plant.kind != PlantKind::elastic) return "";
  Reasons r;
  summary_reasons(sum, error_control, r);
  // a plain run has no witness roots to show, but its event log has the slack <-> taut changes
  if (!error_control)
    for (const Event& e : sum.events)
      if (e.kind == EventKind::slack || e.kind == EventKind::taut)
        r.add("wire " + std::to_string(e.index + 1) + " " +
              (e.kind == EventKind::slack ? "taut -> slack" : "slack -> taut") +
              " (in the plain run before)");
  return r.text();
}

}  // namespace

std::string sensitivity_unvalidated(const Scenario& s, const SensitivityResult& sens) {
  if (s.plant.kind != PlantKind::elastic) return "";
  const bool errcon = sens.settings.error_control;
  const auto validated = [&](std::string_view w) {
    if (w.starts_with("command ") && w.ends_with(" unrealisable")) return true;
    if (!errcon) return false;
    return (w.starts_with("wire ") && (w.ends_with(" stretch") || w.ends_with(" force"))) ||
           (w.starts_with("command ") && w.ends_with(" clipped")) ||
           (w.starts_with("trolley ") && (w.ends_with(" min") || w.ends_with(" max")));
  };
  Reasons r;
  summary_reasons(sens.run.summary, errcon, r);
  for (const SensitivityResult::Event& e : sens.events)
    if (!validated(e.witness)) r.add("root of '" + e.witness + "'");
  return r.text();
}

double total_cost(const std::vector<ScenarioScore>& scores) {
  double c = 0.0;
  for (const ScenarioScore& s : scores) c += s.cost;
  return c;
}

std::vector<ScenarioScore> evaluate(const TuneSpec& spec, const Study& study,
                                    const std::vector<double>& values, int threads) {
  const std::vector<RunSpec> runs = resolve_runs(study, spec.variables, values, spec.rtol);
  std::vector<ScenarioScore> out(runs.size());
  const int n = static_cast<int>(runs.size());
  const std::vector<std::vector<double>>* refs = nullptr;
  if (spec.objective.kind == ObjectiveKind::trajectory) {
    refs = &study == &spec.training     ? &spec.training_reference
           : &study == &spec.validation ? &spec.validation_reference
                                        : nullptr;
    if (!refs || refs->size() != runs.size())
      throw std::invalid_argument("evaluate: no stored reference trajectories for " + study.path);
  }
#pragma omp parallel for schedule(dynamic) num_threads(std::max(1, threads))
  for (int i = 0; i < n; ++i) {
    RunOptions opt;
    opt.id = runs[i].id;
    opt.record_series = true;
    try {
      const RunResult res = simulate(runs[i].scenario, opt);
      out[i] =
          score_run(runs[i].scenario, res, spec.objective, nullptr, refs ? &(*refs)[i] : nullptr);
    } catch (const std::exception& e) {
      RunResult failed;
      failed.summary.id = runs[i].id;
      failed.summary.status = RunStatus::invalid;
      failed.summary.message = e.what();
      out[i] = score_run(runs[i].scenario, failed, spec.objective, nullptr,
                         refs ? &(*refs)[i] : nullptr);
    }
  }
  return out;
}

double difference_step(const TuneVariable& v, double x, double step) {
  return v.log ? step
               : std::max(std::sqrt(std::numeric_limits<double>::epsilon()), step * std::abs(x));
}

// Central differences in the encoded variables x = encode(gains), each variable stepped by
// difference_step: f(gains', out) writes m values; column j of the row-major m x N `jacobian`
// is (f(x + delta_j e_j) - f(x - delta_j e_j)) / (2 delta_j).
template <class F>
void central_columns(const TuneSpec& spec, const std::vector<double>& gains, double step, int m,
                     F&& f, double* jacobian) {
  const int nv = static_cast<int>(spec.variables.size());
  const std::vector<double> x = encode(spec.variables, gains);
  std::vector<double> fp(static_cast<std::size_t>(m)), fm(static_cast<std::size_t>(m));
  for (int j = 0; j < nv; ++j) {
    const std::size_t jj = static_cast<std::size_t>(j);
    const double delta = difference_step(spec.variables[jj], x[jj], step);
    std::vector<double> xp = x, xm = x;
    xp[jj] += delta;
    xm[jj] -= delta;
    f(decode(spec.variables, xp.data()), fp.data());
    f(decode(spec.variables, xm.data()), fm.data());
    for (int i = 0; i < m; ++i)
      jacobian[static_cast<std::size_t>(i) * nv + j] =
          (fp[static_cast<std::size_t>(i)] - fm[static_cast<std::size_t>(i)]) / (2.0 * delta);
  }
}

void central_jacobian(const TuneSpec& spec, int run, const std::vector<double>& gains, double step,
                      double* jacobian) {
  const int m =
      residual_count(spec.training.runs.at(static_cast<std::size_t>(run)).scenario, spec.objective);
  central_columns(
      spec, gains, step, m,
      [&](const std::vector<double>& g, double* r) {
        residuals_and_jacobian(spec, run, g, r, nullptr);
      },
      jacobian);
}

std::vector<double> central_difference_gradient(const TuneSpec& spec,
                                                const std::vector<double>& values, double step,
                                                int threads) {
  const int nv = static_cast<int>(spec.variables.size());
  const int runs = static_cast<int>(spec.training.runs.size());
  std::vector<std::vector<double>> g(static_cast<std::size_t>(runs), std::vector<double>(nv));
#pragma omp parallel for schedule(dynamic) num_threads(std::max(1, threads))
  for (int r = 0; r < runs; ++r) {
    const int m =
        residual_count(spec.training.runs[static_cast<std::size_t>(r)].scenario, spec.objective);
    std::vector<double> res(static_cast<std::size_t>(m)),
        jac(static_cast<std::size_t>(m) * static_cast<std::size_t>(nv));
    residuals_and_jacobian(spec, r, values, res.data(), nullptr);
    central_jacobian(spec, r, values, step, jac.data());
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < nv; ++j)
        g[static_cast<std::size_t>(r)][static_cast<std::size_t>(j)] +=
            jac[static_cast<std::size_t>(i) * nv + j] * res[static_cast<std::size_t>(i)];
  }
  std::vector<double> out(static_cast<std::size_t>(nv), 0.0);
  for (int r = 0; r < runs; ++r)
    for (int j = 0; j < nv; ++j)
      out[static_cast<std::size_t>(j)] +=
          g[static_cast<std::size_t>(r)][static_cast<std::size_t>(j)];
  return out;
}

std::vector<double> stability_jacobian_row(const TuneSpec& spec, int run,
                                           const std::vector<double>& gains, double step) {
  const std::size_t nv = spec.variables.size();
  std::vector<double> row(nv, 0.0);
  if (!(spec.objective.stability_weight > 0) ||
      spec.training.runs.at(static_cast<std::size_t>(run)).scenario.plant.kind !=
          PlantKind::elastic)
    return row;
  // The run resolved once; each perturbation sets the gains in a copy (as resolve_runs does).
  const Scenario base = resolve_runs(spec.training, spec.variables, gains, spec.rtol)
                            .at(static_cast<std::size_t>(run))
                            .scenario;
  const ParameterVector parameters = spec.parameters();
  central_columns(
      spec, gains, step, 1,
      [&](const std::vector<double>& g, double* r) {
        Scenario s = base;
        parameters.set(s, g);
        r[0] = stability_hinge(spec.objective, s);
      },
      row.data());
  return row;
}

void JacobianFallbacks::add(const std::string& reason) {
  ++evaluations;
  if (reason.empty()) return;
  ++fallbacks;
  count_reason(reasons, reason, 1L);
}

void JacobianFallbacks::merge(const JacobianFallbacks& o) {
  evaluations += o.evaluations;
  fallbacks += o.fallbacks;
  for (const auto& [reason, count] : o.reasons) count_reason(reasons, reason, count);
}

ScenarioScore residuals_and_jacobian(const TuneSpec& spec, int run,
                                     const std::vector<double>& gains, double* residuals,
                                     double* jacobian, const PlainRunAtGains* known) {
  const std::vector<double>* ref = spec.objective.kind == ObjectiveKind::trajectory
                                       ? &spec.training_reference.at(static_cast<std::size_t>(run))
                                       : nullptr;
  const int nv = static_cast<int>(spec.variables.size());
  Scenario scenario = spec.training.runs[static_cast<std::size_t>(run)].scenario;
  std::string id = spec.training.runs[static_cast<std::size_t>(run)].id;
  if (known && known->residuals.size() !=
                   static_cast<std::size_t>(residual_count(scenario, spec.objective)))
    throw std::logic_error("residuals_and_jacobian: the known plain run has " +
                           std::to_string(known->residuals.size()) + " residuals, not " +
                           std::to_string(residual_count(scenario, spec.objective)));
  try {
    std::vector<RunSpec> runs = resolve_runs(spec.training, spec.variables, gains, spec.rtol);
    scenario = runs[static_cast<std::size_t>(run)].scenario;
    RunOptions opt;
    opt.id = id;
    opt.record_series = true;
    const auto plain = [&] {
      const RunResult res = simulate(scenario, opt);
      ScenarioScore sc = score_run(scenario, res, spec.objective, residuals, ref);
      sc.plain_unvalidated =
          plain_run_unvalidated(scenario, res.summary, spec.sensitivity_error_control);
      return sc;
    };
    if (!jacobian) return plain();
    const int m = residual_count(scenario, spec.objective);
    ScenarioScore sc;
    std::string why = known ? known->score.plain_unvalidated : "";
    if (why.empty()) {
      std::vector<std::string> keys;
      for (const TuneVariable& v : spec.variables) keys.push_back(v.key);
      SensitivityResult::Settings settings;  // docs/tuning.md: cost of one gradient
      settings.error_control = spec.sensitivity_error_control;
      settings.staggered = true;
      const SensitivityResult sens = simulate_sensitivities(scenario, keys, opt, settings);
      sc = score_run(scenario, sens.run, spec.objective, residuals, ref, &sens, jacobian);
      if (sc.status == RunStatus::ok) {
        why = sensitivity_unvalidated(scenario, sens);
      } else if (scenario.plant.kind == PlantKind::elastic) {
        // A sensitivity run that fails where the plain run does not (on the elastic plant:
        // after a rail-stop arrival, docs/tuning.md) is no failure of the gains.
        const ScenarioScore p = plain();
        ++sc.simulations;
        if (p.status == RunStatus::ok) {
          why = "the sensitivity run failed (" + std::string(to_string(sc.status)) + ": " +
                sc.message + ")";
          const int sims = sc.simulations;
          sc = p;
          sc.simulations = sims;
        }
      }
    } else {
      // known from this point's plain run (the trial step Ceres made before asking for the
      // Jacobian here): neither a sensitivity run nor that plain run again
      sc = known->score;
      sc.simulations = 0;
      std::copy(known->residuals.begin(), known->residuals.end(), residuals);
      if (sc.status != RunStatus::ok) {
        std::fill(jacobian, jacobian + static_cast<std::size_t>(m) * nv, 0.0);
        return sc;
      }
    }
    if (!why.empty()) {
      // Not validated through what this run passed: central differences of this run's
      // residuals at the tuner's difference_step (2N plain runs); the residuals are the run's
      // above.
      sc.jacobian_fallback = why;
      central_jacobian(spec, run, gains, spec.relative_step, jacobian);
      sc.simulations += 2 * nv;
      return sc;
    }
    // dr/dx = dr/dg * dg/dx; dg/dx = g for a log variable (x = log g).
    for (int j = 0; j < nv; ++j)
      if (spec.variables[static_cast<std::size_t>(j)].log)
        for (int i = 0; i < m; ++i)
          jacobian[static_cast<std::size_t>(i) * nv + j] *= gains[static_cast<std::size_t>(j)];
    // The stability residual (the last row) is no function of the state: its own central
    // difference, in x (score_run left the row 0). A failed run's Jacobian stays 0.
    if (spec.objective.stability_weight > 0 && sc.status == RunStatus::ok) {
      const std::vector<double> row = stability_jacobian_row(spec, run, gains, spec.relative_step);
      std::copy(row.begin(), row.end(), jacobian + static_cast<std::size_t>(m - 1) * nv);
    }
    return sc;
  } catch (const std::exception& e) {
    RunResult failed;
    failed.summary.id = id;
    failed.summary.status = RunStatus::invalid;
    failed.summary.message = e.what();
    if (jacobian)
      std::fill(jacobian,
                jacobian + static_cast<std::size_t>(residual_count(scenario, spec.objective)) * nv,
                0.0);
    return score_run(scenario, failed, spec.objective, residuals, ref);
  }
}

// ---------------------------------------------------------------------------------------------
// The Ceres problem
// ---------------------------------------------------------------------------------------------

namespace {

/// Shared by the residual blocks: counters and the failures met during the search.
struct SearchLog {
  std::atomic<long> simulations{0};
  std::mutex mutex;
  double simulation_time = 0.0;
  std::vector<std::string> failures;
  JacobianFallbacks fallbacks;  ///< the sensitivity cost functions' Jacobian blocks
  void add(double seconds, const std::string* failure, long runs = 1) {
    simulations.fetch_add(runs);
    const std::lock_guard<std::mutex> lock(mutex);
    simulation_time += seconds;
    if (failure && failures.size() < 1000) failures.push_back(*failure);
  }
  void jacobian(const std::string& fallback) {
    const std::lock_guard<std::mutex> lock(mutex);
    fallbacks.add(fallback);
  }
};

/// Counts a simulation of the search and, if it failed, records why.
void log_failure(const TuneSpec& spec, const std::vector<double>& gains, const ScenarioScore& sc,
                 double seconds, SearchLog& log, long runs = 1) {
  std::string failure;
  if (sc.status != RunStatus::ok) {
    failure = sc.id + " at";
    for (std::size_t i = 0; i < gains.size(); ++i)
      failure += " " + spec.variables[i].key + "=" + fmt("%.6g", gains[i]);
    failure += ": " + std::string(to_string(sc.status)) + ": " + sc.message +
               " (penalised with cost " + fmt("%.3g", sc.cost) + ")";
  }
  log.add(seconds, sc.status != RunStatus::ok ? &failure : nullptr, runs);
}

/// r_j(x) of training run `run`: resolve the run at the gains x, simulate, sample (score_run).
struct ScenarioResidual {
  const TuneSpec* spec;
  int run;
  SearchLog* log;

  bool operator()(double const* const* parameters, double* residuals) const {
    const std::vector<double> gains = decode(spec->variables, parameters[0]);
    const auto t0 = Clock::now();
    RunResult res;
    Scenario scenario;
    try {
      std::vector<RunSpec> runs = resolve_runs(spec->training, spec->variables, gains, spec->rtol);
      scenario = runs[run].scenario;
      RunOptions opt;
      opt.id = runs[run].id;
      opt.record_series = true;
      res = simulate(scenario, opt);
    } catch (const std::exception& e) {
      scenario = spec->training.runs[run].scenario;
      res.summary.id = spec->training.runs[run].id;
      res.summary.status = RunStatus::invalid;
      res.summary.message = e.what();
    }
    const std::vector<double>* ref =
        spec->objective.kind == ObjectiveKind::trajectory
            ? &spec->training_reference.at(static_cast<std::size_t>(run))
            : nullptr;
    const ScenarioScore sc = score_run(scenario, res, spec->objective, residuals, ref);
    log_failure(*spec, gains, sc, seconds_since(t0), *log);
    return true;  // always finite: a failed run is a penalty, not an evaluation error
  }
};

/// r_j(x) and, when Ceres asks for it, the exact Jacobian dr_j/dx from CVODES forward
/// sensitivities (one run with N sensitivities instead of 2N runs): an analytic cost function
/// as Ceres intends (CostFunction::Evaluate fills jacobians[0], row-major, when not null).
/// Ceres asks for residuals only when it tries a step: then a plain run.
class SensitivityResidual final : public ceres::CostFunction {
 public:
  SensitivityResidual(const TuneSpec* spec, int run, SearchLog* log)
      : spec_(spec), run_(run), log_(log) {
    set_num_residuals(residual_count(spec->training.runs[static_cast<std::size_t>(run)].scenario,
                                     spec->objective));
    mutable_parameter_block_sizes()->push_back(static_cast<int>(spec->variables.size()));
  }
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const std::vector<double> x(parameters[0], parameters[0] + spec_->variables.size());
    const std::vector<double> gains = decode(spec_->variables, x.data());
    const auto t0 = Clock::now();
    double* jac = jacobians ? jacobians[0] : nullptr;
    // Ceres asks for the Jacobian at a point where it has just run the residuals (the accepted
    // trial step): when that plain run showed a reason the sensitivities do not hold, it spares
    // a sensitivity run that would only fall back (or stall after a rail-stop arrival) and the
    // plain run itself.
    std::optional<PlainRunAtGains> known;
    if (jac) {
      const std::lock_guard<std::mutex> lock(mutex_);
      if (x == last_x_ && !last_.score.plain_unvalidated.empty()) known = last_;
    }
    const ScenarioScore sc =
        residuals_and_jacobian(*spec_, run_, gains, residuals, jac, known ? &*known : nullptr);
    if (!jac) {
      const std::lock_guard<std::mutex> lock(mutex_);
      last_x_ = x;
      last_.score = sc;
      last_.residuals.assign(residuals, residuals + num_residuals());
    }
    log_failure(*spec_, gains, sc, seconds_since(t0), *log_, sc.simulations);
    if (jac) log_->jacobian(sc.jacobian_fallback);
    return true;  // a failed run is a penalty (zero Jacobian), not an evaluation error
  }

 private:
  const TuneSpec* spec_;
  int run_;
  SearchLog* log_;
  mutable std::mutex mutex_;
  mutable std::vector<double> last_x_;  ///< the last residuals-only evaluation's x
  mutable PlainRunAtGains last_;        ///< and its plain run
};

/// Adds one residual block per training run to `problem`, on the parameter block x.
void build_problem(const TuneSpec& spec, double relative_step, SearchLog& log, double* x,
                   ceres::Problem& problem, bool bounds, TuneGradient gradient) {
  ceres::NumericDiffOptions nd;
  nd.relative_step_size = relative_step;
  const int n = static_cast<int>(spec.variables.size());
  for (std::size_t r = 0; r < spec.training.runs.size(); ++r) {
    if (gradient == TuneGradient::sensitivities) {
      problem.AddResidualBlock(new SensitivityResidual(&spec, static_cast<int>(r), &log), nullptr,
                               x);
      continue;
    }
    auto* cost = new ceres::DynamicNumericDiffCostFunction<ScenarioResidual, ceres::CENTRAL>(
        new ScenarioResidual{&spec, static_cast<int>(r), &log}, ceres::TAKE_OWNERSHIP, nd);
    cost->AddParameterBlock(n);
    cost->SetNumResiduals(residual_count(spec.training.runs[r].scenario, spec.objective));
    problem.AddResidualBlock(cost, nullptr, x);
  }
  if (!bounds) return;
  for (int i = 0; i < n; ++i) {
    const TuneVariable& v = spec.variables[i];
    problem.SetParameterLowerBound(x, i, v.log ? std::log(v.lower) : v.lower);
    problem.SetParameterUpperBound(x, i, v.log ? std::log(v.upper) : v.upper);
  }
}

}  // namespace

std::vector<double> ceres_gradient(const TuneSpec& spec, const std::vector<double>& values,
                                   double relative_step, int threads, double* cost,
                                   TuneGradient mode, JacobianFallbacks* fallbacks) {
  std::vector<double> x = encode(spec.variables, values);
  SearchLog log;
  ceres::Problem problem;
  build_problem(spec, relative_step, log, x.data(), problem, false, mode);
  ceres::Problem::EvaluateOptions eo;
  eo.num_threads = std::max(1, threads);
  double c = 0.0;
  std::vector<double> gradient;
  if (!problem.Evaluate(eo, &c, nullptr, &gradient, nullptr))
    throw std::runtime_error("ceres::Problem::Evaluate failed");
  if (cost) *cost = c;
  if (fallbacks) fallbacks->merge(log.fallbacks);
  return gradient;
}

GradientComparison compare_gradients(const TuneSpec& spec, const std::vector<double>& values,
                                     double step_a, double step_b, int threads,
                                     TuneGradient gradient_a) {
  const auto t0 = Clock::now();
  GradientComparison g;
  g.exact_a = gradient_a == TuneGradient::sensitivities;
  g.step_a = g.exact_a ? 0.0 : step_a;
  g.step_b = step_b;
  // Each gradient kTimingRepeats times, its least CPU and wall time kept (the same numbers
  // each time; the fallbacks counted once).
  least_times(
      kTimingRepeats,
      [&](int k) {
        g.gradient_a = ceres_gradient(spec, values, step_a, threads, nullptr, gradient_a,
                                      k == 0 ? &g.fallbacks_a : nullptr);
      },
      g.time_a, g.cpu_a);
  // against the exact gradient: the tuner's own central differences (difference_step: a log
  // variable's step is relative_step in x, which Ceres' h |x| is not at a gain of 1, x = 0)
  least_times(
      kTimingRepeats,
      [&](int) {
        g.gradient_b = g.exact_a ? central_difference_gradient(spec, values, step_b, threads)
                                 : ceres_gradient(spec, values, step_b, threads);
      },
      g.time_b, g.cpu_b);
  double diff = 0.0, na = 0.0, nb = 0.0;
  for (std::size_t i = 0; i < g.gradient_a.size(); ++i) {
    diff += std::pow(g.gradient_a[i] - g.gradient_b[i], 2);
    na += g.gradient_a[i] * g.gradient_a[i];
    nb += g.gradient_b[i] * g.gradient_b[i];
  }
  g.relative_difference = std::sqrt(diff) / std::max(std::sqrt(std::max(na, nb)), 1e-300);
  g.wall_time = seconds_since(t0);
  return g;
}

ObjectiveParts objective_parts(const std::vector<ScenarioScore>& scores) {
  ObjectiveParts p;
  for (const ScenarioScore& s : scores) {
    p.tracking += s.cost - s.penalty_cost;
    p.penalty += s.penalty_cost;
    p.rms_position += s.rms_position;
    p.rms_attitude += s.rms_attitude;
  }
  if (!scores.empty()) {
    p.rms_position /= static_cast<double>(scores.size());
    p.rms_attitude /= static_cast<double>(scores.size());
  }
  return p;
}

namespace {

/// elastic_stability_at_start over every elastic-plant run of the studies at `gains`.
StabilityAtStart stability_of(const TuneSpec& spec, const std::vector<const Study*>& studies,
                              const std::vector<double>& gains) {
  StabilityAtStart st;
  st.max_real_servos = st.max_real_held = -std::numeric_limits<double>::infinity();
  for (const Study* study : studies) {
    if (study->runs.empty()) continue;
    for (const RunSpec& r : resolve_runs(*study, spec.variables, gains, spec.rtol)) {
      if (r.scenario.plant.kind != PlantKind::elastic) continue;
      const ElasticStability e = elastic_stability_at_start(r.scenario);
      ++st.runs;
      st.max_real_servos = std::max(st.max_real_servos, e.max_real_servos);
      st.max_real_held = std::max(st.max_real_held, e.max_real_held);
      st.stable = st.stable && e.stable_servos() && e.stable_held();
    }
  }
  if (st.runs == 0) st.max_real_servos = st.max_real_held = 0.0;
  return st;
}

/// The gradient g at x (gains `values`) and its first-order optimality (KktCheck).
KktCheck kkt_of(const TuneSpec& spec, const std::vector<double>& values,
                std::vector<double> gradient) {
  KktCheck k;
  k.gradient = std::move(gradient);
  const std::vector<double> x = encode(spec.variables, values);
  double n2 = 0.0, p2 = 0.0;
  for (std::size_t i = 0; i < spec.variables.size() && i < k.gradient.size(); ++i) {
    const TuneVariable& v = spec.variables[i];
    const double lo = v.log ? std::log(v.lower) : v.lower, hi = v.log ? std::log(v.upper) : v.upper;
    const double g = k.gradient[i];
    const double tol = 1e-6 * (hi - lo);
    const int bound = x[i] <= lo + tol ? -1 : x[i] >= hi - tol ? 1 : 0;
    k.sign_ok.push_back(bound < 0 ? g >= 0 : bound > 0 ? g <= 0 : 1);
    n2 += g * g;
    const double step = std::clamp(x[i] - g, lo, hi) - x[i];
    p2 += step * step;
  }
  k.norm = std::sqrt(n2);
  k.projected_norm = std::sqrt(p2);
  return k;
}

}  // namespace

TuneReport tune(const TuneSpec& spec, const TuneOptions& options) {
  const auto t0 = Clock::now();
  TuneReport rep;
  rep.start = starts(spec);
  const int threads = std::max(1, options.threads);

  // One objective evaluation (the unit of the gradient's cost), timed kTimingRepeats times.
  double objective_time = 0.0;
  least_times(
      options.compare_gradients ? kTimingRepeats : 1,
      [&](int) { rep.training_before = evaluate(spec, spec.training, rep.start, threads); },
      objective_time, rep.objective_cpu);
  rep.validation_before = evaluate(spec, spec.validation, rep.start, threads);
  for (const auto* set : {&rep.training_before, &rep.validation_before})
    for (const ScenarioScore& s : *set)
      if (s.status != RunStatus::ok) {
        const bool training = set == &rep.training_before;
        const Study& st = training ? spec.training : spec.validation;
        throw StudyError(spec.path, 0, 0, training ? "tune.study" : "tune.validation",
                         "run " + s.id + " of " + st.path + " fails at the starting gains (" +
                             to_string(s.status) + ": " + s.message +
                             "); the tuner needs a start where every scenario runs");
      }
  rep.training_before_cost = total_cost(rep.training_before);
  rep.validation_before_cost = total_cost(rep.validation_before);
  // The sampled validation set may fail at the start (the sampled robust law with sgn(s_k)
  // loses the rig, docs/verdict.md): that is a result to report, not a load error.
  if (!spec.sampled_validation.runs.empty()) {
    rep.sampled_before = evaluate(spec, spec.sampled_validation, rep.start, threads);
    rep.sampled_before_cost = total_cost(rep.sampled_before);
  }
  const std::vector<const Study*> stability_sets{&spec.training, &spec.validation,
                                                 &spec.sampled_validation};
  rep.stability_start = stability_of(spec, stability_sets, rep.start);

  // The gradient comparison at the start: central differences at two steps, or the exact
  // gradient against central differences at relative_step.
  if (options.compare_gradients) {
    if (spec.gradient == TuneGradient::sensitivities)
      rep.gradient = compare_gradients(spec, rep.start, 0.0, spec.relative_step, threads,
                                       TuneGradient::sensitivities);
    else
      rep.gradient =
          compare_gradients(spec, rep.start, spec.relative_step, spec.check_step, threads);
    rep.jacobian_time = rep.gradient.time_a;
  }

  std::vector<double> x = encode(spec.variables, rep.start);
  SearchLog log;
  ceres::Problem problem;
  build_problem(spec, spec.relative_step, log, x.data(), problem, true, spec.gradient);
  ceres::Solver::Options so;
  so.minimizer_type = ceres::TRUST_REGION;
  so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = spec.max_iterations;
  so.function_tolerance = spec.function_tolerance;
  so.gradient_tolerance = spec.gradient_tolerance;
  so.parameter_tolerance = spec.parameter_tolerance;
  so.initial_trust_region_radius = spec.initial_trust_region_radius;
  so.max_trust_region_radius = std::max(so.max_trust_region_radius, so.initial_trust_region_radius);
  if (!spec.bounds_line_search) so.max_num_line_search_step_size_iterations = 0;
  so.num_threads = threads;
  so.minimizer_progress_to_stdout = options.progress;
  so.logging_type = options.progress ? ceres::PER_MINIMIZER_ITERATION : ceres::SILENT;
  ceres::Solver::Summary summary;
  const auto t_solve = Clock::now();
  ceres::Solve(so, &problem, &summary);
  rep.solve_time = seconds_since(t_solve);
  rep.ceres_report = summary.FullReport();
  rep.converged = summary.termination_type == ceres::CONVERGENCE;
  rep.termination = summary.message;
  rep.termination_type = ceres::TerminationTypeToString(summary.termination_type);
  rep.line_search_steps = summary.num_line_search_steps;
  rep.line_search_gradient_time = summary.line_search_gradient_evaluation_time_in_seconds;
  rep.jacobian_evaluations = summary.num_jacobian_evaluations;
  rep.successful_steps = summary.num_successful_steps;
  if (!summary.iterations.empty()) {
    rep.ceres_gradient_start = summary.iterations.front().gradient_max_norm;
    rep.ceres_gradient_end = summary.iterations.back().gradient_max_norm;
  }
  for (const ceres::IterationSummary& it : summary.iterations)
    rep.iteration_costs.push_back(it.cost);

  rep.tuned = decode(spec.variables, x.data());
  for (std::size_t i = 0; i < spec.variables.size(); ++i) {
    const TuneVariable& v = spec.variables[i];
    const double lo = v.log ? std::log(v.lower) : v.lower, hi = v.log ? std::log(v.upper) : v.upper;
    const double tol = 1e-6 * (hi - lo);
    rep.on_bound.push_back(x[i] <= lo + tol ? -1 : x[i] >= hi - tol ? 1 : 0);
  }
  rep.training_after = evaluate(spec, spec.training, rep.tuned, threads);
  rep.validation_after = evaluate(spec, spec.validation, rep.tuned, threads);
  rep.training_after_cost = total_cost(rep.training_after);
  rep.validation_after_cost = total_cost(rep.validation_after);
  if (!spec.sampled_validation.runs.empty()) {
    rep.sampled_after = evaluate(spec, spec.sampled_validation, rep.tuned, threads);
    rep.sampled_after_cost = total_cost(rep.sampled_after);
  }
  rep.stability_tuned = stability_of(spec, stability_sets, rep.tuned);
  // The KKT check: the gradient (the configured method, at relative_step) at the start and at
  // the tuned point. The start's is the gradient comparison's first one when it was made.
  rep.fallbacks_checks = rep.gradient.fallbacks_a;
  if (options.kkt_check) {
    const bool have_start = !rep.gradient.gradient_a.empty();
    rep.kkt_start =
        kkt_of(spec, rep.start,
               have_start ? rep.gradient.gradient_a
                          : ceres_gradient(spec, rep.start, spec.relative_step, threads, nullptr,
                                           spec.gradient, &rep.fallbacks_checks));
    rep.kkt_end = kkt_of(spec, rep.tuned,
                         ceres_gradient(spec, rep.tuned, spec.relative_step, threads, nullptr,
                                        spec.gradient, &rep.fallbacks_checks));
  }
  rep.fallbacks_search = log.fallbacks;

  rep.evaluations = log.simulations.load();
  rep.seconds_per_evaluation = rep.evaluations ? log.simulation_time / rep.evaluations : 0.0;
  rep.failures = log.failures;
  rep.wall_time = seconds_since(t0);
  // The measured wall time of one objective evaluation (all training runs, `threads` threads).
  rep.objective_time = objective_time;
  return rep;
}

// ---------------------------------------------------------------------------------------------
// Output: text, TOML fragment, HDF5
// ---------------------------------------------------------------------------------------------

std::string TuneReport::text(const TuneSpec& spec) const {
  std::ostringstream o;
  char line[512];
  o << "tuning '" << spec.name << "' (" << spec.path << "): " << spec.variables.size()
    << " variables, " << spec.training.runs.size() << " training and "
    << spec.validation.runs.size() << " validation scenarios, rtol " << float_text(spec.rtol)
    << ", gradient "
    << (spec.gradient == TuneGradient::sensitivities
            ? std::string("by forward sensitivities")
            : "by central differences, relative step " + float_text(spec.relative_step))
    << ", objective "
    << (spec.objective.kind == ObjectiveKind::trajectory ? "trajectory difference" : "tracking")
    << "\n\n";
  std::snprintf(line, sizeof line, "%-34s %12s %12s %12s %12s %4s  %s\n", "variable", "start",
                "tuned", "lower", "upper", "log", "bound");
  o << line;
  for (std::size_t i = 0; i < spec.variables.size(); ++i) {
    const TuneVariable& v = spec.variables[i];
    const int b = i < on_bound.size() ? on_bound[i] : 0;
    std::snprintf(line, sizeof line, "%-34s %12.6g %12.6g %12.6g %12.6g %4s  %s\n", v.key.c_str(),
                  start[i], i < tuned.size() ? tuned[i] : start[i], v.lower, v.upper,
                  v.log ? "yes" : "no",
                  b < 0   ? "ON LOWER BOUND"
                  : b > 0 ? "ON UPPER BOUND"
                          : "-");
    o << line;
  }
  const auto table = [&](const char* title, const Study& st, const std::vector<ScenarioScore>& a,
                         const std::vector<ScenarioScore>& b) {
    o << "\n" << title << " (" << st.path << ")\n";
    std::snprintf(line, sizeof line, "%-10s %-34s %11s %11s %10s %10s %10s %10s %9s %9s\n", "run",
                  "swept", "cost", "after", "rms|e_x|", "after", "rms|e_th|", "after", "min t",
                  "after");
    o << line;
    for (std::size_t i = 0; i < a.size(); ++i) {
      std::string swept;
      for (const auto& [k, v] : st.runs[i].swept) {
        const auto dot = k.rfind('.');
        if (!swept.empty()) swept += ' ';
        swept.append(k, dot == std::string::npos ? 0 : dot + 1, std::string::npos);
        swept += '=';
        swept += v;
      }
      const ScenarioScore& s = a[i];
      const ScenarioScore* t = i < b.size() ? &b[i] : nullptr;
      std::snprintf(line, sizeof line,
                    "%-10s %-34s %11.4e %11.4e %10.3e %10.3e %10.3e %10.3e %9.1f %9.1f\n",
                    s.id.c_str(), swept.c_str(), s.cost, t ? t->cost : 0.0, s.rms_position,
                    t ? t->rms_position : 0.0, s.rms_attitude, t ? t->rms_attitude : 0.0,
                    s.min_tension, t ? t->min_tension : 0.0);
      o << line;
      if (t) {
        std::snprintf(line, sizeof line,
                      "%-10s 1 ms grid, as 'wiresim run' prints: rms|e_x| %.3e -> %.3e m, "
                      "rms|e_th| %.3e -> %.3e rad\n",
                      "", s.run_rms_position, t->run_rms_position, s.run_rms_attitude,
                      t->run_rms_attitude);
        o << line;
      }
      if (t && t->status != RunStatus::ok)
        o << "  after: " << to_string(t->status) << ": " << t->message << "\n";
    }
  };
  table("training", spec.training, training_before, training_after);
  table("validation", spec.validation, validation_before, validation_after);
  const bool sampled = !spec.sampled_validation.runs.empty();
  if (sampled)
    table("sampled validation (tune.sampled_validation)", spec.sampled_validation, sampled_before,
          sampled_after);
  std::snprintf(line, sizeof line,
                "\nobjective (sum of 1/2 |r|^2):  training %.6e -> %.6e (%+.1f %%)   validation "
                "%.6e -> %.6e (%+.1f %%)\n",
                training_before_cost, training_after_cost,
                100.0 * (training_after_cost / training_before_cost - 1.0), validation_before_cost,
                validation_after_cost,
                100.0 * (validation_after_cost / validation_before_cost - 1.0));
  o << line;
  // The tracking part (errors) apart from the penalty part (tension hinges and effort).
  const auto pct = [](double after, double before) {
    return before != 0.0 ? 100.0 * (after / before - 1.0) : 0.0;
  };
  const auto parts = [&](const char* name, const std::vector<ScenarioScore>& a,
                         const std::vector<ScenarioScore>& b) {
    if (a.empty()) return;
    const ObjectiveParts pa = objective_parts(a), pb = objective_parts(b);
    std::snprintf(line, sizeof line,
                  "  %-19s tracking %.6e -> %.6e (%+.1f %%), penalty %.6e -> %.6e; mean rms|e_x| "
                  "%.4e -> %.4e m (%+.1f %%), mean rms|e_th| %.4e -> %.4e rad (%+.1f %%)\n",
                  name, pa.tracking, pb.tracking, pct(pb.tracking, pa.tracking), pa.penalty,
                  pb.penalty, pa.rms_position, pb.rms_position,
                  pct(pb.rms_position, pa.rms_position), pa.rms_attitude, pb.rms_attitude,
                  pct(pb.rms_attitude, pa.rms_attitude));
    o << line;
  };
  o << "objective parts (tracking = w_x, w_th terms; penalty = tension hinges + effort):\n";
  parts("training", training_before, training_after);
  parts("validation", validation_before, validation_after);
  if (sampled) {
    parts("sampled validation", sampled_before, sampled_after);
    int ok_before = 0, ok_after = 0;
    for (const ScenarioScore& x : sampled_before) ok_before += x.status == RunStatus::ok;
    for (const ScenarioScore& x : sampled_after) ok_after += x.status == RunStatus::ok;
    std::snprintf(line, sizeof line,
                  "sampled validation objective %.6e -> %.6e (%+.1f %%); runs ok %d -> %d of %zu\n",
                  sampled_before_cost, sampled_after_cost,
                  pct(sampled_after_cost, sampled_before_cost), ok_before, ok_after,
                  sampled_before.size());
    o << line;
  }
  // Closed-loop eigenvalues at t = 0 (`wiresim check`'s linearisation).
  const auto stab = [&](const char* name, const StabilityAtStart& st) {
    if (st.runs == 0) return;
    std::snprintf(line, sizeof line,
                  "  %-6s gains: max Re(eig) %+.4g /s with the servos, %+.4g /s with the servos "
                  "held (over %d elastic-plant runs): %s\n",
                  name, st.max_real_servos, st.max_real_held, st.runs,
                  st.stable ? "stable at t = 0" : "UNSTABLE at t = 0");
    o << line;
  };
  if (stability_start.runs > 0 || stability_tuned.runs > 0) {
    o << "\nclosed loop at t = 0 (elastic_stability_at_start, as 'wiresim check'):\n";
    stab("start", stability_start);
    stab("tuned", stability_tuned);
  }
  if (!gradient.gradient_a.empty()) {
    o << "\ngradient dF/dx at the start (Ceres, Problem::Evaluate = J^T r)"
      << (gradient.exact_a ? ", exact and by central differences:\n" : ", two relative steps:\n");
    std::snprintf(line, sizeof line, "%-34s %14s %14s %10s\n", "variable (x)",
                  gradient.exact_a ? "sensitivities" : ("h=" + float_text(gradient.step_a)).c_str(),
                  ("h=" + float_text(gradient.step_b)).c_str(), "rel.diff");
    o << line;
    for (std::size_t i = 0; i < gradient.gradient_a.size(); ++i) {
      const double a = gradient.gradient_a[i], b = gradient.gradient_b[i];
      const std::string name = (spec.variables[i].log ? "log " : "") + spec.variables[i].key;
      std::snprintf(line, sizeof line, "%-34s %14.6e %14.6e %10.2e\n", name.c_str(), a, b,
                    std::abs(a - b) / std::max({std::abs(a), std::abs(b), 1e-300}));
      o << line;
    }
    std::snprintf(line, sizeof line, "|g_a - g_b| / |g| = %.3e  (%.1f s)\n",
                  gradient.relative_difference, gradient.wall_time);
    o << line;
    // The cost of one gradient in units of one objective evaluation (plain runs of every
    // training scenario): against N + 1 (forward differences) and 2N (central differences).
    // In process CPU time, which other processes' load disturbs far less than wall time (one
    // timed objective evaluation is the unit); the wall-time ratios follow.
    if (objective_time > 0 && objective_cpu > 0) {
      const std::size_t nv = spec.variables.size();
      const std::string a =
          gradient.exact_a ? "sensitivities" : "central (h=" + float_text(gradient.step_a) + ")";
      std::snprintf(line, sizeof line,
                    "cost of one gradient (CPU time): %s %.2f s = %.2f objective evaluations; "
                    "central differences (h=%s) %.2f s = %.2f (N + 1 = %zu, 2N = %zu, Ceres' "
                    "CENTRAL evaluates 2N + 1)\n",
                    a.c_str(), gradient.cpu_a, gradient.cpu_a / objective_cpu,
                    float_text(gradient.step_b).c_str(), gradient.cpu_b,
                    gradient.cpu_b / objective_cpu, nv + 1, 2 * nv);
      o << line;
      std::snprintf(line, sizeof line,
                    "  (wall time: %.2f s = %.2f and %.2f s = %.2f objective evaluations)\n",
                    gradient.time_a, gradient.time_a / objective_time, gradient.time_b,
                    gradient.time_b / objective_time);
      o << line;
    }
  }
  if (!kkt_end.gradient.empty()) {
    o << "\nfirst-order optimality (gradient dF/dx by "
      << (spec.gradient == TuneGradient::sensitivities
              ? std::string("sensitivities")
              : "central differences, h=" + float_text(spec.relative_step))
      << "; KKT: g >= 0 on a lower bound, g <= 0 on an upper one, g = 0 inside):\n";
    std::snprintf(line, sizeof line, "%-40s %14s %14s  %s\n", "variable (x)", "g at start",
                  "g tuned", "bound, KKT");
    o << line;
    for (std::size_t i = 0; i < spec.variables.size(); ++i) {
      const std::string name = (spec.variables[i].log ? "log " : "") + spec.variables[i].key;
      const int b = i < on_bound.size() ? on_bound[i] : 0;
      const bool ok = i < kkt_end.sign_ok.size() && kkt_end.sign_ok[i];
      std::snprintf(line, sizeof line, "%-40s %14.6e %14.6e  %s\n", name.c_str(),
                    i < kkt_start.gradient.size() ? kkt_start.gradient[i] : 0.0,
                    kkt_end.gradient[i],
                    b == 0  ? "interior"
                    : b < 0 ? (ok ? "lower, g >= 0: KKT holds" : "lower, g < 0: KKT VIOLATED")
                            : (ok ? "upper, g <= 0: KKT holds" : "upper, g > 0: KKT VIOLATED"));
      o << line;
    }
    std::snprintf(
        line, sizeof line,
        "|g| %.4e -> %.4e (%.2e of the start); projected |P(x - g) - x| %.4e -> %.4e; "
        "Ceres' gradient max-norm %.4e -> %.4e\n",
        kkt_start.norm, kkt_end.norm, kkt_start.norm > 0 ? kkt_end.norm / kkt_start.norm : 0.0,
        kkt_start.projected_norm, kkt_end.projected_norm, ceres_gradient_start, ceres_gradient_end);
    o << line;
  }
  if (spec.gradient == TuneGradient::sensitivities) {
    // Every Jacobian block is one training run: by its sensitivity run, or, where that run
    // passed something the sensitivities are not validated through, by central differences.
    const auto fell_back = [&](const char* name, const JacobianFallbacks& f) {
      std::snprintf(line, sizeof line,
                    "  %-44s %ld of %ld Jacobian blocks fell back to central differences%s", name,
                    f.fallbacks, f.evaluations, f.reasons.empty() ? "\n" : ", because:\n");
      o << line;
      for (const auto& [reason, n] : f.reasons) o << "    " << n << " x " << reason << "\n";
    };
    o << "\nJacobian blocks (one per training run and gradient; sensitivities unless the run "
         "passed what they are not validated through, then central differences, h="
      << float_text(spec.relative_step) << "):\n";
    fell_back("search (Ceres' iterations):", fallbacks_search);
    fell_back("start comparison and KKT check:", fallbacks_checks);
  }
  if (spec.gradient == TuneGradient::central) {
    std::string why;
    for (const RunSpec& r : spec.training.runs)
      if (why.empty()) why = sensitivity_refusal(r.scenario);
    o << "sensitivities (one run with N sensitivities per scenario, target <= N + 1 = "
      << spec.variables.size() + 1 << " runs): "
      << (why.empty() ? std::string("available for these runs (tune.gradient = "
                                    "\"sensitivities\"), not used") +
                            (spec.training.runs.front().scenario.plant.kind == PlantKind::elastic
                                 ? " (elastic plant: a run passing what they are not validated "
                                   "through falls back to central differences)"
                                 : "")
                      : "not available: the training runs " + why)
      << "\n";
  }
  std::snprintf(line, sizeof line,
                "\ntime: %.1f s in all, Ceres solve %.1f s; %ld simulations in the search, %.3f s "
                "each (mean); one objective evaluation (all %zu training runs) %.2f s\n",
                wall_time, solve_time, evaluations, seconds_per_evaluation,
                spec.training.runs.size(), objective_time);
  o << line;
  o << "Ceres: " << (converged ? "converged" : "did not report convergence") << ", "
    << termination_type << " (" << termination << "), " << iteration_costs.size()
    << " iterations recorded; " << jacobian_evaluations << " Jacobian evaluations for "
    << successful_steps << " successful steps (tune.bounds_line_search = "
    << (spec.bounds_line_search ? "true" : "false") << ": " << line_search_steps
    << " projected line-search steps, their gradients " << fmt("%.1f", line_search_gradient_time)
    << " s)\n";
  if (!failures.empty()) {
    o << "\n" << failures.size() << " penalised run failures during the search:\n";
    for (std::size_t i = 0; i < failures.size() && i < 20; ++i) o << "  " << failures[i] << "\n";
  }
  o << "\n" << ceres_report << "\n";
  return o.str();
}

std::string gains_fragment(const TuneSpec& spec, const std::vector<double>& values) {
  std::string out = "# Gains tuned by 'wiresim tune " + spec.path + "' (tuning '" + spec.name +
                    "').\n# Use from a study with include = [\"" +
                    fs::path(spec.output).filename().string() +
                    "\"]; the study must not set these keys itself.\n";
  for (std::size_t i = 0; i < spec.variables.size(); ++i)
    out += spec.variables[i].key + " = " + float_text(values[i]) + "\n";
  return out;
}

namespace {

void write_scores(ReportFile& h, const std::string& g, const char* prefix,
                  const std::vector<ScenarioScore>& s) {
  std::vector<double> cost, rx, rth, tmin, tmax, ok;
  for (const ScenarioScore& x : s) {
    cost.push_back(x.cost);
    rx.push_back(x.rms_position);
    rth.push_back(x.rms_attitude);
    tmin.push_back(x.min_tension);
    tmax.push_back(x.max_tension);
    ok.push_back(x.status == RunStatus::ok ? 1.0 : 0.0);
  }
  const std::string p(prefix);
  h.reals(g, p + "cost", cost);
  h.reals(g, p + "rms_position", rx);
  h.reals(g, p + "rms_attitude", rth);
  h.reals(g, p + "min_tension", tmin);
  h.reals(g, p + "max_tension", tmax);
  h.reals(g, p + "ok", ok);
}

}  // namespace

void write_tune_file(const std::string& path, const TuneSpec& spec, const TuneReport& rep) {
  const fs::path target(path);
  if (target.has_parent_path()) fs::create_directories(target.parent_path());
  ReportFile h(path);  // the shared HDF5 writer: checked calls, the HDF5 lock, .part + rename
  const std::string root;
  h.attribute(root, "format", std::string("wiresim-tune 1"));
  h.attribute(root, "engine_version", std::string(kVersion));
  h.attribute(root, "git_revision", std::string(kGitRevision));
  h.attribute(root, "name", spec.name);
  h.attribute(root, "tuning_file", spec.path);
  h.attribute(root, "tuning_text", spec.text);
  h.attribute(root, "report", rep.text(spec));
  h.attribute(root, "ceres_report", rep.ceres_report);
  h.attribute(root, "gains_fragment", gains_fragment(spec, rep.tuned));
  h.attribute(root, "rtol", spec.rtol);
  h.attribute(root, "relative_step", spec.relative_step);
  h.attribute(
      root, "gradient",
      std::string(spec.gradient == TuneGradient::sensitivities ? "sensitivities" : "central"));
  h.attribute(
      root, "objective_kind",
      std::string(spec.objective.kind == ObjectiveKind::trajectory ? "trajectory" : "tracking"));
  h.attribute(root, "termination", rep.termination);
  h.attribute(root, "termination_type", rep.termination_type);
  h.attribute(root, "ceres_gradient_max_norm_start", rep.ceres_gradient_start);
  h.attribute(root, "ceres_gradient_max_norm_end", rep.ceres_gradient_end);
  for (const bool training : {true, false}) {
    const ObjectiveParts b =
        objective_parts(training ? rep.training_before : rep.validation_before);
    const ObjectiveParts a = objective_parts(training ? rep.training_after : rep.validation_after);
    const std::string p = training ? "training_" : "validation_";
    h.attribute(root, p + "tracking_before", b.tracking);
    h.attribute(root, p + "tracking_after", a.tracking);
    h.attribute(root, p + "penalty_before", b.penalty);
    h.attribute(root, p + "penalty_after", a.penalty);
  }
  for (const bool tuned : {false, true}) {
    const StabilityAtStart& st = tuned ? rep.stability_tuned : rep.stability_start;
    const std::string g = tuned ? "stability_tuned" : "stability_start";
    h.attribute(g, "runs", static_cast<double>(st.runs));
    h.attribute(g, "max_real_servos", st.max_real_servos);
    h.attribute(g, "max_real_held", st.max_real_held);
    h.attribute(g, "stable", st.stable ? 1.0 : 0.0);
  }
  if (!rep.kkt_end.gradient.empty()) {
    std::vector<double> ok(rep.kkt_end.sign_ok.begin(), rep.kkt_end.sign_ok.end());
    h.reals("kkt", "gradient_start", rep.kkt_start.gradient);
    h.reals("kkt", "gradient_end", rep.kkt_end.gradient);
    h.reals("kkt", "sign_ok", ok);
    h.attribute("kkt", "norm_start", rep.kkt_start.norm);
    h.attribute("kkt", "norm_end", rep.kkt_end.norm);
    h.attribute("kkt", "projected_norm_start", rep.kkt_start.projected_norm);
    h.attribute("kkt", "projected_norm_end", rep.kkt_end.projected_norm);
  }
  h.attribute(root, "training_cost_before", rep.training_before_cost);
  h.attribute(root, "training_cost_after", rep.training_after_cost);
  h.attribute(root, "validation_cost_before", rep.validation_before_cost);
  h.attribute(root, "validation_cost_after", rep.validation_after_cost);
  h.attribute(root, "seconds_per_simulation", rep.seconds_per_evaluation);
  h.attribute(root, "seconds_per_objective", rep.objective_time);
  h.attribute(root, "cpu_seconds_per_objective", rep.objective_cpu);
  h.attribute(root, "simulations", static_cast<double>(rep.evaluations));
  h.attribute(root, "wall_time", rep.wall_time);
  // gradient = sensitivities: Jacobian blocks and those that fell back to central differences
  h.attribute(root, "jacobian_blocks_search",
              static_cast<double>(rep.fallbacks_search.evaluations));
  h.attribute(root, "jacobian_fallbacks_search",
              static_cast<double>(rep.fallbacks_search.fallbacks));
  h.attribute(root, "jacobian_blocks_checks",
              static_cast<double>(rep.fallbacks_checks.evaluations));
  h.attribute(root, "jacobian_fallbacks_checks",
              static_cast<double>(rep.fallbacks_checks.fallbacks));

  std::vector<std::string> keys;
  std::vector<double> lower, upper, log, bound;
  for (std::size_t i = 0; i < spec.variables.size(); ++i) {
    keys.push_back(spec.variables[i].key);
    lower.push_back(spec.variables[i].lower);
    upper.push_back(spec.variables[i].upper);
    log.push_back(spec.variables[i].log ? 1.0 : 0.0);
    bound.push_back(i < rep.on_bound.size() ? rep.on_bound[i] : 0);
  }
  h.strings("variables", "key", keys);
  h.reals("variables", "start", rep.start);
  h.reals("variables", "tuned", rep.tuned);
  h.reals("variables", "lower", lower);
  h.reals("variables", "upper", upper);
  h.reals("variables", "log", log);
  h.reals("variables", "on_bound", bound);

  for (const bool training : {true, false}) {
    const Study& st = training ? spec.training : spec.validation;
    const std::string g = training ? "training" : "validation";
    h.attribute(g, "study", st.path);
    std::vector<std::string> ids;
    for (const RunSpec& r : st.runs) ids.push_back(r.id);
    h.strings(g, "id", ids);
    write_scores(h, g, "before_", training ? rep.training_before : rep.validation_before);
    write_scores(h, g, "after_", training ? rep.training_after : rep.validation_after);
  }
  if (!spec.sampled_validation.runs.empty()) {
    const std::string g = "sampled_validation";
    h.attribute(g, "study", spec.sampled_validation.path);
    std::vector<std::string> ids;
    for (const RunSpec& r : spec.sampled_validation.runs) ids.push_back(r.id);
    h.strings(g, "id", ids);
    write_scores(h, g, "before_", rep.sampled_before);
    write_scores(h, g, "after_", rep.sampled_after);
    const ObjectiveParts b = objective_parts(rep.sampled_before);
    const ObjectiveParts a = objective_parts(rep.sampled_after);
    h.attribute(g, "cost_before", rep.sampled_before_cost);
    h.attribute(g, "cost_after", rep.sampled_after_cost);
    h.attribute(g, "tracking_before", b.tracking);
    h.attribute(g, "tracking_after", a.tracking);
    h.attribute(g, "penalty_before", b.penalty);
    h.attribute(g, "penalty_after", a.penalty);
  }
  h.reals("iterations", "cost", rep.iteration_costs);
  h.attribute("gradient_check", "step_a", rep.gradient.step_a);
  h.attribute("gradient_check", "step_b", rep.gradient.step_b);
  h.attribute("gradient_check", "relative_difference", rep.gradient.relative_difference);
  h.attribute("gradient_check", "exact_a", rep.gradient.exact_a ? 1.0 : 0.0);
  h.attribute("gradient_check", "time_a", rep.gradient.time_a);
  h.attribute("gradient_check", "time_b", rep.gradient.time_b);
  h.attribute("gradient_check", "cpu_a", rep.gradient.cpu_a);
  h.attribute("gradient_check", "cpu_b", rep.gradient.cpu_b);
  h.reals("gradient_check", "gradient_a", rep.gradient.gradient_a);
  h.reals("gradient_check", "gradient_b", rep.gradient.gradient_b);
  h.commit();
}

}  // namespace wiresim
