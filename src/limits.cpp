#include "wiresim/limits.hpp"

#include <cmath>
#include <cstdio>
#include <map>
#include <tuple>

namespace wiresim {

namespace {

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

bool recorded(double v) { return std::isfinite(v) && std::abs(v) < 1e299; }

// The elastic plant's items measure time (s) or count intervals: "for 0.12 s", "3 times".
bool timed(const LimitViolation& v) { return v.unit == "s"; }
bool counted(const LimitViolation& v) { return v.unit == "times"; }

std::string amount_text(const LimitViolation& v, double amount) {
  if (counted(v)) return fmt("%.0f", amount) + " times";
  return (v.limit == "wire_push" ? fmt("%.0f", amount)
          : timed(v)             ? fmt("%.3g", amount)
                                 : fmt("%.2f", amount)) +
         " " + v.unit;
}

std::string describe(const LimitViolation& v) {
  if (v.limit == "wire_push")
    return "wire " + std::to_string(v.index + 1) + " pushes " + fmt("%.0f", -v.amount) + " N";
  return v.what + (timed(v) ? " for " : counted(v) ? " " : " by ") + amount_text(v, v.amount);
}

// The elastic plant (MODEL.md §10): its wires cannot push and its trolleys stay inside their
// travel by construction, so the ideal plant's items do not arise; what a rig meets instead is
// a wire going slack, a trolley at its rail end, a tension command clipped to t_floor and a
// command the drive cannot realise (T_i along its rail, or lambda_i* beyond the travel).
void elastic_limits(const RigSummary& g, LimitsVerdict& v) {
  for (int i = 0; i < 3; ++i) {
    const std::string wire = "wire " + std::to_string(i + 1);
    const std::string trolley = "trolley " + std::to_string(i + 1);
    if (g.slack_events[i] > 0 || g.slack_time[i] > 0.0)
      v.violations.push_back({"slack", i, g.slack_time[i], wire + " slack", "s"});
    if (g.arrivals[i] > 0 || g.stop_time[i] > 0.0)
      v.violations.push_back({"stop", i, g.stop_time[i], trolley + " at its rail end", "s"});
    if (g.clipped_intervals[i] > 0 || g.clipped_time[i] > 0.0)
      v.violations.push_back(
          {"clipped", i, g.clipped_time[i], wire + "'s tension command clipped", "s"});
    if (g.unrealisable_intervals[i] > 0)
      v.violations.push_back({"unrealisable", i, double(g.unrealisable_intervals[i]),
                              wire + "'s command unrealisable", "times"});
  }
}

}  // namespace

std::string LimitsVerdict::text() const {
  if (ok()) return "limits: ok";
  std::string t = "limits: violated (";
  for (std::size_t k = 0; k < violations.size(); ++k)
    t += (k ? "; " : "") + describe(violations[k]);
  return t + ")";
}

LimitsVerdict physical_limits(const Geometry& geometry, const RunSummary& summary) {
  LimitsVerdict v;
  if (summary.rig.present) {
    elastic_limits(summary.rig, v);
    return v;
  }
  const Assumptions& a = summary.assumptions;
  // Wires only pull (MODEL.md §4): the minimum signed commanded tension.
  if (recorded(a.min_tension) && a.min_tension < 0.0)
    v.violations.push_back({"wire_push", a.min_tension_wire, -a.min_tension,
                            "wire " + std::to_string(a.min_tension_wire + 1) + " pushes", "N"});
  // Trolleys within their travel [lambda_min, lambda_max] (MODEL.md §2).
  for (int i = 0; i < 3; ++i) {
    const Rail& r = geometry.rails[static_cast<std::size_t>(i)];
    const std::string t = "trolley " + std::to_string(i + 1);
    if (recorded(a.trolley_max(i)) && a.trolley_max(i) > r.travel_max)
      v.violations.push_back(
          {"trolley_max", i, a.trolley_max(i) - r.travel_max, t + " beyond λmax", "m"});
    if (recorded(a.trolley_min(i)) && a.trolley_min(i) < r.travel_min)
      v.violations.push_back(
          {"trolley_min", i, r.travel_min - a.trolley_min(i), t + " below λmin", "m"});
  }
  return v;
}

std::vector<std::string> limits_report(const std::vector<std::string>& ids,
                                       const std::vector<LimitsVerdict>& verdicts, int total) {
  struct Item {
    int runs = 0;
    double worst = 0.0;
    std::string worst_run, what, unit, limit;
  };
  std::map<std::tuple<std::string, int>, Item> items;
  for (std::size_t r = 0; r < verdicts.size(); ++r)
    for (const LimitViolation& v : verdicts[r].violations) {
      Item& it = items[{v.limit, v.index}];
      ++it.runs;
      if (it.worst_run.empty() || v.amount > it.worst) {
        it.worst = v.amount;
        it.worst_run = ids[r];
      }
      it.what = v.what;
      it.unit = v.unit;
      it.limit = v.limit;
    }
  std::vector<std::string> lines;
  for (const auto& [key, it] : items) {
    LimitViolation like{it.limit, 0, it.worst, it.what, it.unit};
    const char* join = timed(like) ? " for up to " : counted(like) ? " up to " : " by up to ";
    lines.push_back(std::to_string(it.runs) + "/" + std::to_string(total) + " runs: " + it.what +
                    join + amount_text(like, it.worst) + " (worst " + it.worst_run + ")");
  }
  return lines;
}

}  // namespace wiresim
