// The observers of a run (observers.hpp).
#include "wiresim/observers.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string_view>

#include "shared_cache.hpp"
#include "wiresim/regressor.hpp"

namespace wiresim {

// --- MetricAccumulator -------------------------------------------------------------------------

void MetricAccumulator::add(TrackingMetrics& m, double t, double tf, double pos, double att) {
  sum_pos_ += pos * pos;
  sum_att_ += att * att;
  ++n_;
  m.max_position = std::max(m.max_position, pos);
  m.max_attitude = std::max(m.max_attitude, att);
  if (t <= tf + 1e-12) {
    sum_pos_m_ += pos * pos;
    sum_att_m_ += att * att;
    ++n_m_;
    m.max_position_manoeuvre = std::max(m.max_position_manoeuvre, pos);
    m.max_attitude_manoeuvre = std::max(m.max_attitude_manoeuvre, att);
  }
  m.final_position = pos;
  m.final_attitude = att;
}

void MetricAccumulator::finish(TrackingMetrics& m) const {
  if (n_ == 0) {  // no grid point was evaluated: nothing was measured (NaN, not 0)
    const double none = std::numeric_limits<double>::quiet_NaN();
    m = TrackingMetrics{none, none, none, none, none, none, none, none, none, none};
    return;
  }
  if (n_ > 0) {
    m.rms_position = std::sqrt(sum_pos_ / n_);
    m.rms_attitude = std::sqrt(sum_att_ / n_);
  }
  if (n_m_ > 0) {
    m.rms_position_manoeuvre = std::sqrt(sum_pos_m_ / n_m_);
    m.rms_attitude_manoeuvre = std::sqrt(sum_att_m_ / n_m_);
  }
}

// --- WireMonitor -------------------------------------------------------------------------------

void WireMonitor::note_tension(double t, int wire, double tension) {
  as_.max_tension(wire) = std::max(as_.max_tension(wire), tension);
  if (tension < as_.min_tension) {
    as_.min_tension = tension;
    as_.min_tension_wire = wire;
    as_.min_tension_time = t;
  }
}

void WireMonitor::on_sample(double t, const std::array<WireState, 3>& wires, double cond_b) {
  as_.worst_condition = std::max(as_.worst_condition, cond_b);
  for (int i = 0; i < 3; ++i) {
    const double lam = wires[i].trolley;
    note_tension(t, i, wires[i].signed_tension);
    if (wires[i].degeneracy != WireDegeneracy::none || wires[i].signed_tension < 0)
      as_.wires_pulling = false;
    const Rail& rail = g_.rails[i];
    as_.trolley_min(i) = std::min(as_.trolley_min(i), lam);
    as_.trolley_max(i) = std::max(as_.trolley_max(i), lam);
    if (lam < rail.travel_min || lam > rail.travel_max) as_.trolleys_on_rails = false;
  }
}

void WireMonitor::on_restart(double t, const std::array<WireState, 3>& wires) {
  for (int i = 0; i < 3; ++i) {
    if (wires[i].degeneracy != WireDegeneracy::none) continue;
    const int sign = wires[i].signed_tension < 0 ? -1 : 1;
    if (wire_sign_[i] != 0 && sign != wire_sign_[i])
      events_.add(t, sign < 0 ? EventKind::wire_push : EventKind::wire_pull, i,
                  wires[i].signed_tension);
    wire_sign_[i] = sign;
    note_tension(t, i, wires[i].signed_tension);
    if (sign < 0) as_.wires_pulling = false;
    const Rail& rail = g_.rails[i];
    const double lam = wires[i].trolley;
    const int side = lam < rail.travel_min ? kBelow : (lam > rail.travel_max ? kAbove : kWithin);
    const bool in = side == kWithin;
    if (trolley_side_[i] != kUnknown && in != (trolley_side_[i] == kWithin))
      events_.add(t, in ? EventKind::trolley_back : EventKind::trolley_limit, i, lam);
    trolley_side_[i] = side;
    if (!in) as_.trolleys_on_rails = false;
    as_.trolley_min(i) = std::min(as_.trolley_min(i), lam);
    as_.trolley_max(i) = std::max(as_.trolley_max(i), lam);
  }
}

// A root that does not change what the monitor knows is not recorded. Near a crossing the
// witnesses' values are rounding noise (the wire solve's, ~1e-13 of the slope), and CVODE,
// continuing from the root, can read the noise's sign at the start of the next step as the old
// side and report the same crossing again 1e-13 s later (gait_sweep's run-00034 under
// wire_solve = "full": a second trolley_limit with no trolley_back between).
// A trolley is below, within or above its travel. On the ideal plant lambda can jump from one
// side to the other in one step (a wire passing parallel to its rail), and then both ends'
// roots fire at one instant; they arrive end by end (min first), so each is read against the
// side the trolley is on: a "leaves" from beyond the other end passed through the travel
// (its "back" there is recorded first), and a "back" through an end the trolley is not beyond
// is that same passage, already recorded.
void WireMonitor::on_root(double t, WitnessKind kind, int i, int sign) {
  if (kind == WitnessKind::wire_tension) {
    const bool push = sign < 0;
    if (wire_sign_[i] == (push ? -1 : 1)) return;
    events_.add(t, push ? EventKind::wire_push : EventKind::wire_pull, i, 0.0);
    wire_sign_[i] = push ? -1 : 1;
    if (push) {
      as_.wires_pulling = false;
      note_tension(t, i, 0.0);
    }
    return;
  }
  if (kind != WitnessKind::trolley_min && kind != WitnessKind::trolley_max) return;
  const Rail& rail = g_.rails[i];
  const bool at_min = kind == WitnessKind::trolley_min;
  const int beyond = at_min ? kBelow : kAbove;  // the side past this end
  const double end = at_min ? rail.travel_min : rail.travel_max;
  const double other_end = at_min ? rail.travel_max : rail.travel_min;
  int& side = trolley_side_[i];
  if (sign < 0) {  // the distance to this end falls through 0: leaves the travel here
    if (side == beyond) return;
    if (side == -beyond) events_.add(t, EventKind::trolley_back, i, other_end);
    events_.add(t, EventKind::trolley_limit, i, end);
    side = beyond;
    as_.trolleys_on_rails = false;
    return;
  }
  if (side != beyond && side != kUnknown) return;
  events_.add(t, EventKind::trolley_back, i, end);
  side = kWithin;
}

// --- BoundsMonitor -----------------------------------------------------------------------------

namespace {
double bound_ratio(double dev, double bound) {
  return bound > 0 ? dev / bound : (dev > 0 ? 1e300 : 0.0);
}

constexpr double kInf = std::numeric_limits<double>::infinity();

std::shared_ptr<const LoadGridBlock> make_block(const Load& load, double rate, long b) {
  auto block = std::make_shared<LoadGridBlock>();
  std::array<double, 6> hi, lo;
  hi.fill(-kInf);
  lo.fill(kInf);
  for (long i = 0; i < LoadGridBlock::kPoints; ++i) {
    // the grid's own t_k = k / rate (simulator.hpp, Grid::time)
    const Wrench w = load.at(static_cast<double>(b * LoadGridBlock::kPoints + i) / rate);
    for (int c = 0; c < 6; ++c) {
      const double v = c < 3 ? w.force(c) : w.torque(c - 3);
      if (v > hi[c]) hi[c] = v;  // a NaN compares false: skipped, as std::max skipped it
      if (v < lo[c]) lo[c] = v;
      block->max[c][i] = hi[c];
      block->min[c][i] = lo[c];
    }
  }
  return block;
}

// Block b of `load`'s grid at `rate`, made once per process while it stays among the last
// kCached blocks asked for: the robust runs of a sweep that share a load (the controller
// variants of one load point) read it once instead of once each.
std::shared_ptr<const LoadGridBlock> load_grid_block(const Load& load, double rate, long b) {
  struct Key {
    LoadSpec spec;
    WalkingFrame frame;
    double rate;
    long block;
    bool operator==(const Key&) const = default;
  };
  static detail::SharedCache<Key, LoadGridBlock, 64> cache;  // 64 x 96 kB
  return cache.get(Key{load.spec(), load.frame(), rate, b}, std::equal_to<Key>(),
                   [&] { return make_block(load, rate, b); });
}
}  // namespace

BoundsMonitor::BoundsMonitor(const Scenario& s, const ControlLaw& law, const Load& load,
                             Assumptions& as, double grid_rate)
    : load_(load), as_(as), robust_(law.n_robust > 0), grid_rate_(grid_rate) {
  max_before_.fill(-kInf);
  min_before_.fill(kInf);
  last_hi_.fill(std::numeric_limits<double>::quiet_NaN());  // equal to nothing: the first point
  last_lo_.fill(std::numeric_limits<double>::quiet_NaN());  // is always taken
  // Which entries parameter_vector fills from the load: those that change when one load
  // component does (each is a copy of that component).
  const ParamVec p0 = parameter_vector(law.layout, s.body, Wrench{});
  std::array<ParamVec, 6> pk;
  for (int k = 0; k < 6; ++k) {
    Wrench w;
    (k < 3 ? w.force : w.torque)(k % 3) = 1.0;
    pk[k] = parameter_vector(law.layout, s.body, w);
  }
  const std::array<bool, 6> constant = load.constant_components();
  const Wrench w0 = load.at(0.0);
  for (int r = 0; r < law.n_robust; ++r) {
    const int j = law.robust[r];
    int component = -1;
    for (int k = 0; k < 6; ++k)  // bits, not values: a NaN body entry is not a load entry
      if (std::memcmp(&pk[k](j), &p0(j), sizeof(double)) != 0) component = k;
    const double limit = law.bound(j) * (1.0 + 1e-9) + 1e-9;
    if (component < 0 || constant[component]) {
      // The body's entries, and load components that never change: the same deviation on
      // every grid point, taken once.
      const double value = component < 0   ? p0(j)
                           : component < 3 ? w0.force(component)
                                           : w0.torque(component - 3);
      const double dev = std::abs(value - law.nominal(j));
      fixed_ratio_ = std::max(fixed_ratio_, bound_ratio(dev, law.bound(j)));
      fixed_breaks_ = fixed_breaks_ || dev > limit;
      fixed_entries_ = true;
    } else {
      if (n_load_ == 6)  // parameter_vector has one entry per load component
        throw std::logic_error("BoundsMonitor: more than six load entries");
      component_[n_load_] = component;
      nominal_[n_load_] = law.nominal(j);
      bound_[n_load_] = law.bound(j);
      limit_[n_load_++] = limit;
    }
  }
}

void BoundsMonitor::on_grid(long k) {
  if (!robust_) return;
  double worst = as_.worst_bound_ratio;
  bool within = as_.loads_within_bounds;
  if (fixed_entries_) {
    worst = std::max(worst, fixed_ratio_);
    within = within && !fixed_breaks_;
  }
  if (n_load_ > 0) {
    const long b = k / LoadGridBlock::kPoints;
    const long i = k % LoadGridBlock::kPoints;
    while (block_index_ < b) {  // fold in every whole block passed, then take block b
      if (block_)
        for (int c = 0; c < 6; ++c) {
          max_before_[c] = std::max(max_before_[c], block_->max[c][LoadGridBlock::kPoints - 1]);
          min_before_[c] = std::min(min_before_[c], block_->min[c][LoadGridBlock::kPoints - 1]);
        }
      ++block_index_;
      block_ = load_grid_block(load_, grid_rate_, block_index_);
    }
    for (int r = 0; r < n_load_; ++r) {
      const int c = component_[r];
      const double hi = std::max(max_before_[c], block_->max[c][i]);
      const double lo = std::min(min_before_[c], block_->min[c][i]);
      // The ratio and the flag only grow, and they do only where an extreme moved (rarely
      // after the load's first period): an unchanged one adds nothing.
      if (hi == last_hi_[r] && lo == last_lo_[r]) continue;
      last_hi_[r] = hi;
      last_lo_[r] = lo;
      if (hi == -kInf) continue;  // only NaNs so far
      const double dev = std::max(std::abs(hi - nominal_[r]), std::abs(lo - nominal_[r]));
      worst = std::max(worst, bound_ratio(dev, bound_[r]));
      if (dev > limit_[r]) within = false;
    }
  }
  as_.worst_bound_ratio = worst;
  as_.loads_within_bounds = within;
}

// --- Recorder ----------------------------------------------------------------------------------

std::string repeated_unit(const std::string& unit, int width) {
  std::string out;
  for (int i = 0; i < width; ++i) out += (i ? ", " : "") + unit;
  return out;
}

std::string parameter_units(ParameterLayout layout) {
  std::string out;
  for (int j = 0; j < parameter_count(layout); ++j) {
    const char* unit = "kg";
    switch (parameter_group(layout, j)) {
      case ParameterGroup::mass:
        unit = "kg";
        break;
      case ParameterGroup::force:
        unit = "N";
        break;
      case ParameterGroup::torque:
        unit = "N m";
        break;
      case ParameterGroup::inertia:
        unit = "kg m^2";
        break;
    }
    out += (j ? ", " : "") + std::string(unit);
  }
  return out;
}

int Recorder::add(const char* name, std::string unit, const char* desc, int width, std::size_t n) {
  Channel c;
  c.name = name;
  c.unit = std::move(unit);
  c.description = desc;
  c.width = width;
  c.data.reserve(n * width);
  channels_.push_back(std::move(c));
  return static_cast<int>(channels_.size()) - 1;
}

Recorder::Recorder(const Scenario& s, const ControlLaw& law, std::size_t n, bool enabled,
                   const ChannelSpec* plant_specs, int n_plant)
    : enabled_(enabled) {
  if (!enabled) return;
  auto want = [&](const char* name) {
    for (std::size_t i = 0; i < kChannelNames.size(); ++i)
      if (std::string_view(kChannelNames[i]) == name) return ((s.output.channels >> i) & 1u) != 0;
    return true;  // a plant channel without a selection bit is always stored
  };
  channels_.reserve(16 + n_plant);
  // One unit per column, comma-separated (docs/results-format.md, format 3).
  c_t_ = add("t", "s", "time", 1, n);  // always
  const std::string pose = "m, m, m, rad, rad, rad";
  if (want("q")) c_q_ = add("q", pose, "pose (x, y, z, roll, pitch, yaw)", 6, n);
  if (want("q_d")) c_qd_ = add("q_d", pose, "reference pose", 6, n);
  if (want("e")) c_e_ = add("e", pose, "tracking error q - q_d", 6, n);
  if (want("s"))
    c_s_ = add("s", "m/s, m/s, m/s, rad/s, rad/s, rad/s", "sliding variable nu - nu_r", 6, n);
  if (want("p_hat"))
    c_p_ = add("p_hat", parameter_units(law.layout),
               "parameters used by the controller (adapted estimates, robust nominals)",
               law.n_params, n);
  if (want("u"))
    c_u_ =
        add("u", repeated_unit("N", 9), "commanded tension vectors T1, T2, T3 (world frame)", 9, n);
  if (want("tension"))
    c_ten_ = add("tension", repeated_unit("N", 3),
                 "signed wire tensions (negative: the wire would push)", 3, n);
  if (want("trolley"))
    c_lam_ =
        add("trolley", repeated_unit("m", 3), "trolley positions lambda_i along their rails", 3, n);
  if (want("length")) c_len_ = add("length", repeated_unit("m", 3), "wire lengths", 3, n);
  if (want("sigma"))
    c_sig_ = add("sigma", repeated_unit("1", 6), "switching values (sgn, sigma_eq, sat)", 6, n);
  if (want("k")) c_k_ = add("k", "N, N, N, N m, N m, N m", "switching gains k_i", 6, n);
  if (want("cond_B")) c_cond_ = add("cond_B", "1", "1-norm condition number of B", 1, n);
  int width = 0;
  first_plant_ = static_cast<int>(channels_.size());
  for (int p = 0; p < n_plant; ++p) {
    plant_offset_.push_back(width);
    width += plant_specs[p].width;
    if (want(plant_specs[p].name)) {
      // A plant channel's spec gives the unit of one column; every column has it.
      add(plant_specs[p].name, repeated_unit(plant_specs[p].unit, plant_specs[p].width),
          plant_specs[p].description, plant_specs[p].width, n);
    } else {
      plant_offset_.back() = -1 - plant_offset_.back();  // not stored
    }
  }
  n_plant_ = n_plant;
  plant_values_.assign(static_cast<std::size_t>(std::max(width, 1)), 0.0);
}

namespace {
template <typename V>
void append(std::vector<Channel>& ch, int c, const V& v) {
  if (c < 0) return;
  for (int i = 0; i < v.size(); ++i) ch[c].data.push_back(v(i));
}
}  // namespace

void Recorder::record(double t, const Eigen::Map<const Vec6>& q, const Evaluation& ev,
                      const ParamVec* p_used, const Vec3& ten, const Vec3& lam, const Vec3& len,
                      double cond) {
  if (!enabled_) return;
  channels_[c_t_].data.push_back(t);
  append(channels_, c_q_, q);
  append(channels_, c_qd_, ev.ts.ref.q);
  append(channels_, c_e_, ev.ts.e);
  append(channels_, c_s_, ev.ts.s);
  if (c_p_ >= 0 && p_used) append(channels_, c_p_, *p_used);
  append(channels_, c_u_, ev.u);
  append(channels_, c_ten_, ten);
  append(channels_, c_lam_, lam);
  append(channels_, c_len_, len);
  append(channels_, c_sig_, ev.sigma);
  append(channels_, c_k_, ev.ctrl.k);
  if (c_cond_ >= 0) channels_[c_cond_].data.push_back(cond);
  int stored = first_plant_;
  for (int p = 0; p < n_plant_; ++p) {
    if (plant_offset_[p] < 0) continue;
    Channel& c = channels_[stored++];
    const double* v = plant_values_.data() + plant_offset_[p];
    c.data.insert(c.data.end(), v, v + c.width);
  }
}

// --- SlidingClock, ChatteringGuard --------------------------------------------------------------

void SlidingClock::account(unsigned before, unsigned after, double t) {
  for (int i = 0; i < 6; ++i) {
    const unsigned bit = 1u << i;
    if (!(before & bit) && (after & bit)) since_[i] = t;
    if ((before & bit) && !(after & bit)) time_[i] += t - since_[i];
  }
}

bool ChatteringGuard::check(double t, std::string& message) {
  if (std::abs(t - last_event_t_) <= 1e-12 * std::max(1.0, t)) {
    ++events_here_;
  } else {
    events_here_ = 0;
    last_event_t_ = t;
  }
  while (!recent_.empty() && recent_.front().first < t - solver_.chattering_window)
    recent_.pop_front();
  const bool stuck = events_here_ >= solver_.max_events_at_instant;
  if (!stuck && static_cast<int>(recent_.size()) <= solver_.chattering_events) return false;
  std::array<int, 6> count{};
  for (const auto& r : recent_) ++count[r.second];
  int worst = 0;
  for (int i = 1; i < 6; ++i)
    if (count[i] > count[worst]) worst = i;
  char buf[240];
  if (stuck)
    std::snprintf(buf, sizeof buf,
                  "surface s_%d is stuck: %d restarts at t = %.9g s without progress", worst + 1,
                  events_here_, t);
  else
    std::snprintf(buf, sizeof buf,
                  "surface s_%d chattered: %d events on it (%zu in all) in [%.6f, %.6f] s",
                  worst + 1, count[worst], recent_.size(), recent_.front().first, t);
  message = buf;
  return true;
}

}  // namespace wiresim
