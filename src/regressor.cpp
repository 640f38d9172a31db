#include "wiresim/regressor.hpp"

#include <array>

#include "wiresim/enum_names.hpp"

namespace wiresim {

namespace {

constexpr std::array<std::string_view, 18> kPaper18Names{
    "m_x",   "f_dx",  "m_y",   "f_dy",  "m_z",   "f_dz",  "tau_dx", "tau_dy", "tau_dz",
    "J0_11", "J0_12", "J0_13", "J0_21", "J0_22", "J0_23", "J0_31",  "J0_32",  "J0_33"};
constexpr std::array<std::string_view, 13> kMinimal13Names{
    "m",    "J0_xx", "J0_yy", "J0_zz",  "J0_xy",  "J0_xz", "J0_yz",
    "f_dx", "f_dy",  "f_dz",  "tau_dx", "tau_dy", "tau_dz"};

// Columns of the attitude rows for J0_kl: d/dJ0_kl of R (J0 a + b x (J0 c)), that is
// R (e_k a_l + c_l (b x e_k)). The three b x e_k are formed once (the same numbers as formed
// per column: the same bits).
struct InertiaColumns {
  const Mat3& r;
  const Vec3 &a, &c;
  std::array<Vec3, 3> b_cross_e;
  InertiaColumns(const Mat3& rotation, const Vec3& a_, const Vec3& b, const Vec3& c_)
      : r(rotation), a(a_), c(c_) {
    for (int k = 0; k < 3; ++k) b_cross_e[k] = b.cross(Vec3::Unit(k));
  }
  Vec3 operator()(int k, int l) const {
    return r * (Vec3::Unit(k) * a(l) + c(l) * b_cross_e[k]);
  }
};

}  // namespace

std::string_view to_string(ParameterLayout layout) { return enum_name(layout); }

std::string_view to_string(ParameterGroup group) { return enum_name(group); }

int parameter_count(ParameterLayout layout) { return layout == ParameterLayout::paper18 ? 18 : 13; }

ParameterGroup parameter_group(ParameterLayout layout, int j) {
  if (layout == ParameterLayout::paper18) {
    if (j < 6) return j % 2 == 0 ? ParameterGroup::mass : ParameterGroup::force;
    return j < 9 ? ParameterGroup::torque : ParameterGroup::inertia;
  }
  if (j == 0) return ParameterGroup::mass;
  if (j < 7) return ParameterGroup::inertia;
  return j < 10 ? ParameterGroup::force : ParameterGroup::torque;
}

std::string_view parameter_name(ParameterLayout layout, int j) {
  return layout == ParameterLayout::paper18 ? kPaper18Names[j] : kMinimal13Names[j];
}

ParamVec parameter_vector(ParameterLayout layout, const Body& body, const Wrench& load) {
  ParamVec p(parameter_count(layout));
  const Mat3& j0 = body.inertia;
  const Vec3& f = load.force;
  const Vec3& tau = load.torque;
  if (layout == ParameterLayout::paper18) {
    p << body.mass, f.x(), body.mass, f.y(), body.mass, f.z(), tau.x(), tau.y(), tau.z(), j0(0, 0),
        j0(0, 1), j0(0, 2), j0(1, 0), j0(1, 1), j0(1, 2), j0(2, 0), j0(2, 1), j0(2, 2);
  } else {
    p << body.mass, j0(0, 0), j0(1, 1), j0(2, 2), j0(0, 1), j0(0, 2), j0(1, 2), f.x(), f.y(), f.z(),
        tau.x(), tau.y(), tau.z();
  }
  return p;
}

Regressor regressor(ParameterLayout layout, const Mat3& rotation, const Vec3& omega,
                    const Vec6& nu_r, const Vec6& nu_r_dot) {
  const int n = parameter_count(layout);
  Regressor y = Regressor::Zero(6, n);
  const Vec3 lin = nu_r_dot.head<3>() - kGravity;  // m (v_r_dot - g) - f_d
  const Vec3 a = rotation.transpose() * nu_r_dot.tail<3>();
  const Vec3 b = rotation.transpose() * omega;
  const Vec3 c = rotation.transpose() * nu_r.tail<3>();
  const InertiaColumns inertia_column(rotation, a, b, c);
  if (layout == ParameterLayout::paper18) {
    for (int i = 0; i < 3; ++i) {
      y(i, 2 * i) = lin(i);
      y(i, 2 * i + 1) = -1.0;
      y(3 + i, 6 + i) = -1.0;
    }
    for (int k = 0; k < 3; ++k)
      for (int l = 0; l < 3; ++l)
        y.block<3, 1>(3, 9 + 3 * k + l) = inertia_column(k, l);
  } else {
    y.block<3, 1>(0, 0) = lin;
    for (int i = 0; i < 3; ++i) {
      y(i, 7 + i) = -1.0;
      y(3 + i, 10 + i) = -1.0;
      y.block<3, 1>(3, 1 + i) = inertia_column(i, i);
    }
    constexpr std::array<std::array<int, 2>, 3> kOff{{{0, 1}, {0, 2}, {1, 2}}};
    for (int m = 0; m < 3; ++m) {
      const auto [k, l] = kOff[m];
      y.block<3, 1>(3, 4 + m) =
          inertia_column(k, l) + inertia_column(l, k);
    }
  }
  return y;
}

}  // namespace wiresim
