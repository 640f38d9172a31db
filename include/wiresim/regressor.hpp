// Linear parameterisation Y(theta, omega, nu_r, nu_r_dot) p = M nu_r_dot + C nu_r + G
// (MODEL.md §6, paper eqs. 11, 13, 31), for the two parameter layouts.
#pragma once

#include <array>
#include <string_view>

#include "wiresim/dynamics.hpp"
#include "wiresim/types.hpp"

namespace wiresim {

enum class ParameterLayout {
  paper18,    ///< [m, f_dx, m, f_dy, m, f_dz, tau_dx, tau_dy, tau_dz, J0_11 .. J0_33] (eq. 31)
  minimal13,  ///< [m, J0xx, J0yy, J0zz, J0xy, J0xz, J0yz, f_dx, f_dy, f_dz, tau_dx, tau_dy, tau_dz]
};

/// Named groups of parameter entries, the unit in which studies set rates, bounds and splits.
enum class ParameterGroup { mass, force, torque, inertia };

inline constexpr std::array<ParameterGroup, 4> kParameterGroups{
    ParameterGroup::mass, ParameterGroup::force, ParameterGroup::torque, ParameterGroup::inertia};

std::string_view to_string(ParameterLayout layout);
std::string_view to_string(ParameterGroup group);

int parameter_count(ParameterLayout layout);

/// Group of entry j of the layout.
ParameterGroup parameter_group(ParameterLayout layout, int j);

/// Human-readable name of entry j ("m_x", "f_dz", "J0_12", ...).
std::string_view parameter_name(ParameterLayout layout, int j);

/// The parameter vector p of a body under a constant load, in the layout's order.
ParamVec parameter_vector(ParameterLayout layout, const Body& body, const Wrench& load);

/// Y with Y p = M nu_r_dot + C(theta, omega) nu_r + G.
/// Attitude rows: J w_r_dot + omega x (J w_r) = R (J0 a + b x (J0 c)), a = R^T w_r_dot,
/// b = R^T omega, c = R^T w_r, which is linear in the entries of J0.
Regressor regressor(ParameterLayout layout, const Mat3& rotation, const Vec3& omega,
                    const Vec6& nu_r, const Vec6& nu_r_dot);

}  // namespace wiresim
