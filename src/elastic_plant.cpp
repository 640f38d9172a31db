// The elastic plant behind the plant seam (elastic_plant.hpp, MODEL.md §10).
#include "wiresim/elastic_plant.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <string>

#include "wiresim/closed_loop.hpp"

namespace wiresim {

namespace {

namespace ix = elastic_index;

constexpr const char* kWireNames[6] = {"wire 1 stretch", "wire 1 force",   "wire 2 stretch",
                                       "wire 2 force",   "wire 3 stretch", "wire 3 force"};
constexpr const char* kTrolleyNames[21] = {
    "trolley 1 min",    "trolley 1 max",    "trolley 1 speed-", "trolley 1 speed+",
    "trolley 1 accel-", "trolley 1 accel+", "trolley 1 exit",   "trolley 2 min",
    "trolley 2 max",    "trolley 2 speed-", "trolley 2 speed+", "trolley 2 accel-",
    "trolley 2 accel+", "trolley 2 exit",   "trolley 3 min",    "trolley 3 max",
    "trolley 3 speed-", "trolley 3 speed+", "trolley 3 accel-", "trolley 3 accel+",
    "trolley 3 exit"};
constexpr const char* kUnrealisableNames[3] = {"command 1 unrealisable", "command 2 unrealisable",
                                               "command 3 unrealisable"};
constexpr const char* kClipNames[3] = {"command 1 clipped", "command 2 clipped",
                                       "command 3 clipped"};
constexpr const char* kLengthNames[3] = {"winch 1 wound in", "winch 2 wound in",
                                         "winch 3 wound in"};

bool at_stop(TrolleyMode m) { return m == TrolleyMode::stop_min || m == TrolleyMode::stop_max; }

// Tolerance of the slack -> taut test on the other witness (m): a witness that crossed at the
// same instant is ~1e-17 either side.
constexpr double kWireTie = 1e-12;
constexpr double kStopTol = 1e-9;  // m, for the trolley decision at an event

}  // namespace

ElasticPlant::ElasticPlant(const Scenario& s)
    : s_(&s), p_(s.plant.elastic), held_(s.plant.servos_held) {
  if (s.controller.kind == ControllerKind::robust &&
      s.controller.realisation == SwitchRealisation::filippov)
    throw std::invalid_argument(
        "controller.realisation = \"filippov\" is refused on plant.kind = \"elastic\": the sgn "
        "term reaches the body through the servos (relative degree above one), so Filippov "
        "sliding is not the motion and an exact sgn only chatters (MODEL.md §10); use "
        "\"boundary_layer\" or \"sampled\"");
  const Load load(s.loads, walking_frame(s.reference.start, s.reference.goal));
  const ControlLaw law = make_control_law(s, load);
  ParamVec p0e(law.n_adapted);
  for (int a = 0; a < law.n_adapted; ++a) p0e(a) = law.initial(law.adapted[a]);
  const ParamVec p0 = used_parameters(law, p0e);
  // 10 ms nodes (at least 4): Hermite with fourth-order slopes, far below a micrometre.
  const int nodes = std::max(4, static_cast<int>(std::ceil(s.reference.duration / 0.01)));
  ff_ = TrolleyFeedforward(s.geometry, s.reference, law.layout, p0, nodes);
}

void ElasticPlant::initial_state(const PlantArgs<ElasticPlant>& a, Modes& m, double* yp) const {
  // MODEL.md §10: trolleys and winches at rest at the controller's first commands.
  const auto cmd = commands(a);
  const ElasticState y = state(a.y);
  const Vec3 x = y.segment<3>(ix::position);
  for (int i = 0; i < 3; ++i) {
    const Rail& rail = s_->geometry.rails[i];
    const Vec3 trolley = rail.origin + cmd[i].trolley * rail.direction;
    const double ell = (trolley - x - a.frame->lever[i]).norm();
    yp[i] = cmd[i].trolley;
    yp[3 + i] = 0.0;
    // plant.initial_slack: L_i(0) = l_i(0) + slack_i instead of the first command's L_i*(0)
    yp[6 + i] = s_->plant.initial_slack_set ? ell + s_->plant.initial_slack(i)
                                            : winch_length_command(ell, p_.ea(i), cmd[i].tension);
    yp[9 + i] = 0.0;
    if (!(yp[6 + i] > kMinWireLength))
      throw std::invalid_argument("plant.initial_slack: wire " + std::to_string(i + 1) +
                                  " would start with L = " + std::to_string(yp[6 + i]) +
                                  " m, at or below the shortest wire of " +
                                  std::to_string(kMinWireLength) + " m");
  }
  ElasticState y0 = y;
  for (int k = 0; k < kStates; ++k) y0(ix::trolley + k) = yp[k];
  const auto w = wire_kinematics(s_->geometry, p_, y0);
  const Vec3 ff = p_.trolley_feedforward && !held_ ? ff_.rate(0.0) : Vec3::Zero();
  for (int i = 0; i < 3; ++i) {
    // the rope carries exactly t* >= t_floor > 0 (e > 0, f > 0): taut unless t_floor = 0
    m.plant.wire[i] = physical_wire_mode(w[i]);
    const TrolleyDecision d =
        decide_trolley_mode(s_->geometry.rails[i], p_, yp[i], 0.0, cmd[i].trolley, ff(i), kStopTol);
    m.plant.trolley[i] = d.mode;
    yp[i] = d.lambda;
    // servos held: the commands reach no actuator, so none is unrealisable or clipped
    m.unrealisable[i] = !held_ && cmd[i].unrealisable();
    m.clipped[i] = !held_ && cmd[i].clipped;
    m.held_trolley(i) = yp[i];
    m.held_length(i) = yp[6 + i];
  }
}

void ElasticPlant::declare_witnesses(const Modes& m, WitnessSet& ws) const {
  for (int i = 0; i < 3; ++i) {
    const int dir = m.plant.wire[i] == WireMode::taut ? -1 : +1;
    ws.add({kWireNames[2 * i], WitnessKind::plant, WitnessAction::plant_mode, kWireSlots + 2 * i,
            dir});
    ws.add({kWireNames[2 * i + 1], WitnessKind::plant, WitnessAction::plant_mode,
            kWireSlots + 2 * i + 1, dir});
  }
  for (int k = 0; k < 21; ++k)
    ws.add(
        {kTrolleyNames[k], WitnessKind::plant, WitnessAction::plant_mode, kTrolleySlots + k, -1});
  for (int i = 0; i < 3; ++i)
    ws.add({kUnrealisableNames[i], WitnessKind::plant, WitnessAction::plant_mode,
            kUnrealisableSlots + i, 0});
  for (int i = 0; i < 3; ++i)
    ws.add({kClipNames[i], WitnessKind::plant, WitnessAction::plant_mode, kClipSlots + i, 0});
  for (int i = 0; i < 3; ++i)
    ws.add({kLengthNames[i], WitnessKind::plant, WitnessAction::plant_mode, kLengthSlots + i, -1});
}

void ElasticPlant::witness_values(const PlantArgs<ElasticPlant>& a, double* g) const {
  const ElasticState y = state(a.y);
  const auto ww = wire_witnesses(kinematics(a), p_, y);
  for (int i = 0; i < 3; ++i) {
    g[kWireSlots + 2 * i] = ww[i].stretch;
    g[kWireSlots + 2 * i + 1] = ww[i].force;
  }
  const auto cmd = commands(a);
  const ElasticInputs in = inputs(a, &cmd);
  for (int i = 0; i < 3; ++i) {
    const TrolleyWitness tw =
        trolley_witness(a.modes->plant.trolley[i], s_->geometry.rails[i], p_, y(ix::trolley + i),
                        y(ix::trolley_rate + i), trolley_servo_acceleration(p_, in, y, i));
    for (int k = 0; k < 7; ++k) g[kTrolleySlots + 7 * i + k] = tw[k];
  }
  for (int i = 0; i < 3; ++i) {
    // servos held: the commands reach no actuator (inactive witnesses return 1, plant.hpp)
    g[kUnrealisableSlots + i] =
        held_ ? 1.0 : (cmd[i].parallel ? -1.0 : unrealisable_witness(cmd[i]));
    g[kClipSlots + i] = held_ ? 1.0 : cmd[i].signed_tension - p_.t_floor;
    g[kLengthSlots + i] = y(ix::length + i) - kMinWireLength;
  }
}

bool ElasticPlant::on_witness(const PlantArgs<ElasticPlant>& a, const Witness& w, int root_sign,
                              Modes& m, double* yp, EventLog& events) const {
  const int slot = w.index;
  const ElasticState y = state(a.y);
  if (slot < kTrolleySlots) {
    const int i = slot / 2;
    const auto kin = kinematics(a);
    const auto ww = wire_witnesses(kin, p_, y);
    if (m.plant.wire[i] == WireMode::taut && root_sign < 0) {
      m.plant.wire[i] = WireMode::slack;
      events.add(a.t, EventKind::slack, i, kin[i].stretch);
    } else if (m.plant.wire[i] == WireMode::slack && root_sign > 0) {
      const double other = slot % 2 == 0 ? ww[i].force : ww[i].stretch;
      if (other > -kWireTie * std::max(1.0, y(ix::length + i))) {
        m.plant.wire[i] = WireMode::taut;
        events.add(a.t, EventKind::taut, i, kin[i].force);
      }
    }
    return false;
  }
  if (slot < kUnrealisableSlots) {
    const int i = (slot - kTrolleySlots) / 7, k = (slot - kTrolleySlots) % 7;
    const ElasticInputs in = inputs(a);
    const TrolleyMode before = m.plant.trolley[i];
    double* lam = yp + i;
    double* lam_d = yp + 3 + i;
    if (k == 6) {
      m.plant.trolley[i] = TrolleyMode::free;
      const double acc = trolley_servo_acceleration(p_, in, y, i);
      if (has_limit(p_.trolley_accel_limit)) {
        if (acc > p_.trolley_accel_limit) m.plant.trolley[i] = TrolleyMode::accel_max;
        if (acc < -p_.trolley_accel_limit) m.plant.trolley[i] = TrolleyMode::accel_min;
      }
    } else {
      const TrolleyDecision d = decide_trolley_mode(s_->geometry.rails[i], p_, *lam, *lam_d,
                                                    in.command(i), in.trolley_rate_ff(i), kStopTol);
      m.plant.trolley[i] = d.mode;
      *lam = d.lambda;
      *lam_d = d.lambda_dot;
    }
    const TrolleyMode now = m.plant.trolley[i];
    if (at_stop(now) && !at_stop(before)) events.add(a.t, EventKind::stop_arrive, i, *lam);
    if (!at_stop(now) && at_stop(before)) events.add(a.t, EventKind::stop_leave, i, *lam);
    return true;
  }
  const auto cmd = commands(a);
  if (slot < kClipSlots) {
    const int i = slot - kUnrealisableSlots;
    const bool now = cmd[i].unrealisable();
    if (now && !m.unrealisable[i])
      events.add(
          a.t, EventKind::unrealisable, i,
          cmd[i].parallel ? std::numeric_limits<double>::quiet_NaN() : cmd[i].trolley_unclamped);
    m.unrealisable[i] = now;
    return false;
  }
  if (slot < kLengthSlots) {
    const int i = slot - kClipSlots;
    m.clipped[i] = cmd[i].clipped;
    return false;
  }
  const int i = slot - kLengthSlots;
  if (m.wound_in < 0) {
    m.wound_in = i;
    m.wound_in_tension = cmd[i].tension;
    m.wound_in_span = kinematics(a)[i].length;
  }
  return false;
}

bool ElasticPlant::stop_reason(const Modes& m, std::string& why) const {
  if (m.wound_in < 0) return false;
  char buf[240];
  std::snprintf(buf, sizeof buf,
                "winch %d wound its wire in to L = %.2g m (wire length %.3g m, commanded tension "
                "%.4g N): the rope's stiffness EA/L has no bound; the controller lost the body",
                m.wound_in + 1, kMinWireLength, m.wound_in_span, m.wound_in_tension);
  why = buf;
  return true;
}

bool ElasticPlant::on_restart(const PlantArgs<ElasticPlant>& a, Modes& m, double* yp,
                              EventLog& events) const {
  // New commands (a controller sample) can release a trolley from its stop or a limit, make a
  // command unrealisable or clip it.
  bool reset = false;
  const ElasticState y = state(a.y);
  const ElasticInputs in = inputs(a);
  const auto cmd = commands(a);
  for (int i = 0; i < 3; ++i) {
    const TrolleyMode before = m.plant.trolley[i];
    if (before != TrolleyMode::free) {
      const TrolleyDecision d = decide_trolley_mode(s_->geometry.rails[i], p_, yp[i], yp[3 + i],
                                                    in.command(i), in.trolley_rate_ff(i), kStopTol);
      if (d.mode != before) {
        m.plant.trolley[i] = d.mode;
        if (yp[i] != d.lambda || yp[3 + i] != d.lambda_dot) reset = true;
        yp[i] = d.lambda;
        yp[3 + i] = d.lambda_dot;
        if (at_stop(before) && !at_stop(d.mode)) events.add(a.t, EventKind::stop_leave, i, yp[i]);
      }
    }
    if (held_) continue;  // the commands reach no actuator
    const bool unreal = cmd[i].unrealisable();
    if (unreal && !m.unrealisable[i])
      events.add(
          a.t, EventKind::unrealisable, i,
          cmd[i].parallel ? std::numeric_limits<double>::quiet_NaN() : cmd[i].trolley_unclamped);
    m.unrealisable[i] = unreal;
    m.clipped[i] = cmd[i].clipped;
  }
  (void)y;
  return reset;
}

int ElasticPlant::channels(const ChannelSpec*& specs) const {
  static constexpr ChannelSpec kChannels[7] = {
      {"tension_cmd", "N", "commanded wire tension t_i* (MODEL.md §10)", 3},
      {"trolley_cmd", "m", "trolley command lambda_i* (clamped to the travel)", 3},
      {"trolley_ff", "m", "trolley feedforward lambda_i^ff(t)", 3},
      {"winch_length", "m", "unstretched wire length L_i", 3},
      {"winch_length_cmd", "m", "winch length command L_i* = l_i EA_i / (EA_i + t_i*)", 3},
      {"stretch", "m", "wire stretch e_i = l_i - L_i", 3},
      // plant.servos_held only: with beta = 0 the model is then conservative (MODEL.md §10
      // test 2)
      {"energy", "J",
       "total energy E: kinetic + gravity + the ropes' elastic energy (servos held only)", 1}};
  specs = kChannels;
  return held_ ? 7 : 6;
}

void ElasticPlant::record(const PlantArgs<ElasticPlant>& a, double* out) const {
  const auto cmd = commands(a);
  const ElasticState y = state(a.y);
  const auto w = kinematics(a);
  const Vec3 ff = ff_.value(a.t);
  for (int i = 0; i < 3; ++i) {
    out[i] = cmd[i].tension;
    out[3 + i] = cmd[i].trolley;
    out[6 + i] = ff(i);
    out[9 + i] = y(ix::length + i);
    out[12 + i] = winch_length_command(w[i].length, p_.ea(i), cmd[i].tension);
    out[15 + i] = w[i].stretch;
    if (held_) {  // what the servos are given: no tension command, the held targets
      out[i] = std::numeric_limits<double>::quiet_NaN();
      out[3 + i] = a.modes->held_trolley(i);
      out[12 + i] = a.modes->held_length(i);
    }
  }
  if (held_) out[18] = elastic_energy(s_->geometry, s_->body, p_, y);
}

void ElasticPlant::absolute_tolerances(double atol, double* yp_atol) const {
  // MODEL.md §10: an error d in L_i is a tension error EA d / L_i; keep it below 1 mN for
  // wires of 0.5 m or longer: d <= 5e-4 / EA. The same for lambda (it sets the wire length).
  const double ea = p_.ea.maxCoeff();
  const double len = std::min(atol, 5e-4 / ea);
  for (int i = 0; i < 3; ++i) {
    yp_atol[i] = len;
    yp_atol[3 + i] = atol;
    yp_atol[6 + i] = len;
    yp_atol[9 + i] = atol;
  }
}

void ElasticPlant::observe(const PlantArgs<ElasticPlant>& a, Observation, Report& r) const {
  const auto w = kinematics(a);
  std::array<WireCommand, 3> cmd{};
  if (!held_) cmd = commands(a);
  const double dt = r.started ? a.t - r.last_t : 0.0;
  for (int i = 0; i < 3; ++i) {
    r.min_tension(i) = std::min(r.min_tension(i), w[i].tension);
    r.max_tension(i) = std::max(r.max_tension(i), w[i].tension);
    if (r.started) {
      if (r.last_modes.wire[i] == WireMode::slack) r.slack_time(i) += dt;
      if (at_stop(r.last_modes.trolley[i])) r.stop_time(i) += dt;
      if (r.last_clipped[i]) r.clipped_time(i) += dt;
    }
    const WireMode wm = a.modes->plant.wire[i];
    const TrolleyMode tm = a.modes->plant.trolley[i];
    if (r.started && wm == WireMode::slack && r.last_modes.wire[i] == WireMode::taut)
      ++r.slack_events[i];
    if (r.started && at_stop(tm) && !at_stop(r.last_modes.trolley[i])) ++r.arrivals[i];
    const bool clipped = !held_ && cmd[i].clipped;
    if (clipped && (!r.started || !r.last_clipped[i])) ++r.clipped_intervals[i];
    r.last_clipped[i] = clipped;
    const bool unrealisable = a.modes->unrealisable[i];
    if (unrealisable && (!r.started || !r.last_unrealisable[i])) ++r.unrealisable_intervals[i];
    r.last_unrealisable[i] = unrealisable;
  }
  r.last_modes = a.modes->plant;
  r.last_t = a.t;
  r.started = true;
}

void ElasticPlant::finish(const Report& r, RunSummary& sum) const {
  RigSummary& g = sum.rig;
  g.present = true;
  // never observed (the run ended before its start was evaluated): NaN, not +-1e300
  const double none = std::numeric_limits<double>::quiet_NaN();
  for (int i = 0; i < 3; ++i) {
    g.min_tension[i] = r.started ? r.min_tension(i) : none;
    g.max_tension[i] = r.started ? r.max_tension(i) : none;
    g.slack_time[i] = r.slack_time(i);
    g.slack_events[i] = r.slack_events[i];
    g.stop_time[i] = r.stop_time(i);
    g.arrivals[i] = r.arrivals[i];
    g.clipped_intervals[i] = r.clipped_intervals[i];
    g.clipped_time[i] = r.clipped_time(i);
    g.unrealisable_intervals[i] = r.unrealisable_intervals[i];
  }
}

namespace {

struct Spectrum {
  double max_real = -1e300, radius = 0.0;
  std::string mode;
};

Spectrum spectrum_of(const Eigen::MatrixXd& a) {
  static constexpr const char* kGroups[8] = {"position", "attitude",     "velocity", "angular rate",
                                             "trolley",  "trolley rate", "winch",    "winch rate"};
  const Eigen::EigenSolver<Eigen::MatrixXd> es(a, true);
  Spectrum sp;
  int worst = 0;
  for (int k = 0; k < a.rows(); ++k) {
    const std::complex<double> l = es.eigenvalues()(k);
    sp.radius = std::max(sp.radius, std::abs(l));
    if (l.real() > sp.max_real) sp.max_real = l.real(), worst = k;
  }
  // the group of states with the largest share of the eigenvector (scaled by state)
  const Eigen::VectorXcd v = es.eigenvectors().col(worst);
  double best = -1.0;
  for (int g = 0; g < a.rows() / 3; ++g) {
    const double w = v.segment(3 * g, 3).norm();
    if (w > best) best = w, sp.mode = kGroups[g];
  }
  char buf[64];
  std::snprintf(buf, sizeof buf, " (%.4g%+.4gi /s)", es.eigenvalues()(worst).real(),
                es.eigenvalues()(worst).imag());
  sp.mode += buf;
  return sp;
}

}  // namespace

ElasticStability elastic_stability_at_start(const Scenario& s0) {
  Scenario s = s0;
  s.plant.kind = PlantKind::elastic;
  if (s.controller.realisation == SwitchRealisation::sampled ||
      (s.controller.kind == ControllerKind::robust &&
       s.controller.realisation == SwitchRealisation::filippov))
    s.controller.realisation = SwitchRealisation::boundary_layer;
  // The continuous law has no samples: its linearisation ignores the sampled controller's
  // computation delay and measurement noise (docs/model.md).
  s.controller.computation_delay = ComputationDelay::none;
  s.controller.noise_pose.setZero();
  s.controller.noise_twist.setZero();
  const ClosedLoop<ElasticPlant> sys(s, ElasticPlant(s));
  auto ctx = sys.make_context();
  const int n = sys.state_size();
  std::vector<double> y(n), jac(static_cast<std::size_t>(n) * n);
  sys.initial_state(ctx, y.data());
  ModeChange ch[6];
  sys.decide_modes(ctx, 0.0, y.data(), 0, true, ch);
  sys.initialise_plant(ctx, y.data());
  sys.jacobian(ctx, 0.0, y.data(), jac.data());
  const Eigen::Map<const Eigen::MatrixXd> j(jac.data(), n, n);
  ElasticStability st;
  const Spectrum a = spectrum_of(j.topLeftCorner(kElasticStates, kElasticStates));
  const Spectrum h = spectrum_of(j.topLeftCorner(12, 12));
  st.max_real_servos = a.max_real, st.radius_servos = a.radius, st.mode_servos = a.mode;
  st.max_real_held = h.max_real, st.radius_held = h.radius, st.mode_held = h.mode;
  const auto w =
      wire_kinematics(s.geometry, s.plant.elastic, Eigen::Map<const ElasticState>(y.data()));
  for (int i = 0; i < 3; ++i) {
    const double al = std::abs(w[i].direction.dot(s.geometry.rails[i].direction));
    if (al > st.max_alignment) st.max_alignment = al, st.alignment_wire = i;
  }
  return st;
}

}  // namespace wiresim
