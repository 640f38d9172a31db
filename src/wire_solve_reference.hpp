// The present path of the wire distribution's solve (geometry.cpp), for the test that pins the
// written-out 9 x 9 LU of wire_tension_vectors to its bits (GeometryFastLu.HasEigensBits).
#pragma once

#include "wiresim/types.hpp"

namespace wiresim {

/// u = B^{-1} [w; 0] through Eigen::PartialPivLU<Mat9> (what wire_tension_vectors computed
/// before it wrote Eigen's steps out for 9 x 9; the same bits).
Vec9 wire_tension_vectors_eigen(const Mat9& b, const Vec6& wrench);

}  // namespace wiresim
