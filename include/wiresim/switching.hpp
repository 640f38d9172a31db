// The switching unit (MODEL.md §7): the modes of the robust term k o sgn(s) and how they are
// re-decided at events. It sits beside the closed loop, not in the integrator: the simulator
// calls decide_modes at t = 0 and at every switching-surface root, with the surface dynamics
// ds/dt = a - A sigma that the plant provides (on the ideal plant A = M^{-1} K).
#pragma once

#include <cmath>

#include "wiresim/results.hpp"
#include "wiresim/scenario.hpp"
#include "wiresim/types.hpp"

namespace wiresim {

/// The switching modes, frozen between events (part of the closed loop's context).
struct SwitchingModes {
  Vec6 sigma = Vec6::Zero();  ///< +-1 off the surfaces, sigma_eq on them; held sgn (sampled)
  unsigned sliding = 0;       ///< Filippov sliding set S (bit i: component i slides)
  unsigned inside = 0;        ///< boundary layer: components with |s_i| < phi_i
};

/// What the switching unit needs to know about the controller and the solver settings.
struct SwitchingRule {
  SwitchRealisation realisation = SwitchRealisation::filippov;
  bool active = false;      ///< a robust law with a continuous switching term (not sampled)
  bool sliding = true;      ///< Filippov sliding on (off: plain switching, chatters)
  double tolerance = 0;     ///< |s_i| below which a component is tested for sliding
  Vec6 phi = Vec6::Zero();  ///< boundary-layer widths
};

/// ds/dt = a - A sigma on the switching surfaces (MODEL.md §7).
struct SurfaceDynamics {
  Vec6 a;
  Mat6 a_matrix;
};

/// One mode change decided at an event.
struct ModeChange {
  int index;
  EventKind kind;
  double value;
};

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

/// Re-decides the modes after the component roots in `fired` (bit mask), with s the sliding
/// variable at the event. `initial`: decide every component at t = 0 (MODEL.md §7: every
/// component with s_i = 0 is tested for sliding). `dynamics()` returns the SurfaceDynamics at
/// the event; it is called only when the LCP is solved. Writes the changes to `changes` (at
/// most 6) and returns their number. An LCP with no consistent assignment keeps the modes.
template <class Dynamics>
int decide_modes(const SwitchingRule& rule, SwitchingModes& m, const Vec6& s, unsigned fired,
                 bool initial, Dynamics&& dynamics, ModeChange* changes) {
  int n = 0;
  if (!rule.active) return 0;
  if (rule.realisation == SwitchRealisation::boundary_layer) {
    for (int i = 0; i < 6; ++i) {
      const unsigned bit = 1u << i;
      const bool was = m.inside & bit;
      // A corner root toggles the mode; at t = 0 the mode is where s lies.
      const bool in = initial ? std::abs(s(i)) < rule.phi(i) : !was;
      if (initial || (fired & bit)) {
        if (in) {
          m.inside |= bit;
        } else {
          m.inside &= ~bit;
          m.sigma(i) = s(i) >= 0 ? 1.0 : -1.0;
        }
        if (!initial && in != was) changes[n++] = {i, EventKind::boundary_layer, s(i)};
      }
    }
    return n;
  }
  unsigned candidates = fired | m.sliding;
  for (int i = 0; i < 6; ++i)
    if (std::abs(s(i)) <= rule.tolerance) candidates |= 1u << i;
  if (initial)
    for (int i = 0; i < 6; ++i)
      if (!(candidates & (1u << i))) m.sigma(i) = s(i) > 0 ? 1.0 : -1.0;
  const Vec6 old_sigma = m.sigma;
  const unsigned old_sliding = m.sliding;
  if (!rule.sliding) {
    // Plain switching: a crossing flips the mode (chatters; for comparison only).
    for (int i = 0; i < 6; ++i)
      if (fired & (1u << i)) m.sigma(i) = -m.sigma(i);
    if (initial)
      for (int i = 0; i < 6; ++i)
        if (candidates & (1u << i)) m.sigma(i) = 1.0;
    m.sliding = 0;
  } else {
    const SurfaceDynamics d = dynamics();
    Vec6 sg = m.sigma;
    const unsigned set = solve_switching_lcp(d.a_matrix, d.a, candidates, sg);
    if (set == kLcpNoSolution) return 0;  // keep the modes: no event is invented
    m.sliding = set;
    m.sigma = sg;
    for (int i = 0; i < 6; ++i)
      if (!(m.sliding & (1u << i))) m.sigma(i) = m.sigma(i) >= 0 ? 1.0 : -1.0;
  }
  for (int i = 0; i < 6; ++i) {
    const unsigned bit = 1u << i;
    const bool was = old_sliding & bit, now = m.sliding & bit;
    if (now && (!was || initial))
      changes[n++] = {i, EventKind::sliding_entry, m.sigma(i)};
    else if (was && !now)
      changes[n++] = {i, EventKind::sliding_exit, m.sigma(i)};
    else if (!now && (fired & bit) && m.sigma(i) != old_sigma(i))
      changes[n++] = {i, EventKind::surface_crossing, m.sigma(i)};
  }
  return n;
}

}  // namespace wiresim
