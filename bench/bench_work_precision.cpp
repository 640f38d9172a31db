// Work-precision data (issue 11, as in SciMLBenchmarks): for each realisation of the paper run
// (ideal plant) and each integrator, the error against a tight reference and the CPU time, over
// rtol = 1e-3 .. 1e-10 (atol = 1e-3 rtol). Writes CSV (stdout or the file given); drawn by
// scripts/plot_work_precision.py into docs/img/work_precision_*.png.
//
//   build/bench/wiresim_work_precision [out.csv] [horizon_s] [ideal|elastic|all]
//
// Error: max over the 10 ms output grid of |q - q_ref| (m and rad together, as the metrics).
// Reference: BDF at rtol 1e-12 / atol 1e-15 (continuous realisations); the sampled one ERK at
// 1e-12 (BDF there costs minutes and agrees to ~1e-10). CPU time: the fastest of repeated runs
// (at least 3, or 0.3 s of runs), std::clock (process CPU time, one thread).
// Methods: bdf (CVODE, difference-quotient Jacobian: the ideal plant has no exact one), adams,
// erk (ARKODE Dormand-Prince 5(4)), dirk (ARKODE, default 4th-order DIRK, difference-quotient
// Jacobian). A run that fails (or takes more than 20 s) is written with its status.
// The elastic plant (the MODEL.md section 11 rig, rig_scenario(): adaptive, boundary layer, and
// the sampled robust controller at 1 kHz with sat(s_k / phi) in the samples, the 10 s run of
// BM_RigRunRobustSampled1kLayer) with the same methods, BDF both with the plant's exact Jacobian
// ("bdf") and with CVODE's difference quotients ("bdf_dq"); references as above (BDF with the
// exact Jacobian for the continuous realisations).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <vector>

#include "wiresim/scenario.hpp"
#include "wiresim/simulation.hpp"

using namespace wiresim;

namespace {

struct Realisation {
  const char* name;
  ControllerKind kind;
  SwitchRealisation r;
  SampleSwitching sample_switching = SampleSwitching::sgn;  // sampled: sgn(s_k) or sat(s_k/phi)
};

struct Method {
  const char* name;
  IntegratorMethod method;
  bool difference_quotients;  // BDF with CVODE's quotients although the plant has a Jacobian
};

std::vector<double> positions(const RunResult& r) {
  const Channel* q = r.find("q");
  return q ? q->data : std::vector<double>{};
}

double cpu_seconds() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }

