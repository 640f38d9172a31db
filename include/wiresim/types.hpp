// Fixed-size Eigen types used throughout the physics (MODEL.md: 3x3, 6x6, 9x9 work).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace wiresim {

using Vec3 = Eigen::Matrix<double, 3, 1>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Vec9 = Eigen::Matrix<double, 9, 1>;
using Mat3 = Eigen::Matrix<double, 3, 3>;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Mat9 = Eigen::Matrix<double, 9, 9>;

/// Largest parameter vector of any layout (paper18).
inline constexpr int kMaxParameters = 18;
/// Parameter vector with a fixed upper size: no heap allocation.
using ParamVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxParameters, 1>;
/// Regressor Y (6 x n_p) with a fixed upper size: no heap allocation.
using Regressor = Eigen::Matrix<double, 6, Eigen::Dynamic, 0, 6, kMaxParameters>;

/// Gravity in the world frame, z downward (MODEL.md §1).
inline const Vec3 kGravity{0.0, 0.0, 9.81};

}  // namespace wiresim
