#include "wiresim/loads.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <numbers>
#include <sstream>
#include <stdexcept>

#include "wiresim/rotation.hpp"

namespace wiresim {

namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;

// Raw harmonic shapes (one step period = phase 0..1), before normalisation to [-1, 1].
// Vertical: the dynamic-load-factor form of walking loads, F = G (1 + sum a_n sin(2 pi n f t -
// phi_n)) with a = (0.4, 0.1, 0.1), phi = (0, pi/2, pi/2).
// The _from forms take s1 = sin(2 pi ph), the fundamental both shapes share (Load::at
// evaluates it once for the two: the same value, so the same bits).
double raw_vertical_from(double s1, double ph) {
  return 0.4 * s1 + 0.1 * std::sin(2.0 * kTwoPi * ph - std::numbers::pi / 2) +
         0.1 * std::sin(3.0 * kTwoPi * ph - std::numbers::pi / 2);
}
double raw_vertical(double ph) { return raw_vertical_from(std::sin(kTwoPi * ph), ph); }
// Anterior-posterior: braking then propulsion within a step.
double raw_anterior_from(double s1, double ph) { return -s1 + 0.25 * std::sin(2.0 * kTwoPi * ph); }
double raw_anterior(double ph) { return raw_anterior_from(std::sin(kTwoPi * ph), ph); }
// Medial-lateral: one oscillation per stride (two steps).
double raw_lateral(double ph) { return std::sin(std::numbers::pi * ph); }

struct Normaliser {
  double centre, half;
};

// Affine map of a raw shape onto [-1, 1]: its extremes over one period, found on a fine grid
// and refined by parabolic interpolation.
Normaliser normaliser(double (*f)(double), double period) {
  constexpr int n = 20000;
  double lo = 1e300, hi = -1e300;
  for (int k = 0; k < n; ++k) {
    const double h = period / n;
    const double x = k * h;
    const double y0 = f(x - h), y1 = f(x), y2 = f(x + h);
    double y = y1;
    const double den = y0 - 2.0 * y1 + y2;
    if ((y1 >= y0 && y1 >= y2) || (y1 <= y0 && y1 <= y2)) {
      if (den != 0.0) {
        const double dx = 0.5 * h * (y0 - y2) / den;
        y = f(x + dx);
      }
    }
    lo = std::min({lo, y, y1});
    hi = std::max({hi, y, y1});
  }
  return {0.5 * (hi + lo), 0.5 * (hi - lo)};
}

const Normaliser& vertical_norm() {
  static const Normaliser n = normaliser(raw_vertical, 1.0);
  return n;
}
const Normaliser& anterior_norm() {
  static const Normaliser n = normaliser(raw_anterior, 1.0);
  return n;
}
const Normaliser& lateral_norm() {
  static const Normaliser n = normaliser(raw_lateral, 2.0);
  return n;
}

double apply(const Normaliser& n, double raw) {
  return std::clamp((raw - n.centre) / n.half, -1.0, 1.0);
}

// Envelope of the gait model as (centre, half-width) of (anterior, lateral, vertical), per W.
struct WalkingBox {
  Vec3 centre, half;
};

WalkingBox walking_box(const LoadSpec& s) {
  const double w = s.body_weight;
  switch (s.model) {
    case LoadModel::gait:
      return {Vec3(0.025 * w, 0.0, s.support_fraction * w),
              s.level * Vec3(0.225 * w, 0.025 * w, s.support_amplitude * w)};
    case LoadModel::passive:
      return {Vec3(0.0, 0.0, w), s.level * Vec3(0.02 * w, 0.01 * w, 0.0)};
    default:
      return {Vec3::Zero(), Vec3::Zero()};
  }
}

}  // namespace

double gait_vertical_profile(double phase) { return apply(vertical_norm(), raw_vertical(phase)); }
double gait_anterior_profile(double phase) { return apply(anterior_norm(), raw_anterior(phase)); }
double gait_lateral_profile(double phase) { return apply(lateral_norm(), raw_lateral(phase)); }

WalkingFrame walking_frame(const Vec6& start, const Vec6& goal) {
  Vec3 d = goal.head<3>() - start.head<3>();
  d.z() = 0.0;
  WalkingFrame f;
  if (d.norm() > 1e-9) f.anterior = d.normalized();
  f.lateral = Vec3(-f.anterior.y(), f.anterior.x(), 0.0);
  return f;
}

Load::Load(const LoadSpec& spec, const WalkingFrame& frame) : spec_(spec), frame_(frame) {
  lever_world_ = frame.anterior * spec.foot_lever.x() + frame.lateral * spec.foot_lever.y() +
                 Vec3::UnitZ() * spec.foot_lever.z();
  // Force the static normalisers now, not inside a right-hand side on some thread; only for
  // the models that read them (each costs about 10^7 instructions, once per process: the rig's
  // harmonic load and the paper's need none).
  if (spec.model == LoadModel::gait || spec.model == LoadModel::passive) {
    const WalkingBox box = walking_box(spec);
    box_centre_ = box.centre;
    box_half_ = box.half;
    norm_ = {vertical_norm().centre, vertical_norm().half,  anterior_norm().centre,
             anterior_norm().half,   lateral_norm().centre, lateral_norm().half};
  }
}

