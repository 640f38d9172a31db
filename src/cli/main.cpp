// wiresim: the command-line front end. It only parses arguments, calls the library and prints.
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <map>
#include <set>

#include "wiresim/batch.hpp"
#include "wiresim/elastic_plant.hpp"
#include "wiresim/feasibility.hpp"
#include "wiresim/fields.hpp"
#include "wiresim/limits.hpp"
#include "wiresim/monte_carlo.hpp"
#include "wiresim/results.hpp"
#include "wiresim/results_file.hpp"
#include "wiresim/study.hpp"
#include "wiresim/sweep_check.hpp"
#include "wiresim/version.hpp"
#ifdef WIRESIM_HAVE_MPI
#include <cstdlib>
#include <memory>

#include "wiresim/mpi.hpp"
#endif
#ifdef WIRESIM_HAVE_TUNER
#include <fstream>

#include "wiresim/tuner.hpp"
#endif

namespace {

using namespace wiresim;

std::atomic<bool> g_stop{false};

#ifdef WIRESIM_HAVE_MPI
// Set when an MPI launcher started this process (mpirun, srun): `run` goes over every rank.
std::unique_ptr<wiresim::mpi::Session> g_mpi;
#endif
// Whether this process prints (under MPI: rank 0 only).
bool prints() {
#ifdef WIRESIM_HAVE_MPI
  return !g_mpi || g_mpi->rank() == 0;
#else
  return true;
#endif
}

// The first SIGINT stops the study after the runs in flight (the work directory stays
// resumable); a second one kills at once (SIG_DFL), which is just as safe for the run files.
extern "C" void on_sigint(int) {
  g_stop.store(true);
  std::signal(SIGINT, SIG_DFL);
}

std::string format_duration(double s) {
  char buf[32];
  if (s < 60)
    std::snprintf(buf, sizeof buf, "%.0fs", s);
  else if (s < 3600)
    std::snprintf(buf, sizeof buf, "%dm%02ds", static_cast<int>(s / 60), static_cast<int>(s) % 60);
  else
    std::snprintf(buf, sizeof buf, "%dh%02dm", static_cast<int>(s / 3600),
                  static_cast<int>(s / 60) % 60);
  return buf;
}

// Whether `path` is an HDF5 file (its signature at offset 0): `run RESULTS.h5` reruns from the
// study text stored in it.
bool is_hdf5(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return false;
  char sig[8] = {};
  const bool ok = std::fread(sig, 1, 8, f) == 8 && std::memcmp(sig, "\x89HDF\r\n\x1a\n", 8) == 0;
  std::fclose(f);
  return ok;
}

// The study's warnings (inputs that parse but look wrong), once, on stderr.
void print_warnings(const Study& study) {
  if (!prints()) return;
  for (const std::string& w : study.warnings)
    std::fprintf(stderr, "wiresim: warning: %s\n", w.c_str());
}

Study load(const std::string& path) {
  Study study;
  if (path.empty()) {
    study = load_study_text(default_study_text(), "<embedded default>");
  } else if (is_hdf5(path)) {
    // A results file: its study, from the text stored in it (files it names are found
    // relative to the study's stored path, as when it ran).
    const Provenance p = read_study_file(path).provenance;
    if (p.study_text.empty())
      throw std::runtime_error("results file '" + path + "' holds no study text to rerun");
    study = load_study_text(p.study_text, p.study_path);
  } else {
    study = load_study(path);
  }
  print_warnings(study);
  return study;
}

// --run ID: only that run of the study (its id "run-00044" or its index "44"), storing every
// channel; the study text gains a comment saying so, so that the file is never taken for the
// whole study (its hash differs) and `run FILE --run ID` on it works again.
void select_run(Study& study, const std::string& id) {
  const RunSpec* found = nullptr;
  for (const RunSpec& r : study.runs)
    if (r.id == id || std::to_string(r.index) == id) found = &r;
  if (!found) {
    std::vector<std::string> ids;
    for (const RunSpec& r : study.runs) ids.push_back(r.id);
    throw std::runtime_error("--run " + id + ": study '" + study.name + "' has no such run (" +
                             std::to_string(study.runs.size()) + " runs, run-00000 to " +
                             study.runs.back().id + "; nearest: " + nearest_key(id, ids) + ")");
  }
  RunSpec run = *found;
  run.scenario.output.channels = (1u << kChannelNames.size()) - 1;  // all its series
  study.runs = {std::move(run)};
  study.monte_carlo.enabled = false;  // one draw: its values are in the run's swept keys
  study.text += "\n# wiresim run --run " + study.runs[0].id +
                ": this file holds that one run of the study above, with every channel\n";
}

const char* kind_name(const Scenario& s) {
  if (s.controller.realisation == SwitchRealisation::sampled)
    return s.controller.kind == ControllerKind::robust ? "robust/sampled" : "adaptive/sampled";
  if (s.controller.kind == ControllerKind::adaptive) return "adaptive";
  return s.controller.realisation == SwitchRealisation::filippov ? "robust/filippov"
                                                                 : "robust/layer";
}

// wiresim keys [PREFIX]: every study key from the field table (fields.hpp) with its unit,
// range, default and whether a sweep may set it; `wiresim keys tune` the tuning file's keys.
int cmd_keys(const std::string& prefix) {
  const bool tune = prefix == "tune" || prefix.rfind("tune.", 0) == 0;
  const std::vector<FieldInfo> fields = tune ? tune_fields(prefix) : study_fields(prefix);
  if (fields.empty()) {
    std::vector<std::string> all;
    for (const FieldInfo& f : study_fields()) all.push_back(f.key);
    for (const FieldInfo& f : tune_fields()) all.push_back(f.key);
    std::fprintf(stderr, "wiresim: error: no study key is '%s' or under it; did you mean '%s'?\n",
                 prefix.c_str(), nearest_key(prefix, all).c_str());
    return 2;
  }
  std::printf("%-44s %-10s %-18s %-30s %-28s %s\n", "key", "type", "unit", "range", "default",
              "sweep");
  for (const FieldInfo& f : fields) {
    std::string type = f.type;
    if (type == "number, [6] or { position, attitude }") type = "axes";
    if (type == "number or [3]") type = "group";
    if (type == "array of strings") type = "strings";
    if (type == "array of tables") type = "tables";
    std::string def = f.default_value.empty() && f.required ? "(required)" : f.default_value;
    if (def.size() > 28) def = def.substr(0, 25) + "...";
    std::printf(
        "%-44s %-10s %-18s %-30s %-28s %s\n", f.key.c_str(), type.c_str(),
        f.unit.empty() ? "-" : f.unit.c_str(),
        f.range.empty() ? (f.type == "table" || type == "tables" ? "-" : "any") : f.range.c_str(),
        def.empty() ? "-" : def.c_str(), f.sweepable ? "yes" : "no");
    if (!f.description.empty()) std::printf("    %s\n", f.description.c_str());
  }
  return 0;
}

// The swept values a terminal table shows (issue 10): one column per swept or drawn key whose
// value differs between the runs, in the study's order. controller.kind and controller.sgn are
// left out: the controller column spells them (kind_name).
struct SweptColumns {
  std::vector<std::string> keys;
  std::vector<std::size_t> widths;
  std::vector<std::vector<std::string>> values;  ///< values[run][column]
};

using SweptValues = std::vector<std::pair<std::string, std::string>>;

SweptColumns swept_columns(const std::vector<const SweptValues*>& runs) {
  SweptColumns c;
  std::vector<std::string> keys;
  for (const SweptValues* sw : runs)
    for (const auto& kv : *sw)
      if (std::find(keys.begin(), keys.end(), kv.first) == keys.end()) keys.push_back(kv.first);
  auto value = [](const SweptValues& sw, const std::string& key) {
    for (const auto& [k, v] : sw)
      if (k == key) return v;
    return std::string("-");
  };
  for (const std::string& key : keys) {
    if (key == "controller.kind" || key == "controller.sgn") continue;
    std::set<std::string> distinct;
    for (const SweptValues* sw : runs) distinct.insert(value(*sw, key));
    if (distinct.size() < 2) continue;
    c.keys.push_back(key);
  }
  c.widths.assign(c.keys.size(), 0);
  for (std::size_t k = 0; k < c.keys.size(); ++k) c.widths[k] = c.keys[k].size();
  for (const SweptValues* sw : runs) {
    std::vector<std::string> row;
    for (std::size_t k = 0; k < c.keys.size(); ++k) {
      row.push_back(value(*sw, c.keys[k]));
      c.widths[k] = std::max(c.widths[k], row.back().size());
    }
    c.values.push_back(std::move(row));
  }
  return c;
}

// The header cells of the swept columns (or the units line's blanks), each followed by a space.
std::string swept_header(const SweptColumns& c, bool blank) {
  std::string out;
  for (std::size_t k = 0; k < c.keys.size(); ++k) {
    std::string cell = blank ? std::string() : c.keys[k];
    cell.resize(c.widths[k], ' ');
    out += cell + " ";
  }
  return out;
}

std::string swept_cells(const SweptColumns& c, std::size_t run) {
  std::string out;
  for (std::size_t k = 0; k < c.keys.size(); ++k) {
    std::string cell = c.values[run][k];
    cell.resize(std::max(cell.size(), c.widths[k]), ' ');
    out += cell + " ";
  }
  return out;
}

// Warnings before a study runs: swept keys that change nothing (sweep_check.hpp).
void warn_ineffective_sweeps(const Study& study) {
  if (!prints()) return;
  for (const std::string& w : ineffective_sweep_warnings(study))
    std::fprintf(stderr, "wiresim: warning: %s\n", w.c_str());
}

// How `wiresim check` prints: the full report per distinct reference (full), one line per
// run (brief), or brief when the runs' reports differ in more than the controller (automatic).
enum class CheckMode { automatic, brief, full };

int cmd_check(const std::string& path, CheckMode mode) {
  const Study study = load(path);
  warn_ineffective_sweeps(study);
  struct Checked {
    const RunSpec* run;
    FeasibilityReport report;
    std::string text;
  };
  std::vector<Checked> checked;
  std::set<std::string> bodies;
  for (const RunSpec& run : study.runs) {
    Checked c{&run, {}, {}};
    try {
      c.report = check_feasibility(run.scenario, 1e-3, 0.0);
    } catch (const std::domain_error& e) {
      std::fprintf(stderr, "wiresim: error: %s:%d: key 'geometry': %s\n", study.path.c_str(),
                   study.line_of("geometry"), e.what());
      return 2;
    }
    c.text = format_report(run.scenario, c.report);
    bodies.insert(c.text.substr(c.text.find('\n') + 1));
    checked.push_back(std::move(c));
  }
  const bool brief =
      mode == CheckMode::brief || (mode == CheckMode::automatic && bodies.size() > 1);
  bool all_feasible = true;
  if (brief) {
    std::vector<const SweptValues*> sw;
    for (const Checked& c : checked) sw.push_back(&c.run->swept);
    const SweptColumns cols = swept_columns(sw);
    std::printf(
        "feasibility of study '%s', one line per run: feedforward with the true parameters "
        "on a 1 ms grid\n",
        study.name.c_str());
    std::printf("%-10s %-17s %s%10s %4s %10s %4s %9s  %s\n", "run", "controller",
                swept_header(cols, false).c_str(), "min t[N]", "wire", "max t[N]", "wire",
                "cond_2(B)", "verdict");
    for (std::size_t r = 0; r < checked.size(); ++r) {
      const Checked& c = checked[r];
      int lo = 0, hi = 0;
      for (int i = 1; i < 3; ++i) {
        if (c.report.wires[i].min_tension < c.report.wires[lo].min_tension) lo = i;
        if (c.report.wires[i].max_tension > c.report.wires[hi].max_tension) hi = i;
      }
      std::string verdict = c.report.feasible() ? "FEASIBLE" : "INFEASIBLE";
      if (!c.report.feasible()) {
        std::string v;
        for (const std::string& x : c.report.violations) v += (v.empty() ? "" : "; ") + x;
        verdict += " (" + v + ")";
      }
      all_feasible = all_feasible && c.report.feasible();
      if (c.run->scenario.plant.kind == PlantKind::elastic) {
        const ElasticStability st = elastic_stability_at_start(c.run->scenario);
        if (!st.stable_servos() || !st.stable_held()) {
          verdict += std::string("; elastic plant unstable at t = 0 (") +
                     (st.stable_held() ? "servo" : "passive") + " mode)";
          all_feasible = false;
        } else {
          verdict += "; elastic plant stable at t = 0";
        }
      }
      std::printf("%-10s %-17s %s%10.2f %4d %10.2f %4d %9.3f  %s\n", c.run->id.c_str(),
                  kind_name(c.run->scenario), swept_cells(cols, r).c_str(),
                  c.report.wires[lo].min_tension, lo + 1, c.report.wires[hi].max_tension, hi + 1,
                  c.report.worst_condition, verdict.c_str());
    }
    return all_feasible ? 0 : 1;
  }
  std::set<std::string> printed;
  for (const Checked& c : checked) {
    const RunSpec& run = *c.run;
    const FeasibilityReport& r = c.report;
    const std::string& text = c.text;
    // Runs that differ only in the controller share one report.
    const std::string body = text.substr(text.find('\n') + 1);
    if (!printed.insert(body).second) continue;
    if (study.runs.size() > 1) {
      std::printf("[%s", run.id.c_str());
      for (const auto& [k, v] : run.swept) std::printf(" %s=%s", k.c_str(), v.c_str());
      std::printf("] ");
    }
    std::fputs(text.c_str(), stdout);
    all_feasible = all_feasible && r.feasible();
    if (run.scenario.plant.kind == PlantKind::elastic) {
      // MODEL.md §11 design checks on the physical plant.
      const ElasticStability st = elastic_stability_at_start(run.scenario);
      std::printf(
          "  elastic plant at t = 0: max Re(eig) %.4g /s with the servos (rho %.4g), "
          "%.4g /s with the servos held (rho %.4g); largest |n.s| %.3f (wire %d)\n",
          st.max_real_servos, st.radius_servos, st.max_real_held, st.radius_held, st.max_alignment,
          st.alignment_wire + 1);
      if (!st.stable_servos() || !st.stable_held()) {
        std::printf("  verdict: unstable at t = 0 (%s mode: %s)\n",
                    st.stable_held() ? "servo" : "passive",
                    st.stable_held() ? st.mode_servos.c_str() : st.mode_held.c_str());
        all_feasible = false;
      } else {
        std::printf("  verdict: stable at t = 0\n");
      }
    }
  }
  return all_feasible ? 0 : 1;
}

/// The summary table; `labels[i]` names run i's controller; `verdicts[i]`, when given, is run
/// i's physical-limits verdict (printed instead of the bare push/travel flags).
/// `swept` gives the swept values to show after the controller (swept_columns).
void print_summary_table(const std::vector<RunSummary>& runs,
                         const std::vector<std::string>& labels, const SweptColumns& swept,
                         const std::vector<LimitsVerdict>* verdicts = nullptr) {
  std::printf("\n%-10s %-17s %s%-13s %10s %10s %10s %10s %9s %6s %8s %7s %8s %8s\n", "run",
              "controller", swept_header(swept, false).c_str(), "status", "rms|e_x|", "max|e_x|",
              "rms|e_th|", "max|e_th|", "min t[N]", "events", "slide[s]", "steps", "rhs",
              "wall[ms]");
  std::printf("%-10s %-17s %s%-13s %10s %10s %10s %10s\n", "", "",
              swept_header(swept, true).c_str(), "", "m", "m", "rad", "rad");
  for (std::size_t i = 0; i < runs.size(); ++i) {
    const RunSummary& s = runs[i];
    double slide = 0.0;
    for (double v : s.sliding_time) slide += v;
    std::printf(
        "%-10s %-17s %s%-13s %10.3e %10.3e %10.3e %10.3e %9.2f %6ld %8.2f %7ld %8ld %8.1f\n",
        s.id.c_str(), labels[i].c_str(), swept_cells(swept, i).c_str(), to_string(s.status),
        s.metrics.rms_position, s.metrics.max_position, s.metrics.rms_attitude,
        s.metrics.max_attitude, s.assumptions.min_tension, s.stats.events, slide, s.stats.steps,
        s.stats.rhs_evals, s.wall_time * 1e3);
  }
  for (std::size_t i = 0; i < runs.size(); ++i) {
    const RunSummary& s = runs[i];
    if (s.status != RunStatus::ok) std::printf("  %s: %s\n", s.id.c_str(), s.message.c_str());
    const Assumptions& a = s.assumptions;
    if (verdicts && !(*verdicts)[i].ok())
      std::printf("  %s: %s\n", s.id.c_str(), (*verdicts)[i].text().c_str());
    if (verdicts) {
      // the wire and trolley items are in the verdict
    } else if (!a.wires_pulling)
      std::printf(
          "  %s: a wire would have to push (min signed tension %.2f N, wire %d, t = %.3f s)\n",
          s.id.c_str(), a.min_tension, a.min_tension_wire + 1, a.min_tension_time);
    if (!verdicts && !a.trolleys_on_rails)
      std::printf("  %s: a trolley left its travel\n", s.id.c_str());
    if (!a.loads_within_bounds)
      std::printf("  %s: the true loads left the robust bounds (worst |p - p_bar| / P = %.3f)\n",
                  s.id.c_str(), a.worst_bound_ratio);
    if (a.projection_active)
      std::printf("  %s: parameter projection was active (%ld clips)\n", s.id.c_str(),
                  a.projection_clips);
  }
}

// The per-point statistics of a Monte Carlo study (the same numbers as /monte_carlo/statistics).
void print_monte_carlo(const Study& study, const std::vector<RunSummary>& summaries) {
  const MonteCarloSpec& mc = study.monte_carlo;
  const auto stats = monte_carlo_statistics(study, summaries);
  const int pct = static_cast<int>(std::lround(100 * mc.confidence));
  std::printf("\nMonte Carlo: %u samples x %d sweep points, seed %llu, %s; intervals at %d %%\n",
              mc.samples, mc.points, static_cast<unsigned long long>(mc.seed),
              mc.latin_hypercube ? "Latin hypercube" : "plain sampling", pct);
  for (const auto& ps : stats) {
    std::string swept;
    for (const auto& [k, v] : ps.swept) swept += " " + k + "=" + v;
    std::printf("\npoint %d%s: %d samples, %d invalid, %d ok, %d failed\n", ps.point, swept.c_str(),
                ps.samples, ps.invalid, ps.ok, ps.failed);
    std::printf("  %-14s %11s %11s %11s %11s %11s  (runs ok)\n", "error", "mean", "q05", "q50",
                "q95", "max");
    for (const auto& e : ps.errors)
      std::printf("  %-14s %11.3e %11.3e %11.3e %11.3e %11.3e  %d %s\n", e.name.c_str(), e.mean,
                  e.quantiles[0], e.quantiles[2], e.quantiles[4], e.max, e.runs, e.unit.c_str());
    std::printf("  %-14s %12s %9s  %-22s %s\n", "limit broken", "runs", "p", "Wilson",
                "Clopper-Pearson");
    for (const auto& l : ps.limits) {
      char counts[32], w[48], cp[48];
      std::snprintf(counts, sizeof counts, "%d/%d", l.broken, l.runs);
      std::snprintf(w, sizeof w, "[%.4f, %.4f]", l.wilson.lower, l.wilson.upper);
      std::snprintf(cp, sizeof cp, "[%.4f, %.4f]", l.clopper_pearson.lower,
                    l.clopper_pearson.upper);
      std::printf("  %-14s %12s %9.4f  %-22s %s\n", l.name.c_str(), counts, l.fraction, w, cp);
    }
  }
}

int cmd_run(const std::string& path, std::string output, bool output_given, bool dry_run,
            bool resume, bool force, bool strict, int threads, bool quiet, bool progress,
            const std::string& shard, const std::string& only_run,
            const std::string& command_line) {
  // -o is checked before anything is loaded or run (issue 10, defect 3).
  if (output_given) check_output_location(output);
  Study study = load(path);  // prints the study's warnings
  warn_ineffective_sweeps(study);
  if (!only_run.empty()) select_run(study, only_run);
  int shard_index = 0, shard_count = 1;
  if (!shard.empty()) {
    char rest = 0;
    if (std::sscanf(shard.c_str(), "%d/%d%c", &shard_index, &shard_count, &rest) != 2 ||
        shard_count < 1 || shard_index < 0 || shard_index >= shard_count)
      throw std::runtime_error("--shard " + shard + ": expected K/N with 0 <= K < N (e.g. 0/4)");
  }
  if (dry_run) {
    std::printf("study '%s': %zu runs\n", study.name.c_str(), study.runs.size());
    for (const RunSpec& r : study.runs) {
      std::printf("%s", r.id.c_str());
      for (const auto& [k, v] : r.swept) std::printf("  %s=%s", k.c_str(), v.c_str());
      std::printf("\n");
    }
    return 0;
  }
  if (output.empty())
    output = "results/" + study.name + (only_run.empty() ? "" : "-" + study.runs[0].id) + ".h5";
#ifdef WIRESIM_HAVE_MPI
  // Under MPI one thread per rank unless -j or OMP_NUM_THREADS says otherwise (docs/batch.md).
  if (g_mpi && threads == 0 && !std::getenv("OMP_NUM_THREADS")) threads = 1;
  if (!prints()) quiet = true;
#endif
  BatchOptions opt;
  opt.output = output;
  opt.threads = threads;
  opt.resume = resume;
  opt.force = force;
  const bool tty = isatty(STDERR_FILENO);
  const bool show_progress = !quiet && (progress || tty);
  if (show_progress)
    opt.progress = [tty](const BatchProgress& p) {
      std::fprintf(stderr,
                   "%s[wiresim] %d/%d runs done (%d reused), %d failed, %.1f runs/s, %s left%s",
                   tty ? "\r" : "", p.done, p.total, p.reused, p.failed, p.runs_per_second,
                   format_duration(p.seconds_left).c_str(), tty ? "   " : "\n");
    };
  opt.command_line = command_line;
  opt.stop = &g_stop;
  opt.shard_index = shard_index;
  opt.shard_count = shard_count;
  std::signal(SIGINT, on_sigint);
#ifdef WIRESIM_HAVE_MPI
  const BatchReport rep = g_mpi ? mpi::run_study_mpi(study, opt, *g_mpi) : run_study(study, opt);
  if (!prints()) return rep.interrupted ? 130 : rep.failed > 0 ? 3 : 0;
#else
  const BatchReport rep = run_study(study, opt);
#endif
  if (rep.already_finished) {
    std::printf("%s is already finished (%d runs of this study); nothing to do\n",
                rep.output.c_str(), rep.total);
    return 0;
  }
  if (show_progress && tty) std::fprintf(stderr, "\n");
  // The physical-limits verdict of every completed run (limits.hpp).
  std::map<std::string, const RunSpec*> by_id;
  for (const auto& r : study.runs) by_id[r.id] = &r;
  std::vector<LimitsVerdict> verdicts;
  std::vector<std::string> ids;
  int violating = 0;
  for (const auto& s : rep.summaries) {
    const auto it = by_id.find(s.id);
    verdicts.push_back(it != by_id.end() ? physical_limits(it->second->scenario.geometry, s)
                                         : LimitsVerdict{});
    ids.push_back(s.id);
    violating += verdicts.back().ok() ? 0 : 1;
  }
  if (!quiet || rep.failed > 0 || (strict && violating > 0)) {
    std::vector<std::string> labels;
    for (const auto& s : rep.summaries) {
      const auto it = by_id.find(s.id);
      labels.emplace_back(it != by_id.end() ? kind_name(it->second->scenario) : "?");
    }
    std::vector<const SweptValues*> sw;
    const SweptValues none;
    for (const auto& x : rep.summaries) {
      const auto it = by_id.find(x.id);
      sw.push_back(it != by_id.end() ? &it->second->swept : &none);
    }
    print_summary_table(rep.summaries, labels, swept_columns(sw), &verdicts);
  }
  if (violating > 0) {
    std::printf("\nphysical limits: %d of %d runs violated them\n", violating, rep.total);
    for (const std::string& line : limits_report(ids, verdicts, rep.total))
      std::printf("  %s\n", line.c_str());
  }
  if (rep.interrupted) {
    std::fprintf(stderr,
                 "wiresim: interrupted: %d of %d runs done and kept in %s; finish with "
                 "'wiresim run %s%s%s --resume -o %s'\n",
                 rep.completed, rep.total, rep.work_dir.c_str(), path.empty() ? "" : path.c_str(),
                 only_run.empty() ? "" : " --run ", only_run.c_str(), output.c_str());
    return 130;
  }
  if (rep.sharded) {
    std::printf(
        "\nshard %d/%d: its runs are done (%d of %d in %s, %d failed), %.2f s. Gather every "
        "shard's %s/run-*.h5 into one %s/ and run 'wiresim run %s --resume -o %s' to assemble.\n",
        shard_index, shard_count, rep.completed, rep.total, rep.work_dir.c_str(), rep.failed,
        rep.wall_time, rep.work_dir.c_str(), rep.work_dir.c_str(), path.c_str(), output.c_str());
    return rep.failed > 0 ? 3 : 0;
  }
  if (study.monte_carlo.enabled && rep.summaries.size() == study.runs.size())
    print_monte_carlo(study, rep.summaries);
  std::printf("\n%d runs (%d reused), %d failed, %d broke physical limits, %.2f s; results: %s\n",
              rep.total, rep.reused, rep.failed, violating, rep.wall_time, rep.output.c_str());
  if (rep.failed > 0) return 3;
  return strict && violating > 0 ? 4 : 0;
}

// wiresim inspect --verify: read every dataset and attribute; a damaged file exits 2 (bad
// input), naming every object that cannot be read. The report goes to `out`.
bool verify_file(const std::string& path, std::FILE* out) {
  const FileCheck c = verify_results_file(path);
  for (const std::string& p : c.problems)
    std::fprintf(stderr, "wiresim: error: %s: %s\n", path.c_str(), p.c_str());
  if (!c.ok()) {
    std::fprintf(stderr,
                 "wiresim: error: %s is damaged: %zu problem(s) in %ld datasets and %ld "
                 "attributes\n",
                 path.c_str(), c.problems.size(), c.datasets, c.attributes);
    return false;
  }
  std::fprintf(out, "verify: %s: every dataset (%ld, %.1f MB) and attribute (%ld) read back\n",
               path.c_str(), c.datasets, static_cast<double>(c.bytes) / 1e6, c.attributes);
  return true;
}

// wiresim inspect: what a result file holds (provenance, the summary of every run); --csv
// writes /summary as CSV instead; --verify first reads the whole file.
int cmd_inspect(const std::string& path, bool show_study, bool csv, bool verify) {
  if (verify && !verify_file(path, csv ? stderr : stdout)) return 2;
  if (csv) {
    const std::string text = summary_csv(path);
    std::fwrite(text.data(), 1, text.size(), stdout);
    return std::fflush(stdout) == 0 ? 0 : 2;
  }
  const StudyFileContents f = read_study_file(path);
  const Provenance& p = f.provenance;
  std::printf("%s: %s, %zu runs\n", path.c_str(), f.format.c_str(), f.runs.size());
  std::printf("study      %s\nengine     wiresim %s (%s)\ncreated    %s\ncommand    %s\n",
              p.study_path.c_str(), p.engine_version.c_str(), p.git_revision.c_str(),
              p.created.c_str(), p.command_line.c_str());
  std::vector<std::string> labels;
  for (const auto& swept : f.swept) {
    std::string kind = "-", sgn;
    for (const auto& [k, v] : swept) {
      if (k == "controller.kind") kind = v;
      if (k == "controller.sgn") sgn = v;
    }
    // The same names as `run` prints (kind_name), from the swept values when they were swept.
    if (sgn == "sampled")
      labels.push_back(kind + "/sampled");
    else if (kind == "robust")
      labels.push_back(sgn == "boundary_layer" ? "robust/layer" : "robust/filippov");
    else
      labels.push_back(kind);
  }
  std::vector<const SweptValues*> sw;
  for (const auto& x : f.swept) sw.push_back(&x);
  print_summary_table(f.runs, labels, swept_columns(sw));
  if (show_study) std::printf("\n--- study text ---\n%s", p.study_text.c_str());
  return 0;
}

#ifdef WIRESIM_HAVE_TUNER
// wiresim tune: the gain tuner (docs/tuning.md). --gradient-check only compares the gradient
// at the two steps of the tuning file, at the starting gains, without solving.
int cmd_tune(const std::string& path, int threads, bool gradient_only, bool progress,
             std::string results) {
  const TuneSpec spec = load_tune(path);
  const int n = threads > 0 ? threads : 1;
  if (gradient_only) {
    std::vector<double> start;
    for (const TuneVariable& v : spec.variables) start.push_back(v.start);
    // With tune.gradient = "sensitivities": the exact gradient against central differences
    // at relative_step; else central differences at relative_step and check_step.
    const bool exact = spec.gradient == TuneGradient::sensitivities;
    const GradientComparison g =
        exact ? compare_gradients(spec, start, 0.0, spec.relative_step, n,
                                  TuneGradient::sensitivities)
              : compare_gradients(spec, start, spec.relative_step, spec.check_step, n);
    if (exact)
      std::printf(
          "gradient dF/dx at the start, rtol %g, by sensitivities (%.1f s) and central "
          "differences at relative step %g (%.1f s):\n",
          spec.rtol, g.time_a, g.step_b, g.time_b);
    else
      std::printf("gradient dF/dx at the start, rtol %g, relative steps %g and %g (%.1f s):\n",
                  spec.rtol, g.step_a, g.step_b, g.wall_time);
    for (std::size_t i = 0; i < g.gradient_a.size(); ++i)
      std::printf("  %-34s %s%14.6e %14.6e\n", spec.variables[i].key.c_str(),
                  spec.variables[i].log ? "(log) " : "      ", g.gradient_a[i], g.gradient_b[i]);
    std::printf("|g_a - g_b| / |g| = %.3e\n", g.relative_difference);
    return 0;
  }
  TuneOptions opt;
  opt.threads = n;
  opt.progress = progress;
  const TuneReport rep = tune(spec, opt);
  std::fputs(rep.text(spec).c_str(), stdout);
  {
    std::ofstream out(spec.output, std::ios::binary | std::ios::trunc);
    out << gains_fragment(spec, rep.tuned);
    if (!out) throw std::runtime_error("cannot write " + spec.output);
  }
  if (results.empty()) results = spec.results;
  write_tune_file(results, spec, rep);
  std::printf("\ntuned gains: %s\nreport: %s\n", spec.output.c_str(), results.c_str());
  return 0;
}
#endif

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"wiresim: stiff-ODE batch simulation of wire-suspended parallel manipulators"};
  app.set_version_flag("--version", std::string(wiresim::kVersion) + " (" +
                                        wiresim::kGitRevision + "); " + WIRESIM_SUNDIALS_BUILD);
  app.require_subcommand(0, 1);
  std::string command_line;
  for (int i = 0; i < argc; ++i) command_line += (i ? " " : "") + std::string(argv[i]);

  std::string study_path, output;
  bool dry_run = false, resume = false, quiet = false, progress = false;
  int threads = 0;
  // A file that grows past RLIMIT_FSIZE (or a full disk) must give EFBIG/ENOSPC from write(),
  // reported with the file, not a signal that kills the process mid-file.
  std::signal(SIGXFSZ, SIG_IGN);
  auto* run = app.add_subcommand(
      "run", "run a study (default: the embedded paper scenario, both controllers)");
  run->add_option("study", study_path, "study file (TOML), or a results file (HDF5) to rerun")
      ->check(CLI::ExistingFile);
  auto* output_option =
      run->add_option("-o,--output", output, "result file (HDF5); default results/<study name>.h5");
  run->add_flag("--dry-run", dry_run, "list the runs without running them");
  run->add_flag("--resume", resume, "finish an interrupted study, keeping its completed runs");
  bool force = false;
  run->add_flag("--force", force, "replace an existing output file");
  bool strict = false;
  run->add_flag("--strict", strict,
                "exit 4 when every run is ok but some broke a physical limit (pushing wire, "
                "trolley past its travel)");
  run->add_option("-j,--threads", threads, "threads (default: all cores)")
      ->check(CLI::NonNegativeNumber);
  run->add_flag("-q,--quiet", quiet, "no progress and no table (errors still print)");
  run->add_flag("--progress", progress, "progress on stderr even when it is not a terminal");
  std::string only_run;
  run->add_option("--run", only_run,
                  "only this run (run-00044 or 44), with every channel; STUDY may be a results "
                  "file: its stored study text is rerun");
  std::string shard;
  run->add_option("--shard", shard,
                  "K/N: run only runs with index % N == K (one machine of N); --resume assembles");

  std::string check_path;
  auto* check = app.add_subcommand(
      "check", "feasibility of a study's reference: tensions, trolley travel, cond_2(B)");
  check->add_option("study", check_path, "study file (TOML)")->check(CLI::ExistingFile);
  bool check_brief = false, check_full = false;
  auto* brief_flag = check->add_flag(
      "--brief", check_brief,
      "one line per run with its swept values (the default when the runs' references differ)");
  check->add_flag("--full", check_full, "the full report of every distinct reference")
      ->excludes(brief_flag);

