// Physical limits of a run, beside its solver status (issue 10, "Physical limits must count"):
// a run can finish `ok` for the solver while its plant broke a limit the model assumes
// (MODEL.md: wires only pull, trolleys stay within their travel on the rails).
//
// physical_limits() is THE hook per plant: the ideal plant's items (a pushing wire, a trolley
// past its travel) and the elastic plant's (a slack wire, a trolley at its rail end, a clipped
// tension command, an unrealisable command), each a LimitViolation with a stable `limit` key,
// so that the per-run verdict, --strict and the end-of-study report pick them up unchanged.
#pragma once

#include <string>
#include <vector>

#include "wiresim/geometry.hpp"
#include "wiresim/results.hpp"

namespace wiresim {

/// One broken limit of one run.
struct LimitViolation {
  /// stable key: "wire_push", "trolley_max", "trolley_min" (ideal plant); "slack", "stop",
  /// "clipped", "unrealisable" (elastic plant)
  std::string limit;
  int index = 0;  ///< zero-based wire or trolley
  /// how far past the limit: N pushed, m beyond the travel; s slack, at the stop or clipped
  /// (0 for an interval too short to be seen on the grid); unrealisable: intervals
  double amount = 0.0;
  std::string what;  ///< one-based label and limit, e.g. "trolley 3 beyond λmax"
  std::string unit;  ///< "N", "m", "s" or "times"
};

struct LimitsVerdict {
  std::vector<LimitViolation> violations;
  bool ok() const { return violations.empty(); }
  /// "limits: ok" or "limits: violated (wire 3 pushes -504 N; trolley 3 past λmax by 0.99 m)"
  std::string text() const;
};

/// A run's physical limits from its summary and the rails it ran on.
/// Ideal plant: a wire whose commanded tension went negative (Assumptions::min_tension), a
/// trolley below travel_min or above travel_max (Assumptions::trolley_min/max). Extents a run
/// never recorded (a run that failed before its first sample keeps the ±1e300 sentinels) are
/// not violations.
/// Elastic plant (summary.rig.present): per wire slack (slack events or time), a clipped
/// tension command, an unrealisable command (RigSummary::unrealisable_intervals; -1, "not
/// recorded" in files of format 3, is not a violation); per trolley time at its rail end.
LimitsVerdict physical_limits(const Geometry& geometry, const RunSummary& summary);

/// The end-of-study report: one line per limit item (limit key and index) that some run broke,
/// "55/60 runs: trolley 3 beyond λmax by up to 0.99 m (worst run-00044)", in a fixed order
/// (limit key, then index). `ids[i]` and `verdicts[i]` belong to run i; `total` is the study's
/// run count.
std::vector<std::string> limits_report(const std::vector<std::string>& ids,
                                       const std::vector<LimitsVerdict>& verdicts, int total);

}  // namespace wiresim
