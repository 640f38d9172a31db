#include "wiresim/feasibility.hpp"

#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "wiresim/rotation.hpp"

namespace wiresim {

Vec6 feedforward_wrench(const Scenario& s, const Load& load, double t) {
  const ReferencePoint ref = reference_at(s.reference, t);
  const Vec3 theta = ref.q.tail<3>();
  const Vec3 theta_dot = ref.q_dot.tail<3>();
  const Mat3 e = euler_rate_matrix(theta);
  Vec6 nu, nu_dot;
  nu << ref.q_dot.head<3>(), e * theta_dot;
  nu_dot << ref.q_ddot.head<3>(),
      euler_rate_matrix_derivative(theta, theta_dot) * theta_dot + e * ref.q_ddot.tail<3>();
  return inverse_dynamics(s.body, rotation_matrix(theta), nu, nu_dot, load.at(t));
}

FeasibilityReport check_feasibility(const Scenario& s, double step, double horizon) {
  FeasibilityReport r;
  r.step = step;
  r.horizon = horizon > 0.0 ? horizon : s.solver.horizon;
  const Load load(s.loads, walking_frame(s.reference.start, s.reference.goal));
  const long n = std::lround(r.horizon / step);
  for (long k = 0; k <= n; ++k) {
    const double t = k * step;
    const ReferencePoint ref = reference_at(s.reference, t);
    r.max_pitch = std::max(r.max_pitch, std::abs(ref.q(4)));
    const Mat3 rot = rotation_matrix(ref.q.tail<3>());
    const WireFrame frame = wire_frame(s.geometry, ref.q.head<3>(), rot);
    const Mat9 b = distribution_matrix(frame);
    const double cond = condition_number(b);
    if (!std::isfinite(cond) || cond > 1e12) {
      char buf[160];
      std::snprintf(buf, sizeof buf,
                    "the distribution matrix B is singular at t = %.3f s (cond = %.3g): "
                    "a wire plane is degenerate for this geometry",
                    t, cond);
      throw std::domain_error(buf);
    }
    if (cond > r.worst_condition) {
      r.worst_condition = cond;
      r.worst_condition_time = t;
    }
    const Vec9 u = wire_tension_vectors(b, feedforward_wrench(s, load, t));
    const auto wires = solve_wires(s.geometry, frame, u);
    for (int i = 0; i < 3; ++i) {
      const WireState& w = wires[i];
      WireExtremes& e = r.wires[i];
      if (w.degeneracy != WireDegeneracy::none) {
        if (!e.degenerate) e.degenerate_time = t;
        e.degenerate = true;
      }
      if (w.signed_tension < e.min_tension) {
        e.min_tension = w.signed_tension;
        e.min_tension_time = t;
      }
      if (w.tension > e.max_tension) {
        e.max_tension = w.tension;
        e.max_tension_time = t;
      }
      if (w.degeneracy == WireDegeneracy::none) {
        e.trolley_min = std::min(e.trolley_min, w.trolley);
        e.trolley_max = std::max(e.trolley_max, w.trolley);
        e.length_min = std::min(e.length_min, w.length);
        e.length_max = std::max(e.length_max, w.length);
      }
    }
  }
  char buf[200];
  for (int i = 0; i < 3; ++i) {
    const WireExtremes& e = r.wires[i];
    const Rail& rail = s.geometry.rails[i];
    if (e.min_tension <= 0.0 || e.degenerate) {
      r.every_wire_taut = false;
      if (e.degenerate)
        std::snprintf(
            buf, sizeof buf,
            "wire %d has no defined direction (T ~ 0 or T parallel to its rail) from t = %.3f s",
            i + 1, e.degenerate_time);
      else
        std::snprintf(buf, sizeof buf,
                      "wire %d would have to push (signed tension %.1f N at t = %.3f s)", i + 1,
                      e.min_tension, e.min_tension_time);
      r.violations.emplace_back(buf);
    }
    if (e.trolley_min < rail.travel_min || e.trolley_max > rail.travel_max) {
      r.every_trolley_on_rail = false;
      std::snprintf(buf, sizeof buf,
                    "trolley %d leaves its rail: lambda in [%.3f, %.3f] m, travel [%.3f, %.3f] m",
                    i + 1, e.trolley_min, e.trolley_max, rail.travel_min, rail.travel_max);
      r.violations.emplace_back(buf);
    }
  }
  return r;
}

std::string format_report(const Scenario& s, const FeasibilityReport& r) {
  std::string out;
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "feasibility of '%s': feedforward with the true parameters on a %.0f ms grid over "
                "[0, %.2f] s\n",
                s.name.c_str(), r.step * 1e3, r.horizon);
  out += buf;
  out +=
      "wire  min tension [N] (at t)     max tension [N] (at t)     trolley used [m]   travel "
      "[m]        wire length [m]\n";
  for (int i = 0; i < 3; ++i) {
    const WireExtremes& e = r.wires[i];
    const Rail& rail = s.geometry.rails[i];
    std::snprintf(buf, sizeof buf,
                  "  %d   %9.2f (%6.3f s)         %9.2f (%6.3f s)       [%6.3f, %6.3f]   [%6.2f, "
                  "%6.2f]   [%5.3f, %5.3f]\n",
                  i + 1, e.min_tension, e.min_tension_time, e.max_tension, e.max_tension_time,
                  e.trolley_min, e.trolley_max, rail.travel_min, rail.travel_max, e.length_min,
                  e.length_max);
    out += buf;
  }
  std::snprintf(buf, sizeof buf, "worst cond_2(B) %.3f at t = %.3f s; max |pitch| %.3f rad\n",
                r.worst_condition, r.worst_condition_time, r.max_pitch);
  out += buf;
  if (r.feasible()) {
    out += "verdict: FEASIBLE (every wire taut, every trolley on its rail)\n";
  } else {
    out += "verdict: INFEASIBLE\n";
    for (const auto& v : r.violations) out += "  - " + v + "\n";
  }
  return out;
}

}  // namespace wiresim