Wrench Load::at(double t) const {
  Wrench w;
  switch (spec_.model) {
    case LoadModel::paper:
      // MODEL.md §8: the paper's literal load, f_d = (250, 25, 1050 + 350 sin(pi t)) N,
      // tau_d = (250, 25, 0) N m.
      w.force = Vec3(250.0, 25.0, 1050.0 + 350.0 * std::sin(std::numbers::pi * t));
      w.torque = Vec3(250.0, 25.0, 0.0);
      return w;
    case LoadModel::gait:
    case LoadModel::passive: {
      // gait_*_profile with the normalisers and the walking box taken at construction
      const Normaliser nv{norm_[0], norm_[1]}, na{norm_[2], norm_[3]}, nl{norm_[4], norm_[5]};
      const double ph = spec_.cadence * t;
      const double step = ph - std::floor(ph);
      const double s1 = std::sin(kTwoPi * step);
      const double ap = box_centre_.x() + box_half_.x() * apply(na, raw_anterior_from(s1, step));
      const double ph2 = ph - 2.0 * std::floor(0.5 * ph);
      const double ml = box_centre_.y() + box_half_.y() * apply(nl, raw_lateral(ph2));
      const double v = box_centre_.z() + box_half_.z() * apply(nv, raw_vertical_from(s1, step));
      w.force = frame_.anterior * ap + frame_.lateral * ml + Vec3::UnitZ() * v;
      w.torque = lever_world_.cross(w.force);
      return w;
    }
    case LoadModel::material:
      w.force = Vec3(0.0, 0.0, spec_.body_weight);
      return w;
    case LoadModel::harmonic: {
      // MODEL.md §11: f_d = f0 + f1 sin(omega t), tau_d = tau0 + tau1 sin(omega t).
      const double sn = std::sin(spec_.frequency * t);
      w.force = spec_.force_mean + spec_.force_amplitude * sn;
      w.torque = spec_.torque_mean + spec_.torque_amplitude * sn;
      return w;
    }
    case LoadModel::table: {
      const auto& tab = spec_.table;
      if (tab.empty()) return w;
      if (t <= tab.front().t) return {tab.front().force, tab.front().torque};
      if (t >= tab.back().t) return {tab.back().force, tab.back().torque};
      const auto it = std::upper_bound(tab.begin(), tab.end(), t,
                                       [](double v, const LoadSample& s) { return v < s.t; });
      const LoadSample& b = *it;
      const LoadSample& a = *(it - 1);
      const double f = (t - a.t) / (b.t - a.t);
      w.force = a.force + f * (b.force - a.force);
      w.torque = a.torque + f * (b.torque - a.torque);
      return w;
    }
  }
  return w;
}

std::array<bool, 6> Load::constant_components() const {
  std::array<bool, 6> c{};
  switch (spec_.model) {
    case LoadModel::paper:  // only f_dz = 1050 + 350 sin(pi t) varies
      c = {true, true, false, true, true, true};
      break;
    case LoadModel::material:
      c.fill(true);
      break;
    case LoadModel::harmonic:  // f0 + 0 sin(omega t) == f0 (a -0 may come back +0)
      for (int k = 0; k < 3; ++k) {
        c[k] = spec_.force_amplitude(k) == 0.0;
        c[3 + k] = spec_.torque_amplitude(k) == 0.0;
      }
      break;
    default:  // gait, passive, table: every component may vary
      break;
  }
  return c;
}