#ifdef WIRESIM_HAVE_TUNER
  std::string tune_path, tune_results;
  int tune_threads = 1;
  bool gradient_only = false, tune_progress = false;
  auto* tune = app.add_subcommand("tune", "fit controller gains over training scenarios (Ceres)");
  tune->add_option("tuning", tune_path, "tuning file (TOML)")->required()->check(CLI::ExistingFile);
  tune->add_option("-j,--threads", tune_threads, "threads for the residual evaluations (default 1)")
      ->check(CLI::PositiveNumber);
  tune->add_option("-o,--output", tune_results, "HDF5 report (default: tune.results)");
  tune->add_flag(
      "--gradient-check", gradient_only,
      "only compare the gradient at the start (two relative steps, or with tune.gradient = "
      "\"sensitivities\" the exact gradient against central differences)");
  tune->add_flag("--progress", tune_progress, "Ceres' per-iteration log");
#endif

  std::string keys_prefix;
  auto* keys = app.add_subcommand(
      "keys", "list every study key: type, unit, range, default, whether it can be swept");
  keys->add_option("prefix", keys_prefix,
                   "only keys equal to or under this one (\"controller\"; \"tune\": the tuning "
                   "file's keys)");

  std::string inspect_path;
  bool show_study = false;
  auto* inspect = app.add_subcommand("inspect", "show a result file: provenance and run summaries");
  inspect->add_option("results", inspect_path, "study file (HDF5)")
      ->required()
      ->check(CLI::ExistingFile);
  inspect->add_flag("--study", show_study, "also print the study file's text");
  bool inspect_csv = false, inspect_verify = false;
  inspect->add_flag("--csv", inspect_csv, "write /summary as CSV to stdout (nothing else)");
  inspect->add_flag("--verify", inspect_verify,
                    "read every dataset and attribute first; a damaged file exits 2");

  // Every command-line error exits 2 (issue 10), like every study error: an unknown option, a
  // missing study file (CLI11 names it), a bad number. --help and --version exit 0.
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);  // prints the help text, or the error naming the argument
    return rc == 0 ? 0 : 2;
  }
#ifdef WIRESIM_HAVE_MPI
  if (*run && !dry_run && wiresim::mpi::launched_by_mpi()) {
    try {
      g_mpi = std::make_unique<wiresim::mpi::Session>(argc, argv);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "wiresim: error: %s\n", e.what());
      return 2;
    }
  }
#endif
  try {
    if (*check)
      return cmd_check(check_path, check_brief  ? CheckMode::brief
                                   : check_full ? CheckMode::full
                                                : CheckMode::automatic);
    if (*keys) return cmd_keys(keys_prefix);
    if (*inspect) return cmd_inspect(inspect_path, show_study, inspect_csv, inspect_verify);
#ifdef WIRESIM_HAVE_TUNER
    if (*tune) return cmd_tune(tune_path, tune_threads, gradient_only, tune_progress, tune_results);
#endif
    return cmd_run(study_path, output, output_option->count() > 0, dry_run, resume, force, strict,
                   threads, quiet, progress, shard, only_run, command_line);
  } catch (const wiresim::StudyError& e) {
    if (prints()) std::fprintf(stderr, "wiresim: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    if (prints()) std::fprintf(stderr, "wiresim: error: %s\n", e.what());
    return 2;
  }
}