// One plant's realisations and methods over rtol = 1e-3 .. 1e-10.
void sweep(FILE* out, const char* plant, bool rig, const std::vector<Realisation>& realisations,
           const std::vector<Method>& methods, double horizon) {
  for (const Realisation& re : realisations) {
    Scenario s = rig ? rig_scenario(re.kind, re.r) : paper_scenario();
    s.controller.kind = re.kind;
    s.controller.realisation = re.r;
    s.controller.sample_switching = re.sample_switching;
    s.solver.horizon = std::min(horizon, s.solver.horizon);
    s.solver.max_steps = 20000000;
    s.output.interval = 0.01;
    Scenario ref = s;
    ref.solver.method =
        re.r == SwitchRealisation::sampled ? IntegratorMethod::erk : IntegratorMethod::bdf;
    ref.solver.rtol = 1e-12;
    ref.solver.atol = 1e-15;
    const std::vector<double> qref = positions(simulate(ref));
    for (const Method& m : methods) {
      bool too_slow = false;
      for (int e = 3; e <= 10; ++e) {
        const double rtol = std::pow(10.0, -e);
        Scenario t = s;
        t.solver.method = m.method;
        t.solver.difference_quotient_jacobian = m.difference_quotients;
        t.solver.rtol = rtol;
        t.solver.atol = 1e-3 * rtol;
        if (too_slow) {
          std::fprintf(out, "%s,%s,%s,%.0e,,,,,skipped (slower than 20 s at a looser rtol),\n",
                       plant, re.name, m.name, rtol);
          continue;
        }
        RunResult r;
        double best = 1e300, spent = 0.0;
        for (int rep = 0; rep < 50 && (rep < 3 || spent < 0.3); ++rep) {
          const double c0 = cpu_seconds();
          r = simulate(t);
          const double c = cpu_seconds() - c0;
          best = std::min(best, c);
          spent += c;
          if (c > 2.0) break;  // one run is enough for a slow one
        }
        if (best > 20.0) too_slow = true;
        const std::vector<double> q = positions(r);
        double err = 0.0;
        for (std::size_t k = 0; k < std::min(q.size(), qref.size()); ++k)
          err = std::max(err, std::abs(q[k] - qref[k]));
        const bool ok = r.summary.status == RunStatus::ok && q.size() == qref.size();
        std::fprintf(out, "%s,%s,%s,%.0e,%.6e,%.6e,%ld,%ld,%s,%.12g\n", plant, re.name, m.name,
                     rtol, err, best, r.summary.stats.steps, r.summary.stats.rhs_evals,
                     ok ? "ok" : "failed", r.summary.metrics.rms_position);
        std::fflush(out);
      }
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  const char* usage = "usage: %s [out.csv] [horizon_s] [ideal|elastic|all]\n";
  // An option (-h, --help) or a malformed argument is not taken for a file name or a horizon.
  if (argc > 4 || (argc > 1 && argv[1][0] == '-')) {
    std::fprintf(stderr, usage, argv[0]);
    return 2;
  }
  char* end = nullptr;
  const double horizon = argc > 2 ? std::strtod(argv[2], &end) : 10.0;
  const std::string which = argc > 3 ? argv[3] : "all";
  if ((argc > 2 && (end == argv[2] || *end != '\0' || !(horizon > 0.0))) ||
      (which != "all" && which != "ideal" && which != "elastic")) {
    std::fprintf(stderr, usage, argv[0]);
    return 2;
  }
  FILE* out = argc > 1 ? std::fopen(argv[1], "w") : stdout;
  if (!out) {
    std::fprintf(stderr, "%s: cannot write %s\n", argv[0], argv[1]);
    return 1;
  }
  std::fprintf(out,
               "plant,realisation,method,rtol,error,cpu_s,steps,rhs_evals,status,rms_position\n");
  // The methods of both plants; the elastic plant also runs BDF with difference quotients.
  const std::vector<Method> methods = {{"bdf", IntegratorMethod::bdf, false},
                                       {"adams", IntegratorMethod::adams, false},
                                       {"erk", IntegratorMethod::erk, false},
                                       {"dirk", IntegratorMethod::dirk, false}};
  std::vector<Method> elastic_methods = methods;
  elastic_methods.insert(elastic_methods.begin() + 1, {"bdf_dq", IntegratorMethod::bdf, true});
  if (which == "all" || which == "ideal")
    sweep(out, "ideal", false,
          {{"adaptive", ControllerKind::adaptive, SwitchRealisation::filippov},
           {"robust_filippov", ControllerKind::robust, SwitchRealisation::filippov},
           {"robust_boundary_layer", ControllerKind::robust, SwitchRealisation::boundary_layer},
           {"robust_sampled_1k", ControllerKind::robust, SwitchRealisation::sampled}},
          methods, horizon);
  if (which == "all" || which == "elastic")
    sweep(out, "elastic", true,
          {{"adaptive", ControllerKind::adaptive, SwitchRealisation::boundary_layer},
           {"robust_boundary_layer", ControllerKind::robust, SwitchRealisation::boundary_layer},
           {"robust_sampled_1k_layer", ControllerKind::robust, SwitchRealisation::sampled,
            SampleSwitching::boundary_layer}},
          elastic_methods, horizon);
  if (out != stdout) std::fclose(out);
  return 0;
}