Load::Envelope Load::envelope() const {
  Envelope e;
  switch (spec_.model) {
    case LoadModel::paper:
      // The paper's §4 ranges for W = 1000 N: f_dz in [0.7 W, 1.4 W], f_dx in [-0.20 W, 0.25 W],
      // f_dy within +-0.025 W; torques as MODEL.md §9 (centre (25, 0, 0), half (225, 25, 25)).
      e.centre = {Vec3(25.0, 0.0, 1050.0), Vec3(25.0, 0.0, 0.0)};
      e.half_width = {Vec3(225.0, 25.0, 350.0), Vec3(225.0, 25.0, 25.0)};
      return e;
    case LoadModel::gait:
    case LoadModel::passive: {
      const WalkingBox box = walking_box(spec_);
      Mat3 basis;  // world = basis * walking
      basis << frame_.anterior, frame_.lateral, Vec3::UnitZ();
      e.centre.force = basis * box.centre;
      e.half_width.force = basis.cwiseAbs() * box.half;
      const Mat3 s = skew(lever_world_);
      e.centre.torque = s * e.centre.force;
      e.half_width.torque = s.cwiseAbs() * e.half_width.force;
      return e;
    }
    case LoadModel::material:
      e.centre.force = Vec3(0.0, 0.0, spec_.body_weight);
      return e;
    case LoadModel::harmonic:
      e.centre = {spec_.force_mean, spec_.torque_mean};
      e.half_width = {spec_.force_amplitude.cwiseAbs(), spec_.torque_amplitude.cwiseAbs()};
      return e;
    case LoadModel::table: {
      if (spec_.table.empty()) return e;
      Vec3 flo = spec_.table.front().force, fhi = flo;
      Vec3 tlo = spec_.table.front().torque, thi = tlo;
      for (const auto& s : spec_.table) {
        flo = flo.cwiseMin(s.force);
        fhi = fhi.cwiseMax(s.force);
        tlo = tlo.cwiseMin(s.torque);
        thi = thi.cwiseMax(s.torque);
      }
      e.centre = {0.5 * (flo + fhi), 0.5 * (tlo + thi)};
      e.half_width = {0.5 * (fhi - flo), 0.5 * (thi - tlo)};
      return e;
    }
  }
  return e;
}

std::string read_input_file(const std::string& path, std::size_t max_bytes) {
  // O_NONBLOCK: opening a FIFO without a writer must not block; fstat() then refuses it.
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) throw std::runtime_error(path + ": cannot open: " + std::strerror(errno));
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  struct stat st {};
  if (::fstat(fd, &st) != 0)
    throw std::runtime_error(path + ": cannot stat: " + std::strerror(errno));
  if (!S_ISREG(st.st_mode)) {
    const char* kind = S_ISFIFO(st.st_mode)   ? "a FIFO"
                       : S_ISCHR(st.st_mode)  ? "a character device"
                       : S_ISBLK(st.st_mode)  ? "a block device"
                       : S_ISDIR(st.st_mode)  ? "a directory"
                       : S_ISSOCK(st.st_mode) ? "a socket"
                                              : "not a plain file";
    throw std::runtime_error(path + ": is not a regular file (it is " + std::string(kind) + ")");
  }
  const auto too_large = [&] {
    return std::runtime_error(path + ": is larger than the limit of " + std::to_string(max_bytes) +
                              " bytes");
  };
  if (static_cast<std::uintmax_t>(st.st_size) > max_bytes) throw too_large();
  std::string text;
  char buf[65536];
  for (;;) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) throw std::runtime_error(path + ": cannot read: " + std::strerror(errno));
    if (n == 0) break;
    if (text.size() + static_cast<std::size_t>(n) > max_bytes) throw too_large();
    text.append(buf, static_cast<std::size_t>(n));
  }
  return text;
}

std::vector<LoadSample> read_load_table(const std::string& path) {
  std::istringstream in(read_input_file(path, kMaxLoadTableBytes));
  std::vector<LoadSample> out;
  std::string line;
  int lineno = 0;
  bool header = false;
  while (std::getline(in, line)) {
    ++lineno;
    if (line.empty() || line[0] == '#') continue;
    if (!header) {
      header = true;
      std::string h = line;
      h.erase(std::remove_if(h.begin(), h.end(), ::isspace), h.end());
      if (h != "t,fx,fy,fz,tx,ty,tz")
        throw std::runtime_error(path + ":" + std::to_string(lineno) +
                                 ": expected the header 't,fx,fy,fz,tx,ty,tz', found '" + line +
                                 "'");
      continue;
    }
    std::stringstream ss(line);
    std::string cell;
    double v[7];
    int n = 0;
    while (std::getline(ss, cell, ',')) {
      if (n >= 7) break;
      std::size_t used = 0;
      try {
        v[n] = std::stod(cell, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      const auto rest = cell.find_first_not_of(" \t\r", used);
      if (used == 0 || rest != std::string::npos || !std::isfinite(v[n]))
        throw std::runtime_error(path + ":" + std::to_string(lineno) + ": column " +
                                 std::to_string(n + 1) + " is not a finite number: '" + cell + "'");
      ++n;
    }
    if (n != 7 || ss.rdbuf()->in_avail() > 0)
      throw std::runtime_error(path + ":" + std::to_string(lineno) +
                               ": expected 7 columns (t,fx,fy,fz,tx,ty,tz)");
    if (!out.empty() && v[0] <= out.back().t)
      throw std::runtime_error(path + ":" + std::to_string(lineno) +
                               ": times must increase strictly");
    out.push_back({v[0], Vec3(v[1], v[2], v[3]), Vec3(v[4], v[5], v[6])});
  }
  if (out.size() < 2) throw std::runtime_error(path + ": a load table needs at least two rows");
  return out;
}

}  // namespace wiresim
