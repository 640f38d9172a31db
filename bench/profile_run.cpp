// One realisation run N times, for profilers (valgrind callgrind, perf): the instruction count
// of a run is deterministic, unlike its time on a shared machine (docs/performance.md).
//
//   wiresim_profile_run NAME [N] [--series] [--method auto|bdf|adams|erk|dirk]
//                       [--linear-solver auto|sundials|eigen|schur] [--plain-kernels]
//                       [--wire-solve reduced|full]
//                       [--rtol R] [--dump FILE]
//                       [--hermite-degree D] [--max-order Q] [--lsetup-frequency N]
//                       [--jac-frequency N] [--nonlin-coef C]
//   valgrind --tool=callgrind --toggle-collect='wiresim::simulate*' wiresim_profile_run
//   rig_adaptive
//
// NAME: paper_adaptive, paper_filippov, paper_layer, paper_sampled (MODEL.md §9) or
// rig_adaptive, rig_layer, rig_sampled (the §11 rig, rig_scenario()). Prints the solver's
// counters of the last run and the mean wall and CPU time per run.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>

#include "wiresim/scenario.hpp"
#include "wiresim/simulation.hpp"

namespace {

double cpu_now() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

bool scenario_by_name(const std::string& name, wiresim::Scenario& s) {
  using wiresim::ControllerKind;
  using wiresim::SwitchRealisation;
  const bool rig = name.rfind("rig_", 0) == 0;
  const std::string r = name.substr(name.find('_') + 1);
  ControllerKind kind = ControllerKind::robust;
  SwitchRealisation real = SwitchRealisation::filippov;
  if (r == "adaptive") {
    kind = ControllerKind::adaptive;
    real = rig ? SwitchRealisation::boundary_layer : SwitchRealisation::filippov;
  } else if (r == "filippov") {
    real = SwitchRealisation::filippov;
  } else if (r == "layer") {
    real = SwitchRealisation::boundary_layer;
  } else if (r == "sampled") {
    real = SwitchRealisation::sampled;
  } else {
    return false;
  }
  if (rig) {
    s = wiresim::rig_scenario(kind, real);
  } else if (name.rfind("paper_", 0) == 0) {
    s = wiresim::paper_scenario();
    s.controller.kind = kind;
    s.controller.realisation = real;
  } else {
    return false;
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(
        stderr,
        "usage: %s NAME [N] [--series] [--method M] [--linear-solver L] [--wire-solve W] "
        "[--plain-kernels]\n",
        argv[0]);
    return 2;
  }
  wiresim::Scenario s;
  if (!scenario_by_name(argv[1], s)) {
    std::fprintf(stderr, "unknown run '%s'\n", argv[1]);
    return 2;
  }
  int n = 1;
  std::string dump;
  wiresim::RunOptions opt;
  opt.record_series = false;
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--series") {
      opt.record_series = true;
    } else if (a == "--rtol" && i + 1 < argc) {
      s.solver.rtol = std::atof(argv[++i]);  // atol stays (the rig's own L, lambda atols follow it)
    } else if (a == "--dump" && i + 1 < argc) {
      dump = argv[++i];  // the stored q series (10 ms), for errors against a reference run
      opt.record_series = true;
    } else if (a == "--plain-kernels") {
      s.solver.fast_kernels = false;  // SUNDIALS' own operations (sundials_fast.hpp)
    } else if (a == "--hermite-degree" && i + 1 < argc) {
      s.solver.hermite_degree = std::atoi(argv[++i]);
    } else if (a == "--max-order" && i + 1 < argc) {
      s.solver.max_order = std::atoi(argv[++i]);
    } else if (a == "--lsetup-frequency" && i + 1 < argc) {
      s.solver.lsetup_frequency = std::atol(argv[++i]);
    } else if (a == "--jac-frequency" && i + 1 < argc) {
      s.solver.jac_eval_frequency = std::atol(argv[++i]);
    } else if (a == "--nonlin-coef" && i + 1 < argc) {
      s.solver.nonlin_conv_coef = std::atof(argv[++i]);
    } else if (a == "--linear-solver" && i + 1 < argc) {
      const std::string l = argv[++i];
      using wiresim::LinearSolverKind;
      s.solver.linear_solver = l == "sundials" ? LinearSolverKind::sundials
                               : l == "eigen"  ? LinearSolverKind::eigen
                               : l == "schur"  ? LinearSolverKind::schur
                                               : LinearSolverKind::automatic;
    } else if (a == "--wire-solve" && i + 1 < argc) {
      const std::string w = argv[++i];
      if (w != "full" && w != "reduced") {
        std::fprintf(stderr, "--wire-solve: reduced or full, not '%s'\n", w.c_str());
        return 2;
      }
      s.solver.wire_solve = w == "full" ? wiresim::WireSolveKind::full
                                        : wiresim::WireSolveKind::reduced;
    } else if (a == "--method" && i + 1 < argc) {
      const std::string m = argv[++i];
      using wiresim::IntegratorMethod;
      s.solver.method = m == "bdf"     ? IntegratorMethod::bdf
                        : m == "adams" ? IntegratorMethod::adams
                        : m == "erk"   ? IntegratorMethod::erk
                        : m == "dirk"  ? IntegratorMethod::dirk
                                       : IntegratorMethod::automatic;
    } else {
      n = std::max(1, std::atoi(a.c_str()));
    }
  }
  wiresim::RunResult r;
  const double c0 = cpu_now();
  const auto t0 = std::chrono::steady_clock::now();
  for (int k = 0; k < n; ++k) r = wiresim::simulate(s, opt);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double cpu = cpu_now() - c0;
  const auto& st = r.summary.stats;
  std::printf(
      "%s: status %d, steps %ld, rhs %ld, jac %ld, setups %ld, roots %ld, restarts %ld, "
      "events %ld, rms %.17g\n",
      argv[1], static_cast<int>(r.summary.status), st.steps, st.rhs_evals, st.jac_evals,
      st.lin_setups, st.root_evals, st.restarts, st.events, r.summary.metrics.rms_position);
  std::printf("per run: wall %.3f ms, cpu %.3f ms (%d runs)\n", 1e3 * wall / n, 1e3 * cpu / n, n);
  if (!dump.empty()) {
    const wiresim::Channel* q = r.find("q");
    std::FILE* f = q ? std::fopen(dump.c_str(), "w") : nullptr;
    if (!f) {
      std::fprintf(stderr, "cannot write %s\n", dump.c_str());
      return 1;
    }
    for (double v : q->data) std::fprintf(f, "%.17g\n", v);
    std::fclose(f);
  }
  return 0;
}
