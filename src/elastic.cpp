// The physical plant of MODEL.md §10 (elastic.hpp).
#include "wiresim/elastic.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <string>
#include <unsupported/Eigen/AutoDiff>

#include "shared_cache.hpp"
#include "wiresim/rotation.hpp"

namespace wiresim {

namespace {

namespace ix = elastic_index;

template <class S>
using V3 = Eigen::Matrix<S, 3, 1>;
template <class S>
using M3 = Eigen::Matrix<S, 3, 3>;
template <class S>
using VY = Eigen::Matrix<S, kElasticStates, 1>;
template <class S>
using VC = Eigen::Matrix<S, kElasticCommands, 1>;

// R(theta) = Rz(psi) Ry(vartheta) Rx(phi) (MODEL.md §1), for any scalar type.
template <class S>
M3<S> rotation_t(const V3<S>& th) {
  using std::cos;
  using std::sin;
  const S cf = cos(th(0)), sf = sin(th(0));
  const S ct = cos(th(1)), st = sin(th(1));
  const S cp = cos(th(2)), sp = sin(th(2));
  M3<S> r;
  r(0, 0) = cp * ct;
  r(0, 1) = cp * st * sf - sp * cf;
  r(0, 2) = cp * st * cf + sp * sf;
  r(1, 0) = sp * ct;
  r(1, 1) = sp * st * sf + cp * cf;
  r(1, 2) = sp * st * cf - cp * sf;
  r(2, 0) = -st;
  r(2, 1) = ct * sf;
  r(2, 2) = ct * cf;
  return r;
}

// theta_dot = E(theta)^{-1} omega in closed form (rotation.cpp's euler_rates, any scalar).
template <class S>
V3<S> euler_rates_t(const V3<S>& th, const V3<S>& w) {
  using std::cos;
  using std::sin;
  const S ct = cos(th(1)), st = sin(th(1));
  const S cp = cos(th(2)), sp = sin(th(2));
  const S a = cp * w(0) + sp * w(1);
  const S b = -sp * w(0) + cp * w(1);
  const S phi_dot = a / ct;
  V3<S> out;
  out(0) = phi_dot;
  out(1) = b;
  out(2) = w(2) + st * phi_dot;
  return out;
}

template <class S>
S servo_t(double omega, double zeta, const S& target, const S& position, const S& rate_ref,
          const S& rate) {
  return omega * omega * (target - position) + 2.0 * zeta * omega * (rate_ref - rate);
}

// The plant's right-hand side for any scalar (double, or AutoDiffScalar for the Jacobian).
template <class S>
VY<S> rhs_t(const Geometry& geometry, const Body& body, const ElasticParams& p,
            const ElasticModes& modes, const ElasticInputs& in, const VY<S>& y, const VC<S>& cmd) {
  const Vec3& trolley_rate_ff = in.trolley_rate_ff;
  const Wrench& load = in.load;
  using std::sqrt;
  const V3<S> x = y.template segment<3>(ix::position);
  const V3<S> th = y.template segment<3>(ix::attitude);
  const V3<S> v = y.template segment<3>(ix::velocity);
  const V3<S> w = y.template segment<3>(ix::omega);
  const M3<S> rot = rotation_t<S>(th);
  V3<S> force = load.force.template cast<S>();
  V3<S> torque = load.torque.template cast<S>();
  VY<S> dy;
  for (int i = 0; i < 3; ++i) {
    const Rail& rail = geometry.rails[i];
    const V3<S> s = rail.direction.template cast<S>();
    const V3<S> r = rot * geometry.attachments[i].template cast<S>();
    const S lam = y(ix::trolley + i), lam_d = y(ix::trolley_rate + i);
    const S len = y(ix::length + i), len_d = y(ix::length_rate + i);
    // MODEL.md §10 "Wires": a_i, d_i, l_i, n_hat_i, l_dot_i, e_i, f_i.
    const V3<S> d = rail.origin.template cast<S>() + s * lam - x - r;
    const S ell = sqrt(d.dot(d));
    const V3<S> n = d / ell;
    const V3<S> rel = s * lam_d - v - w.cross(r);
    const S ell_d = n.dot(rel);
    const double ea = p.ea(i);
    if (modes.wire[i] == WireMode::taut) {
      const S t = (ea / len) * (ell - len + p.beta(i) * (ell_d - len_d));
      const V3<S> tn = t * n;
      force += tn;
      torque += r.cross(tn);
    }
    // Trolley servo, with its stop or limit mode (MODEL.md §10 "Actuators", "Rail ends").
    const S ff = p.trolley_feedforward ? S(trolley_rate_ff(i)) : S(0.0);
    const S acc = servo_t<S>(p.omega_t, p.zeta, cmd(i), lam, ff, lam_d);
    switch (modes.trolley[i]) {
      case TrolleyMode::free:
        dy(ix::trolley + i) = lam_d;
        dy(ix::trolley_rate + i) = acc;
        break;
      case TrolleyMode::stop_min:
      case TrolleyMode::stop_max:
        dy(ix::trolley + i) = S(0.0);
        dy(ix::trolley_rate + i) = S(0.0);
        break;
      case TrolleyMode::speed_min:
      case TrolleyMode::speed_max:
        dy(ix::trolley + i) = lam_d;
        dy(ix::trolley_rate + i) = S(0.0);
        break;
      case TrolleyMode::accel_min:
        dy(ix::trolley + i) = lam_d;
        dy(ix::trolley_rate + i) = S(-p.trolley_accel_limit);
        break;
      case TrolleyMode::accel_max:
        dy(ix::trolley + i) = lam_d;
        dy(ix::trolley_rate + i) = S(p.trolley_accel_limit);
        break;
    }
    // Winch servo: L* = l EA/(EA + t*), L_dot^ref = l_dot EA/(EA + t*).
    S len_cmd, len_d_ref;
    if (in.winch_held) {
      len_cmd = S(in.held_length(i));
      len_d_ref = S(0.0);
    } else {
      const S k = ea / (ea + cmd(3 + i));
      len_cmd = ell * k;
      len_d_ref = p.winch_feedforward ? S(ell_d * k) : S(0.0);
    }
    dy(ix::length + i) = len_d;
    dy(ix::length_rate + i) = servo_t<S>(p.omega_w, p.zeta, len_cmd, len, len_d_ref, len_d);
  }
  // The body: MODEL.md §3 with sum t_i n_hat_i and sum r_i x t_i n_hat_i.
  const Mat3 j0_inv = body.inertia.inverse();
  const M3<S> jw = rot * body.inertia.template cast<S>() * rot.transpose();
  const M3<S> jw_inv = rot * j0_inv.template cast<S>() * rot.transpose();
  dy.template segment<3>(ix::position) = v;
  dy.template segment<3>(ix::attitude) = euler_rates_t<S>(th, w);
  dy.template segment<3>(ix::velocity) = kGravity.template cast<S>() + force / S(body.mass);
  const V3<S> jwv = jw * w;
  dy.template segment<3>(ix::omega) = jw_inv * (torque - w.cross(jwv));
  return dy;
}

constexpr int kAdWidth = kElasticStates + kElasticCommands;
using AdDer = Eigen::Matrix<double, kAdWidth, 1>;
using Ad = Eigen::AutoDiffScalar<AdDer>;

}  // namespace

std::array<WireKinematics, 3> wire_kinematics(const Geometry& geometry, const ElasticParams& p,
                                              const ElasticState& y) {
  return wire_kinematics(geometry, p, y, rotation_matrix(Vec3(y.segment<3>(ix::attitude))));
}

std::array<WireKinematics, 3> wire_kinematics(const Geometry& geometry, const ElasticParams& p,
                                              const ElasticState& y, const Mat3& rot) {
  std::array<WireKinematics, 3> out;
  const Vec3 x = y.segment<3>(ix::position);
  const Vec3 v = y.segment<3>(ix::velocity);
  const Vec3 w = y.segment<3>(ix::omega);
  for (int i = 0; i < 3; ++i) {
    const Rail& rail = geometry.rails[i];
    WireKinematics& k = out[i];
    const double lam = y(ix::trolley + i), lam_d = y(ix::trolley_rate + i);
    const double len = y(ix::length + i), len_d = y(ix::length_rate + i);
    k.lever = rot * geometry.attachments[i];
    k.trolley = rail.origin + lam * rail.direction;
    const Vec3 d = k.trolley - x - k.lever;
    k.length = d.norm();
    k.direction = d / k.length;
    k.length_rate = k.direction.dot(lam_d * rail.direction - v - w.cross(k.lever));
    k.stretch = k.length - len;
    k.force = p.ea(i) / len * (k.stretch + p.beta(i) * (k.length_rate - len_d));
    k.tension = rope_tension(k.stretch, k.force);
  }
  return out;
}

Vec6 rope_wrench(const std::array<WireKinematics, 3>& wires, const Vec3& tensions) {
  Vec6 w = Vec6::Zero();
  for (int i = 0; i < 3; ++i) {
    const Vec3 f = tensions(i) * wires[i].direction;
    w.head<3>() += f;
    w.tail<3>() += wires[i].lever.cross(f);
  }
  return w;
}

std::array<WireCommand, 3> actuator_commands(const Geometry& geometry, const WireFrame& frame,
                                             const Vec9& u, const ElasticParams& p) {
  std::array<WireCommand, 3> out;
  const double scale = std::max(1.0, u.norm());
  for (int i = 0; i < 3; ++i) {
    const Rail& rail = geometry.rails[i];
    WireCommand& c = out[i];
    const Vec3 t = u.segment<3>(3 * i);
    const Vec3& s = rail.direction;
    // §4's in-plane solve of c_i + mu T_i = b_i + lambda s_i (as geometry.cpp's solve_wires):
    // mu = N_mu / D, lambda = N_lambda / D, D = |T|^2 |s|^2 - (T.s)^2 = |T x s|^2 >= 0.
    const Vec3 d = rail.origin - frame.attachment[i];
    const double tt = t.dot(t), ts = t.dot(s), ss = s.dot(s);
    const double td = t.dot(d), sd = s.dot(d);
    // = tt ss - ts^2 (Lagrange), without its cancellation near the rail
    const double det = t.cross(s).squaredNorm();
    const double n_mu = ss * td - ts * sd;      // = T . d_perp (d_perp: d without its s part)
    const double n_lambda = ts * td - tt * sd;  // lambda* = n_lambda / det
    const double tnorm = std::sqrt(tt);
    if (tnorm <= 1e-12 * scale) {
      // No wire direction: command the foot of the perpendicular from c_i (the shortest wire).
      const double foot = -sd / ss;
      c.trolley_unclamped = foot;
      c.signed_tension = 0.0;
      c.pulling = 0.0;
      c.travel_min = foot - rail.travel_min;
      c.travel_max = rail.travel_max - foot;
    } else {
      const double norm = tt * ss;
      c.pulling = n_mu / (tnorm * ss);
      c.travel_min = (n_lambda - rail.travel_min * det) / norm;
      c.travel_max = (rail.travel_max * det - n_lambda) / norm;
      c.signed_tension = n_mu > 0.0 ? tnorm : -tnorm;
      if (det <= 1e-12 * norm) {
        // Along the rail: lambda* is at its pole. Drive to the end T_i points to along s_i.
        c.parallel = true;
        c.signed_tension = tnorm;  // as solve_wires: no defined sign, reported as parallel
        c.trolley_unclamped = std::numeric_limits<double>::quiet_NaN();
      } else {
        c.trolley_unclamped = n_lambda / det;
      }
    }
    if (c.parallel) {
      c.trolley = ts > 0.0 ? rail.travel_max : rail.travel_min;
      c.clamped = true;
    } else {
      c.trolley = std::clamp(c.trolley_unclamped, rail.travel_min, rail.travel_max);
      c.clamped = c.trolley != c.trolley_unclamped;
    }
    c.tension = c.signed_tension;
    if (c.tension < p.t_floor) {
      c.tension = p.t_floor;
      c.clipped = true;
    }
    if (has_limit(p.winch_peak_tension) && c.tension > p.winch_peak_tension) {
      c.tension = p.winch_peak_tension;
      c.peak_limited = true;
    }
  }
  return out;
}

ElasticCommandVec command_vector(const std::array<WireCommand, 3>& c) {
  ElasticCommandVec v;
  for (int i = 0; i < 3; ++i) {
    v(i) = c[i].trolley;
    v(3 + i) = c[i].tension;
  }
  return v;
}

ElasticState elastic_rhs(const Geometry& geometry, const Body& body, const ElasticParams& p,
                         const ElasticModes& modes, const ElasticInputs& in,
                         const ElasticState& y) {
  return rhs_t<double>(geometry, body, p, modes, in, y, in.command);
}

void elastic_jacobian(const Geometry& geometry, const Body& body, const ElasticParams& p,
                      const ElasticModes& modes, const ElasticInputs& in, const ElasticState& y,
                      ElasticJacobian& dfdy, ElasticCommandJacobian& dfdu) {
  VY<Ad> ya;
  VC<Ad> ca;
  for (int k = 0; k < kElasticStates; ++k) ya(k) = Ad(y(k), kAdWidth, k);
  for (int k = 0; k < kElasticCommands; ++k)
    ca(k) = Ad(in.command(k), kAdWidth, kElasticStates + k);
  const VY<Ad> f = rhs_t<Ad>(geometry, body, p, modes, in, ya, ca);
  for (int r = 0; r < kElasticStates; ++r) {
    const AdDer& g = f(r).derivatives();
    dfdy.row(r) = g.head<kElasticStates>().transpose();
    dfdu.row(r) = g.tail<kElasticCommands>().transpose();
  }
}

namespace {
// elastic_directional's passes: W directions of (dy, du) through rhs_t at once.
template <int W>
void directional_pass(const Geometry& geometry, const Body& body, const ElasticParams& p,
                      const ElasticModes& modes, const ElasticInputs& in, const ElasticState& y,
                      int n, const ElasticState* dy, const ElasticCommandVec* du,
                      ElasticState* out) {
  using Der = Eigen::Matrix<double, W, 1>;
  using AdW = Eigen::AutoDiffScalar<Der>;
  for (int k0 = 0; k0 < n; k0 += W) {
    const int m = std::min(W, n - k0);
    VY<AdW> ya;
    VC<AdW> ca;
    for (int r = 0; r < kElasticStates; ++r) {
      Der d = Der::Zero();
      for (int k = 0; k < m; ++k) d(k) = dy[k0 + k](r);
      ya(r) = AdW(y(r), d);
    }
    for (int r = 0; r < kElasticCommands; ++r) {
      Der d = Der::Zero();
      for (int k = 0; k < m; ++k) d(k) = du[k0 + k](r);
      ca(r) = AdW(in.command(r), d);
    }
    const VY<AdW> f = rhs_t<AdW>(geometry, body, p, modes, in, ya, ca);
    for (int k = 0; k < m; ++k)
      for (int r = 0; r < kElasticStates; ++r) out[k0 + k](r) = f(r).derivatives()(k);
  }
}
}  // namespace

void elastic_directional(const Geometry& geometry, const Body& body, const ElasticParams& p,
                         const ElasticModes& modes, const ElasticInputs& in,
                         const ElasticState& y, int n, const ElasticState* dy,
                         const ElasticCommandVec* du, ElasticState* out) {
  if (n <= 4)
    directional_pass<4>(geometry, body, p, modes, in, y, n, dy, du, out);
  else
    directional_pass<8>(geometry, body, p, modes, in, y, n, dy, du, out);
}

double elastic_energy(const Geometry& geometry, const Body& body, const ElasticParams& p,
                      const ElasticState& y) {
  const Vec3 v = y.segment<3>(ix::velocity);
  const Vec3 w = y.segment<3>(ix::omega);
  const Mat3 jw = world_inertia(body, rotation_matrix(y.segment<3>(ix::attitude)));
  double e = 0.5 * body.mass * v.squaredNorm() + 0.5 * w.dot(jw * w);
  e -= body.mass * kGravity.dot(y.segment<3>(ix::position));
  const auto wires = wire_kinematics(geometry, p, y);
  for (int i = 0; i < 3; ++i) {
    const double st = wires[i].stretch;
    if (st > 0.0) e += 0.5 * p.ea(i) / y(ix::length + i) * st * st;
  }
  return e;
}

std::array<WireWitness, 3> wire_witnesses(const Geometry& geometry, const ElasticParams& p,
                                          const ElasticState& y) {
  return wire_witnesses(wire_kinematics(geometry, p, y), p, y);
}

std::array<WireWitness, 3> wire_witnesses(const std::array<WireKinematics, 3>& wires,
                                          const ElasticParams& p, const ElasticState& y) {
  std::array<WireWitness, 3> out;
  for (int i = 0; i < 3; ++i) {
    out[i].stretch = wires[i].stretch;
    out[i].force = wires[i].force * y(ix::length + i) / p.ea(i);
  }
  return out;
}

double trolley_servo_acceleration(const ElasticParams& p, const ElasticInputs& in,
                                  const ElasticState& y, int i) {
  const double ff = p.trolley_feedforward ? in.trolley_rate_ff(i) : 0.0;
  return servo_acceleration(p.omega_t, p.zeta, in.command(i), y(ix::trolley + i), ff,
                            y(ix::trolley_rate + i));
}

TrolleyWitness trolley_witness(TrolleyMode mode, const Rail& rail, const ElasticParams& p,
                               double lambda, double lambda_dot, double servo_accel) {
  TrolleyWitness g;
  g.fill(1.0);
  const bool vlim = has_limit(p.trolley_speed_limit);
  const bool alim = has_limit(p.trolley_accel_limit);
  const double vmax = p.trolley_speed_limit, amax = p.trolley_accel_limit;
  switch (mode) {
    case TrolleyMode::free:
      g[0] = lambda - rail.travel_min;
      g[1] = rail.travel_max - lambda;
      if (vlim) g[2] = vmax + lambda_dot, g[3] = vmax - lambda_dot;
      if (alim) g[4] = amax + servo_accel, g[5] = amax - servo_accel;
      break;
    case TrolleyMode::stop_min:  // held while the servo pushes into the stop (a < 0)
      g[6] = -servo_accel;
      break;
    case TrolleyMode::stop_max:
      g[6] = servo_accel;
      break;
    case TrolleyMode::speed_min:  // held while the servo asks for more speed (a < 0)
      g[0] = lambda - rail.travel_min;
      g[6] = -servo_accel;
      break;
    case TrolleyMode::speed_max:
      g[1] = rail.travel_max - lambda;
      g[6] = servo_accel;
      break;
    case TrolleyMode::accel_min:  // held while the servo asks for more than -a_max
      g[0] = lambda - rail.travel_min;
      g[1] = rail.travel_max - lambda;
      if (vlim) g[2] = vmax + lambda_dot, g[3] = vmax - lambda_dot;
      g[6] = -amax - servo_accel;
      break;
    case TrolleyMode::accel_max:
      g[0] = lambda - rail.travel_min;
      g[1] = rail.travel_max - lambda;
      if (vlim) g[2] = vmax + lambda_dot, g[3] = vmax - lambda_dot;
      g[6] = servo_accel - amax;
      break;
  }
  return g;
}

TrolleyDecision decide_trolley_mode(const Rail& rail, const ElasticParams& p, double lambda,
                                    double lambda_dot, double command, double rate_ff, double tol) {
  const double ff = p.trolley_feedforward ? rate_ff : 0.0;
  auto accel = [&](double lam, double lam_d) {
    return servo_acceleration(p.omega_t, p.zeta, command, lam, ff, lam_d);
  };
  TrolleyDecision d{TrolleyMode::free, lambda, lambda_dot};
  // Rail ends: a plastic arrival (the drive stops at its end), then the complementarity: stay
  // while the servo pushes into the stop, else leave.
  if (lambda <= rail.travel_min + tol && lambda_dot <= 0.0) {
    d.lambda = rail.travel_min;
    d.lambda_dot = 0.0;
    if (accel(d.lambda, 0.0) < 0.0) d.mode = TrolleyMode::stop_min;
    return d;
  }
  if (lambda >= rail.travel_max - tol && lambda_dot >= 0.0) {
    d.lambda = rail.travel_max;
    d.lambda_dot = 0.0;
    if (accel(d.lambda, 0.0) > 0.0) d.mode = TrolleyMode::stop_max;
    return d;
  }
  const double vmax = p.trolley_speed_limit, amax = p.trolley_accel_limit;
  const double vtol = tol * p.omega_t;
  if (has_limit(vmax)) {
    if (lambda_dot >= vmax - vtol && accel(lambda, vmax) > 0.0) {
      d.lambda_dot = vmax;
      d.mode = TrolleyMode::speed_max;
      return d;
    }
    if (lambda_dot <= -vmax + vtol && accel(lambda, -vmax) < 0.0) {
      d.lambda_dot = -vmax;
      d.mode = TrolleyMode::speed_min;
      return d;
    }
  }
  if (has_limit(amax)) {
    const double a = accel(lambda, lambda_dot);
    if (a > amax) d.mode = TrolleyMode::accel_max;
    if (a < -amax) d.mode = TrolleyMode::accel_min;
  }
  return d;
}

// ---------------------------------------------------------------------------------------------
// Trolley feedforward
// ---------------------------------------------------------------------------------------------

Vec3 TrolleyFeedforward::evaluate(const Geometry& geometry, const ReferenceSpec& reference,
                                  ParameterLayout layout, const ParamVec& p0, double t) {
  const ReferencePoint ref = reference_at(reference, t);
  const Vec3 th = ref.q.tail<3>();
  const Vec3 th_d = ref.q_dot.tail<3>();
  const Mat3 rot = rotation_matrix(th);
  const Mat3 e = euler_rate_matrix(th);
  Vec6 nu, nu_dot;
  nu << ref.q_dot.head<3>(), e * th_d;
  nu_dot << ref.q_ddot.head<3>(),
      euler_rate_matrix_derivative(th, th_d) * th_d + e * ref.q_ddot.tail<3>();
  // On the reference s = 0, so nu_r = nu_d, nu_r_dot = nu_d_dot and w = Y p0 (MODEL.md §6).
  const Vec6 wrench = regressor(layout, rot, nu.tail<3>(), nu, nu_dot) * p0;
  const WireFrame frame = wire_frame(geometry, ref.q.head<3>(), rot);
  const Mat9 b = distribution_matrix(frame);
  const Vec9 u = wire_tension_vectors(b, wrench);
  if (!u.allFinite())
    throw std::domain_error("trolley feedforward: B is singular at t = " + std::to_string(t) +
                            " s");
  const auto wires = solve_wires(geometry, frame, u);
  Vec3 out;
  for (int i = 0; i < 3; ++i) {
    if (wires[i].degeneracy != WireDegeneracy::none)
      throw std::domain_error("trolley feedforward: wire " + std::to_string(i + 1) +
                              (wires[i].degeneracy == WireDegeneracy::zero_tension
                                   ? " has zero tension"
                                   : " runs along its rail") +
                              " on the reference at t = " + std::to_string(t) + " s");
    out(i) = wires[i].trolley;
  }
  return out;
}

namespace {
// Bit for bit (a -0.0 is not a +0.0), so that a shared table is the one these inputs make.
bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }
template <class A, class B>
bool same_bits(const A& a, const B& b) {
  return a.size() == b.size() &&
         std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<std::size_t>(a.size())) == 0;
}
// What TrolleyFeedforward::evaluate reads of the geometry: the rails' origins and directions and
// the attachments (not the travel).
bool same_geometry(const Geometry& a, const Geometry& b) {
  for (int i = 0; i < 3; ++i)
    if (!same_bits(a.rails[i].origin, b.rails[i].origin) ||
        !same_bits(a.rails[i].direction, b.rails[i].direction) ||
        !same_bits(a.attachments[i], b.attachments[i]))
      return false;
  return true;
}
}  // namespace

