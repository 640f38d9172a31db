// The closed loop on CVODE: plant (MODEL.md §3), controller (§6), wire distribution (§4), and
// the hybrid integrator for sgn switching and Filippov sliding (§7).
//
// The integrator is a mode-switching loop in the shape of the SUNDIALS cvRocket/cvDisc
// examples: between events every mode is frozen, so the right-hand side is smooth; CVODE's
// root finding locates the events (surface crossings, sliding exits, boundary-layer corners,
// pushing wires, trolleys off their travel, the pitch guard); at a mode change the modes are
// re-decided (the sliding set is the solution of a box LCP) and CVODE is re-initialised.
// Controller samples (sampled realisation) are stop times t_k = k / f_c.
#pragma once

#include <string>

#include "wiresim/results.hpp"
#include "wiresim/scenario.hpp"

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

/// Returned by solve_switching_lcp when no assignment is consistent (only near ties).
inline constexpr unsigned kLcpNoSolution = ~0u;

/// Solves the box LCP of MODEL.md §7 for the switching modes: find sigma in [-1, 1]^6 with
/// d = a - A sigma, sigma_i = +1 => d_i >= 0, sigma_i = -1 => d_i <= 0, |sigma_i| < 1 =>
/// d_i = 0, over the components in `candidates`; the others keep `sigma`'s values.
/// Returns the sliding set as a bit mask and updates `sigma`, or kLcpNoSolution (sigma
/// untouched). Tie rule: a component whose
/// equivalent value reaches |sigma| >= 1 - tie is clamped (it leaves its surface).
unsigned solve_switching_lcp(const Mat6& a_matrix, const Vec6& a, unsigned candidates, Vec6& sigma,
                             double tie = 1e-9);

}  // namespace wiresim
