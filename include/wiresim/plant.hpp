// The plant seam: what a physical plant model provides to the closed loop (closed_loop.hpp).
//
// The set of plants is closed (plants.hpp lists them in a std::variant); the closed loop is a
// template on the plant, so the right-hand side makes no virtual call. A plant is a const
// object built from the Scenario; everything that changes during a run lives in the closed
// loop's context (LoopContext<Plant>): its modes (Plant::Modes) and the inputs a sampled
// controller holds (Plant::Input). A plant provides (IdealPlant is the reference):
//
//   static constexpr const char* kName;       the name recorded and shown in messages
//   static constexpr int kStates;             states of its own (slice "plant" of StateLayout)
//   static constexpr int kWitnesses;          its root functions (fixed number; a witness that
//                                             does not apply in the present mode returns 1)
//   static constexpr bool kFilippovSliding;   Filippov sliding (MODEL.md §7) is the motion of
//                                             the exact sgn on this plant (relative degree one)
//   static constexpr bool kCommandsInRhs;     the RHS needs the commanded tension vectors
//                                             u = B^{-1}[w; 0] (the ideal plant: no, w is
//                                             applied exactly; the elastic one: yes)
//   static constexpr bool kExactJacobian;     jacobian() below is supplied (CVodeSetJacFn)
//   struct Modes;                             plant modes, decided at its witnesses
//   struct Input;                             what a sampled controller holds between samples,
//                                             besides the tension vectors u_k themselves
//   Input hold(const PlantArgs<Plant>&, const Vec9& u_k) const;   at each controller sample
//   void initial_state(const PlantArgs<Plant>&, Modes&, double* yp) const;
//        its states and modes at t = 0, from the controller's first commands (yp: its slice)
//   Vec6 wire_wrench(const PlantArgs<Plant>&) const;   [sum T_i; sum r_i x T_i] on the body
//   void derivatives(const PlantArgs<Plant>&, double* yp_dot) const;  its own states
//   void declare_witnesses(const Modes&, WitnessSet&) const;   exactly kWitnesses entries
//   void witness_values(const PlantArgs<Plant>&, double* g) const;
//   bool on_witness(const PlantArgs<Plant>&, const Witness&, int root_sign, Modes&,
//                   double* yp, EventLog&) const;
//        a WitnessAction::plant_mode root: change the modes, record the events, possibly reset
//        the plant's states; returns whether a state was reset
//   bool on_restart(const PlantArgs<Plant>&, Modes&, double* yp, EventLog&) const;
//        before every restart (mode change, sample, stop time): re-decide modes that the new
//        commands change (a trolley at its stop whose servo now pulls away)
//   std::array<WireState, 3> wires(const PlantArgs<Plant>&) const;  the wires as measured
//        (tension, trolley, length) for the assumption monitor and the recorded channels
//   SurfaceDynamics surface_dynamics(ts, nu, load, ctrl) const;  only if kFilippovSliding:
//        ds/dt = a - A sigma
//   int channels(const ChannelSpec*& specs) const;   extra recorded channels (names must be in
//        kChannelNames to be selectable by output.channels)
//   void record(const PlantArgs<Plant>&, double* out) const;   their values, concatenated
//   void absolute_tolerances(double atol, double* yp_atol) const;  per-state atol of its slice
//   void stop_times(double horizon, std::vector<double>& t) const;  restarts at known times
//   struct Report;                            its summary figures, accumulated along the run
//   void observe(const PlantArgs<Plant>&, Observation, Report&) const;  at every grid sample
//        (output grid), restart and event
//   void finish(const Report&, RunSummary&) const;   into the run's summary at the end
//   template <class Loop> void jacobian(const Loop&, const typename Loop::Context&, double t,
//        const double* y, double* jac_col_major) const;   only if kExactJacobian
//
// See /work/coord/SEAM.md and docs/architecture.md for how to add a plant.
#pragma once

#include "wiresim/controller.hpp"
#include "wiresim/dynamics.hpp"
#include "wiresim/event_log.hpp"
#include "wiresim/geometry.hpp"
#include "wiresim/state_layout.hpp"
#include "wiresim/switching.hpp"
#include "wiresim/witness.hpp"

namespace wiresim {

/// Where an observer is fed (observers.hpp, Plant::observe).
enum class Observation {
  grid,     ///< an output-grid sample
  restart,  ///< after a restart (mode change, controller sample, stop time), and at t = 0
  event,    ///< at a located root, before the restart
};

/// A recorded time series a plant adds (results.hpp's Channel without the data).
struct ChannelSpec {
  const char* name;
  const char* unit;  ///< of one column; the recorder repeats it for each of the `width` columns
  const char* description;
  int width;
};

/// Everything a plant function may read at one evaluation of the closed loop.
template <class Plant>
struct PlantArgs {
  double t = 0.0;
  const double* y = nullptr;            ///< the whole state vector
  const StateLayout* layout = nullptr;  ///< where the slices are
  const TrackingState* ts = nullptr;    ///< the body's pose, rotation, tracking errors
  const Wrench* load = nullptr;         ///< f_d, tau_d at t
  const WireFrame* frame = nullptr;     ///< wires at the measured pose (may be null if not
                                        ///< computed: continuous ideal RHS)
  const Vec6* command = nullptr;        ///< commanded wrench w (continuous controller)
  const Vec9* u = nullptr;              ///< commanded tension vectors (held ones if sampled)
  bool held = false;                    ///< sampled controller: u and input are held samples
  const typename Plant::Input* input = nullptr;  ///< held plant inputs (sampled controller)
  const typename Plant::Modes* modes = nullptr;
  const double* plant_state() const { return y + layout->plant.offset; }
};

}  // namespace wiresim
