// Witness functions (in the shape of Drake's): each root function the closed loop declares to
// the integrator carries a name, a direction and what happens at its root. The integrator finds
// the roots; the simulator (simulation.cpp) dispatches on the action; the system never sees a
// bare root slot.
#pragma once

#include <array>

namespace wiresim {

/// What the simulator does where a witness function crosses zero.
enum class WitnessAction {
  decide_modes,  ///< re-decide the switching modes (box LCP, MODEL.md §7) and restart
  report,        ///< record an event and update the assumption monitor; no restart
  plant_mode,    ///< the plant changes its own mode (and may reset its states); restart
  stop,          ///< end the run with a status (the pitch guard)
};

/// Which quantity a witness watches (the observers and the plant dispatch on it).
enum class WitnessKind {
  switching_surface,  ///< g = s_i, 1 - |sigma_eq,i| or a boundary-layer corner (component i)
  wire_tension,       ///< g = signed tension of wire i (ideal plant: "would push")
  trolley_min,        ///< g = lambda_i - lambda_min_i
  trolley_max,        ///< g = lambda_max_i - lambda_i
  pitch_guard,        ///< g = pitch guard - |pitch|
  plant,              ///< a plant's own mode witness (index and meaning are the plant's)
};

/// One root function of the closed loop for the current modes.
struct Witness {
  const char* name = "";
  WitnessKind kind = WitnessKind::switching_surface;
  WitnessAction action = WitnessAction::report;
  int index = 0;      ///< component, wire or trolley (zero-based); the plant's own meaning
  int direction = 0;  ///< CVODE root direction: +1 rising only, -1 falling only, 0 both
};

/// Upper bound on the number of witnesses of any closed loop (fixed-size storage).
inline constexpr int kMaxWitnesses = 48;

/// The witnesses declared for the current modes, in root-slot order.
struct WitnessSet {
  std::array<Witness, kMaxWitnesses> w{};
  int n = 0;
  void add(const Witness& x) { w[n++] = x; }
  const Witness& operator[](int i) const { return w[i]; }
  Witness& operator[](int i) { return w[i]; }
  int size() const { return n; }
};

}  // namespace wiresim
