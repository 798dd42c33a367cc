// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/core/grid_types.h"

namespace engine {

/// π(q, v): a plane through q with unit normal v, in index space (voxels).
struct Plane {
    Vec3d point{0.0};
    Vec3d normal{0.0, 0.0, 1.0};
    /// dis(x, π) in voxels: > 0 on the front side (where the normal points).
    double signedDistance(const Vec3d& x) const { return (x - point).dot(normal); }
    double signedDistance(const Coord& x) const { return signedDistance(x.asVec3d()); }
};

}  // namespace engine
