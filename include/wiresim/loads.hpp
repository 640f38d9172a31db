// External loads on the body: paper, gait, passive, material, table (MODEL.md §8), and the
// harmonic load of MODEL.md §11.
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <vector>

#include "wiresim/dynamics.hpp"
#include "wiresim/types.hpp"

namespace wiresim {

enum class LoadModel { paper, gait, passive, material, table, harmonic };

/// One sample of a tabulated load, t in s, force in N, torque in N m (world frame).
struct LoadSample {
  double t = 0.0;
  Vec3 force = Vec3::Zero();
  Vec3 torque = Vec3::Zero();
  bool operator==(const LoadSample&) const = default;
};

struct LoadSpec {
  LoadModel model = LoadModel::paper;
  double body_weight = 1000.0;  ///< W, N (gait, passive); the object's weight for material
  double cadence = 1.0;         ///< steps per second (gait, passive)
  double level = 1.0;           ///< gait-force level in [0, 1]: fraction of the envelope used
  /// Foot lever arm in the walking frame (anterior, lateral, down), m: tau_d = r_foot x f_d.
  /// Any size, small ones included (a body-weight-support rig's harness, MODEL.md §11).
  Vec3 foot_lever = Vec3(0.0, 0.3, 1.0);
  /// Gait vertical force: support_fraction W +- level support_amplitude W. The defaults are
  /// the paper's [0.7 W, 1.4 W]; a body-weight-support rig carries e.g. 0.45 W +- 0.15 W (§11).
  double support_fraction = 1.05;
  double support_amplitude = 0.35;
  /// `harmonic` (MODEL.md §11): f_d = force_mean + force_amplitude sin(frequency t),
  /// tau_d = torque_mean + torque_amplitude sin(frequency t), world frame. The defaults are the
  /// paper's load (MODEL.md §8), its special case.
  Vec3 force_mean = Vec3(250.0, 25.0, 1050.0);   ///< f0, N
  Vec3 force_amplitude = Vec3(0.0, 0.0, 350.0);  ///< f1, N
  Vec3 torque_mean = Vec3(250.0, 25.0, 0.0);     ///< tau0, N m
  Vec3 torque_amplitude = Vec3::Zero();          ///< tau1, N m
  double frequency = 3.14159265358979323846;     ///< omega, rad/s
  std::string table_file;                        ///< CSV file, for `table`
  std::vector<LoadSample> table;                 ///< the file's samples, sorted by t
  /// Every field equal: the same load (the observers share work between such runs).
  bool operator==(const LoadSpec&) const = default;
};

/// Horizontal unit vectors of the walking frame: anterior (along the reference's horizontal
/// travel) and lateral (anterior rotated +90 deg about z); vertical is world +z (down).
struct WalkingFrame {
  Vec3 anterior = Vec3::UnitX();
  Vec3 lateral = Vec3::UnitY();
  bool operator==(const WalkingFrame&) const = default;
};

WalkingFrame walking_frame(const Vec6& start, const Vec6& goal);

/// A load model ready to evaluate: no allocation per call.
class Load {
 public:
  Load() = default;
  Load(const LoadSpec& spec, const WalkingFrame& frame);

  Wrench at(double t) const;

  /// Centre and half-width of the box that holds every value the load can take, per world
  /// component: the envelope of MODEL.md §8 mapped through the walking frame by interval
  /// arithmetic (torques through r_foot x f). For `paper` it is the paper's §4 ranges.
  struct Envelope {
    Wrench centre;
    Wrench half_width;
  };
  Envelope envelope() const;

  /// Which components of at(t) (0..2 force, 3..5 torque) take the same value at every t, as
  /// the model is written (paper, material, harmonic without amplitude): the monitors that
  /// read the load on every grid point evaluate those once.
  std::array<bool, 6> constant_components() const;

  const LoadSpec& spec() const { return spec_; }
  const WalkingFrame& frame() const { return frame_; }

 private:
  LoadSpec spec_;
  WalkingFrame frame_;
  Vec3 lever_world_ = Vec3::Zero();
  // gait and passive: the walking box (centre, half-width per walking axis) and the three
  // profiles' normalisers (centre, half) of vertical, anterior, lateral, taken once at
  // construction: at() forms the same numbers from them as from the spec each call.
  Vec3 box_centre_ = Vec3::Zero(), box_half_ = Vec3::Zero();
  std::array<double, 6> norm_{0.0, 1.0, 0.0, 1.0, 0.0, 1.0};
};

/// Normalised gait profiles, periodic with one step period, each with range exactly [-1, 1].
/// Vertical: the double-hump dynamic-load-factor shape (harmonics 1 and 3 of the step rate);
/// anterior-posterior: braking then propulsion (harmonics 1 and 2); medial-lateral: one
/// oscillation per stride (half the step rate).
double gait_vertical_profile(double phase);
double gait_anterior_profile(double phase);
double gait_lateral_profile(double phase);

/// The largest load table read_load_table() accepts, bytes (about a million rows).
inline constexpr std::size_t kMaxLoadTableBytes = 64u << 20;

/// The whole text of an input file named by a study: a regular file (a FIFO, a device such as
/// /dev/zero or a directory is refused without blocking) of at most `max_bytes` bytes (read
/// at most max_bytes + 1 bytes, so a /proc file that grows while read is bounded too). Throws
/// std::runtime_error saying why ("PATH: is not a regular file (a FIFO)"; issue 10, defect 4).
std::string read_input_file(const std::string& path, std::size_t max_bytes);

/// Reads a CSV load table with header t,fx,fy,fz,tx,ty,tz (read_input_file, at most
/// kMaxLoadTableBytes). Throws std::runtime_error naming the file and line on a malformed
/// row, a missing or non-regular file, or times that do not increase.
std::vector<LoadSample> read_load_table(const std::string& path);

}  // namespace wiresim
