// SPDX-License-Identifier: Apache-2.0
// The ray tests of the leak check (front_leaks.cpp): is a point enclosed by bone and caps?
#pragma once

#include "engine/core/dense_mask.h"

#include <vector>

namespace engine::detail {

/// Below this share of open directions a point is enclosed.
inline constexpr double kEscapeFraction = 0.2;

/// Directions of the outward hemisphere around the unit vector `axis`: the axis and rings of
/// 6, 9 and 12 at 30°, 55° and 80° (28 in all).
std::vector<Vec3d> hemisphere(const Vec3d& axis);

/// The 26 neighbour directions, unit length.
const std::vector<Vec3d>& unitNeighbours26();

/// Whether the ray from p along d (sampled at first, first + 1, … ≤ reach, rounded to voxels)
/// leaves `box` or reaches `reach` without meeting `solid`.
bool rayIsOpen(const DenseMask& solid, const CoordBBox& box, const Vec3d& p, const Vec3d& d, double first, double reach);

/// Whether p is enclosed: fewer than kEscapeFraction of the rays from p along `dirs` are open
/// (rayIsOpen). Stops casting as soon as the remaining rays cannot change the answer.
bool enclosedByRays(const DenseMask& solid, const CoordBBox& box, const Vec3d& p, const std::vector<Vec3d>& dirs,
                    double first, double reach);

}  // namespace engine::detail
