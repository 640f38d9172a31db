// One run of a scenario: the closed loop (closed_loop.hpp: plant, controller, switching modes)
// advanced by the integrator layer (integrator.hpp, CVODE today), with the observers
// (observers.hpp) fed at every grid sample, restart and event. MODEL.md §3-§7.
//
// The simulator is a mode-switching loop in the shape of the SUNDIALS cvRocket/cvDisc
// examples: between events every mode is frozen, so the right-hand side is smooth; root
// finding locates the witnesses' roots (surface crossings, sliding exits, boundary-layer
// corners, pushing wires, trolleys off their travel, the pitch guard, a plant's own modes); at
// a mode change the switching unit re-decides the modes (box LCP, switching.hpp) and the
// integrator restarts. Controller samples (sampled realisation) and a plant's known
// discontinuities are stop times.
#pragma once

#include <string>

#include "wiresim/results.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/switching.hpp"  // solve_switching_lcp (declared there since the split)

namespace wiresim {

struct RunOptions {
  std::string id = "run";
  bool record_series = true;  ///< false: summary only (tuning)
  int max_recorded_events = 10000;
};

/// Simulates one scenario. Never throws for a run-time failure (solver failure, chattering,
/// pitch guard): the summary carries the status, the reason and the time; everything computed
/// up to then is kept. Throws std::invalid_argument for a scenario that cannot start.
RunResult simulate(const Scenario& scenario, const RunOptions& options = {});

}  // namespace wiresim