TrolleyFeedforward::TrolleyFeedforward(const Geometry& geometry, const ReferenceSpec& reference,
                                       ParameterLayout layout, const ParamVec& p0, int nodes)
    : tf_(reference.duration), n_(std::max(nodes, 4)) {
  h_ = tf_ / n_;
  // The tables of the last runs, shared: a sweep's runs mostly have one reference, one
  // geometry and one p0 (801 in-plane solves each, about 5 % of a rig run). Every input that
  // evaluate() reads, compared bit for bit, so a hit is the table this run would have made.
  struct Key {
    Geometry geometry;
    ReferenceSpec reference;
    ParameterLayout layout;
    ParamVec p0;
    int n;
  };
  auto same = [](const Key& x, const Key& y) {
    return x.n == y.n && x.layout == y.layout &&
           same_bits(x.reference.duration, y.reference.duration) &&
           same_bits(x.reference.start, y.reference.start) &&
           same_bits(x.reference.goal, y.reference.goal) && same_bits(x.p0, y.p0) &&
           same_geometry(x.geometry, y.geometry);
  };
  static detail::SharedCache<Key, Table, 16> cache;  // 16 x 38 kB at 800 nodes
  table_ = cache.get(Key{geometry, reference, layout, p0, n_}, same,
                     [&] { return make_table(geometry, reference, layout, p0, n_); });
}

