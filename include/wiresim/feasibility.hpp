// Workspace / feasibility analysis along the reference (what `wiresim check` prints):
// inverse dynamics with the true parameters (feedforward), then the wire distribution of
// MODEL.md §4 at every instant of a fixed grid.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "wiresim/scenario.hpp"

namespace wiresim {

struct WireExtremes {
  double min_tension = 1e300;  ///< minimum signed tension, N
  double min_tension_time = 0.0;
  double max_tension = -1e300;  ///< maximum tension, N
  double max_tension_time = 0.0;
  double trolley_min = 1e300;  ///< lambda range used, m
  double trolley_max = -1e300;
  double length_min = 1e300;  ///< wire length range, m
  double length_max = -1e300;
  bool degenerate = false;  ///< T ~ 0 or T parallel to the rail somewhere
  double degenerate_time = 0.0;
};

struct FeasibilityReport {
  double step = 1e-3;
  double horizon = 0.0;
  std::array<WireExtremes, 3> wires;
  double worst_condition = 0.0;  ///< max cond(B) along the trajectory
  double worst_condition_time = 0.0;
  double max_pitch = 0.0;  ///< max |pitch| of the reference, rad
  bool every_wire_taut = true;
  bool every_trolley_on_rail = true;
  bool feasible() const { return every_wire_taut && every_trolley_on_rail; }
  /// First violation, for the verdict line ("wire 2 pushes at t = 1.234 s", ...).
  std::vector<std::string> violations;
};

/// Feedforward wrench on the reference: M nu_d_dot + C nu_d + G with the true parameters.
Vec6 feedforward_wrench(const Scenario& s, const Load& load, double t);

/// Evaluates the scenario's reference on a grid of `step` over [0, horizon] (horizon <= 0:
/// the scenario's solver horizon). Throws std::domain_error if B is singular somewhere.
FeasibilityReport check_feasibility(const Scenario& s, double step = 1e-3, double horizon = 0.0);

std::string format_report(const Scenario& s, const FeasibilityReport& r);

}  // namespace wiresim
