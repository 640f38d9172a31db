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

std::string describe(const LimitViolation& v) {
  if (v.limit == "wire_push")
    return "wire " + std::to_string(v.index + 1) + " pushes " + fmt("%.0f", -v.amount) + " N";
  return v.what + " by " + fmt("%.2f", v.amount) + " " + v.unit;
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
  // The elastic plant's items (issue 9) go here.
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
    const std::string amount =
        it.limit == "wire_push" ? fmt("%.0f", it.worst) : fmt("%.2f", it.worst);
    lines.push_back(std::to_string(it.runs) + "/" + std::to_string(total) + " runs: " + it.what +
                    " by up to " + amount + " " + it.unit + " (worst " + it.worst_run + ")");
  }
  return lines;
}

}  // namespace wiresim