std::shared_ptr<const TrolleyFeedforward::Table> TrolleyFeedforward::make_table(
    const Geometry& geometry, const ReferenceSpec& reference, ParameterLayout layout,
    const ParamVec& p0, int n) {
  const double tf = reference.duration, h = tf / n;
  auto table = std::make_shared<Table>();
  std::vector<Vec3>& f = table->value;
  std::vector<Vec3>& slope = table->slope;
  f.resize(n + 1);
  slope.resize(n + 1);
  for (int k = 0; k <= n; ++k) f[k] = evaluate(geometry, reference, layout, p0, k == n ? tf : k * h);
  const double c = 1.0 / (12.0 * h);
  for (int k = 0; k <= n; ++k) {
    if (k >= 2 && k <= n - 2)
      slope[k] = c * (-f[k + 2] + 8.0 * f[k + 1] - 8.0 * f[k - 1] + f[k - 2]);
    else if (k == 0)
      slope[k] = c * (-25.0 * f[0] + 48.0 * f[1] - 36.0 * f[2] + 16.0 * f[3] - 3.0 * f[4]);
    else if (k == 1)
      slope[k] = c * (-3.0 * f[0] - 10.0 * f[1] + 18.0 * f[2] - 6.0 * f[3] + f[4]);
    else if (k == n - 1)
      slope[k] = c * (3.0 * f[n] + 10.0 * f[n - 1] - 18.0 * f[n - 2] + 6.0 * f[n - 3] - f[n - 4]);
    else
      slope[k] = c * (25.0 * f[n] - 48.0 * f[n - 1] + 36.0 * f[n - 2] - 16.0 * f[n - 3] +
                      3.0 * f[n - 4]);
  }
  return table;
}

