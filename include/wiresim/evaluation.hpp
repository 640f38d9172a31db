// One evaluation of the closed loop at (t, y): what the right-hand side, the witness functions
// and the observers read (closed_loop.hpp computes it).
#pragma once

#include "wiresim/controller.hpp"
#include "wiresim/dynamics.hpp"
#include "wiresim/geometry.hpp"
#include "wiresim/types.hpp"

namespace wiresim {

/// Everything at one instant of the closed loop.
struct Evaluation {
  TrackingState ts;
  ControlOutput ctrl;
  Vec6 sigma;    ///< switching values used (sgn, sigma_eq, sat)
  Vec6 command;  ///< wrench the controller commands (w0 - k o sigma; held: that of u_k)
  Vec6 wrench;   ///< wrench the wires apply to the body (the plant's)
  Vec6 nu_dot;
  Vec9 u;  ///< commanded tension vectors
  Wrench load;
  WireFrame frame;  ///< with_tensions (and sampled): the wires at this pose
};

}  // namespace wiresim
