// The layout of the closed loop's state vector y: named slices, so that no code outside the
// slice's owner writes `y + 6` or `y[12 + a]`.
//
//   y = [ q (6) | nu (6) | plant states (Plant::kStates) | p_hat_E (n_a, continuous adaptation) ]
//
// The body's pose q = (x, theta) and twist nu = (v, omega) come first (MODEL.md §1); a plant with
// states of its own (the elastic plant of MODEL.md §10: lambda, lambda_dot, L, L_dot per wire)
// gets the next slice; the controller's continuously adapted estimates come last.
#pragma once

namespace wiresim {

/// A contiguous part of the state vector.
struct Slice {
  const char* name = "";
  int offset = 0;
  int size = 0;
  int end() const { return offset + size; }
};

struct StateLayout {
  Slice pose{"q", 0, 6};
  Slice twist{"nu", 6, 6};
  Slice plant{"plant", 12, 0};
  Slice estimates{"p_hat", 12, 0};
  int size() const { return estimates.end(); }

  /// The layout for a plant with `plant_states` states of its own and `adapted` estimates in
  /// the state (0 for a sampled controller, whose estimates are discrete).
  static StateLayout make(const char* plant_name, int plant_states, int adapted) {
    StateLayout l;
    l.plant = {plant_name, 12, plant_states};
    l.estimates = {"p_hat", l.plant.end(), adapted};
    return l;
  }
};

}  // namespace wiresim