Vec3 TrolleyFeedforward::value(double t) const {
  if (n_ == 0) return Vec3::Zero();
  const std::vector<Vec3>&f = table_->value, &slope = table_->slope;
  if (t <= 0.0) return f[0];
  if (t >= tf_) return f[n_];
  const int k = std::min(static_cast<int>(t / h_), n_ - 1);
  const double u = t / h_ - k;
  const double u2 = u * u, u3 = u2 * u;
  return (2 * u3 - 3 * u2 + 1) * f[k] + (u3 - 2 * u2 + u) * h_ * slope[k] +
         (-2 * u3 + 3 * u2) * f[k + 1] + (u3 - u2) * h_ * slope[k + 1];
}

Vec3 TrolleyFeedforward::rate(double t) const {
  if (n_ == 0 || t < 0.0 || t >= tf_) return Vec3::Zero();
  const std::vector<Vec3>&f = table_->value, &slope = table_->slope;
  const int k = std::min(static_cast<int>(t / h_), n_ - 1);
  const double u = t / h_ - k;
  const double u2 = u * u;
  return (6 * u2 - 6 * u) / h_ * f[k] + (3 * u2 - 4 * u + 1) * slope[k] +
         (-6 * u2 + 6 * u) / h_ * f[k + 1] + (3 * u2 - 2 * u) * slope[k + 1];
}

Geometry rig_geometry() {
  Geometry g;
  g.rails[0] = {Vec3(0.3739, 2.8330, -1.5), Vec3(0.919734174, 0.392541781, 0.0), -1.0, 5.0};
  g.rails[1] = {Vec3(1.6178, 0.6275, -1.5), Vec3(0.377632300, 0.925955639, 0.0), -2.0, 9.0};
  g.rails[2] = {Vec3(-0.4293, 0.1169, -1.5), Vec3(0.738301229, 0.674471123, 0.0), -2.0, 10.0};
  g.attachments = {Vec3(0.4477, 0.1891, -0.3), Vec3(-0.3876, 0.2932, -0.3),
                   Vec3(-0.0601, -0.4823, -0.3)};
  return g;
}

double free_fall_taut_time(const Vec3& d0, double unstretched_length, double g) {
  const double disc = d0.z() * d0.z() - d0.squaredNorm() + unstretched_length * unstretched_length;
  const double u = d0.z() + std::sqrt(disc);
  return std::sqrt(2.0 * u / g);
}

}  // namespace wiresim
