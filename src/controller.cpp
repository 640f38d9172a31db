#include "wiresim/controller.hpp"

#include <cmath>

#include "wiresim/rotation.hpp"

namespace wiresim {

namespace {

double group_value(const GroupValues& g, ParameterGroup group, int axis) {
  switch (group) {
    case ParameterGroup::mass:
      return g.mass;
    case ParameterGroup::force:
      return g.force(axis);
    case ParameterGroup::torque:
      return g.torque(axis);
    case ParameterGroup::inertia:
      return g.inertia;
  }
  return 0.0;
}

// Axis (0-2) of a force/torque entry of the layout; 0 for others.
int entry_axis(ParameterLayout layout, int j) {
  if (layout == ParameterLayout::paper18) {
    if (j < 6) return j / 2;
    if (j < 9) return j - 6;
    return 0;
  }
  if (j >= 7 && j < 10) return j - 7;
  if (j >= 10) return j - 10;
  return 0;
}

}  // namespace

ControlLaw make_control_law(const Scenario& s, const Load& load) {
  const ControllerSpec& c = s.controller;
  ControlLaw law;
  law.kind = c.kind;
  law.layout = c.layout;
  law.n_params = parameter_count(c.layout);
  law.lambda = c.lambda;
  law.kd = c.kd;
  law.eta = c.eta;
  law.phi = c.boundary_layer;
  law.smoothing = c.gain_smoothing;
  const int n = law.n_params;
  law.nominal = ParamVec::Zero(n);
  law.bound = ParamVec::Zero(n);
  law.rate = ParamVec::Zero(n);
  law.lower = ParamVec::Constant(n, -1e300);
  law.upper = ParamVec::Constant(n, 1e300);

  // Initial estimates: mass, force, torque directly; J0 as a fraction of the true J0.
  Body estimate_body = s.body;
  estimate_body.mass = c.initial_estimate.mass;
  estimate_body.inertia = c.initial_estimate.inertia * s.body.inertia;
  law.initial = parameter_vector(c.layout, estimate_body,
                                 Wrench{c.initial_estimate.force, c.initial_estimate.torque});

  // Nominals and bounds of robust entries.
  GroupValues nominal = c.nominal, bound = c.bound;
  if (c.bounds_source == RobustBoundsSource::envelope) {
    const Load::Envelope env = load.envelope();
    nominal.force = env.centre.force;
    nominal.torque = env.centre.torque;
    bound.force = env.half_width.force;
    bound.torque = env.half_width.torque;
  }
  const double j0_scale = s.body.inertia.cwiseAbs().maxCoeff();
  for (int j = 0; j < n; ++j) {
    const ParameterGroup g = parameter_group(c.layout, j);
    const int axis = entry_axis(c.layout, j);
    law.rate(j) = group_value(c.adaptation_rate, g, axis);
    const bool robust = c.kind == ControllerKind::robust && c.robust_groups[static_cast<int>(g)];
    if (robust) {
      law.robust[law.n_robust++] = j;
      law.nominal(j) = group_value(nominal, g, axis);
      law.bound(j) = group_value(bound, g, axis);
    } else {
      law.adapted[law.n_adapted++] = j;
    }
    if (g == ParameterGroup::mass) {
      law.lower(j) = c.projection_mass_min;
      law.upper(j) = c.projection_mass_max;
    } else if (g == ParameterGroup::inertia) {
      law.lower(j) = -c.projection_inertia_max;
      law.upper(j) = c.projection_inertia_max;
    }
  }
  // Diagonal inertia entries must stay positive under projection.
  for (int j = 0; j < n; ++j) {
    if (parameter_group(c.layout, j) != ParameterGroup::inertia) continue;
    const std::string_view name = parameter_name(c.layout, j);
    const bool diagonal = name == "J0_11" || name == "J0_22" || name == "J0_33" ||
                          name == "J0_xx" || name == "J0_yy" || name == "J0_zz";
    if (diagonal) law.lower(j) = 1e-6 * j0_scale;
  }
  return law;
}

TrackingState tracking_state(const ReferenceSpec& reference, const Vec6& lambda, double t,
                             const Vec6& q, const Vec6& nu) {
  TrackingState ts;
  ts.ref = reference_at(reference, t);
  ts.e = q - ts.ref.q;
  const Vec3 theta = q.tail<3>();
  const Vec3 omega = nu.tail<3>();
  ts.trig = EulerTrig(theta);
  const Vec3 theta_dot = euler_rates(ts.trig, omega);
  const Mat3 e_mat = euler_rate_matrix(ts.trig);
  const Vec3 lx = lambda.head<3>(), lt = lambda.tail<3>();
  const Vec3 th_r_dot = ts.ref.q_dot.tail<3>() - lt.cwiseProduct(ts.e.tail<3>());
  ts.nu_r.head<3>() = ts.ref.q_dot.head<3>() - lx.cwiseProduct(ts.e.head<3>());
  ts.nu_r.tail<3>() = e_mat * th_r_dot;
  ts.nu_r_dot.head<3>() =
      ts.ref.q_ddot.head<3>() - lx.cwiseProduct(nu.head<3>() - ts.ref.q_dot.head<3>());
  ts.nu_r_dot.tail<3>() =
      euler_rate_matrix_derivative(ts.trig, theta_dot) * th_r_dot +
      e_mat * (ts.ref.q_ddot.tail<3>() - lt.cwiseProduct(theta_dot - ts.ref.q_dot.tail<3>()));
  ts.s = nu - ts.nu_r;
  ts.rotation = rotation_matrix(ts.trig);
  return ts;
}

ParamVec used_parameters(const ControlLaw& law, const ParamVec& p_hat_e) {
  ParamVec p = law.nominal;
  for (int a = 0; a < law.n_adapted; ++a) p(law.adapted[a]) = p_hat_e(a);
  return p;
}

ControlOutput control_output(const ControlLaw& law, const TrackingState& ts, const Vec3& omega,
                             const ParamVec& p_hat_e) {
  const Regressor y = regressor(law.layout, ts.rotation, omega, ts.nu_r, ts.nu_r_dot);
  ControlOutput out;
  out.w0 = y * used_parameters(law, p_hat_e) - law.kd.cwiseProduct(ts.s);
  out.k.setZero();
  if (law.kind == ControllerKind::robust) {
    // k_i = eta_i + sum_r |Y_i,j_r| P_j_r, each k_i summed in the order of r; column by column,
    // so that the six rows go through the same operations together (vectorised lanes, the same
    // roundings per row).
    Vec6 k = law.eta;
    const double eps = law.smoothing;
    // Most of Y's entries are exactly 0 or -1 (the force, torque and mass columns' other rows,
    // the inertia columns' translational rows): |.|_eps of those is one of two numbers, the
    // same bits as smooth_abs computes for them, taken once instead of a sqrt per entry.
    const double at_zero = smooth_abs(0.0, eps), at_one = smooth_abs(1.0, eps);
    for (int r = 0; r < law.n_robust; ++r) {
      const int j = law.robust[r];
      const double b = law.bound(j);
      const Vec6 yj = y.col(j);
      for (int i = 0; i < 6; ++i) {
        const double v = yj(i);
        const double a =
            v == 0.0 ? at_zero : (std::abs(v) == 1.0 ? at_one : smooth_abs(v, eps));
        k(i) += a * b;
      }
    }
    out.k = k;
  }
  out.p_hat_dot.resize(law.n_adapted);
  for (int a = 0; a < law.n_adapted; ++a) {
    const int j = law.adapted[a];
    out.p_hat_dot(a) = -law.rate(j) * y.col(j).dot(ts.s);
  }
  return out;
}

}  // namespace wiresim
