// SPDX-License-Identifier: Apache-2.0
// The region M between the cutting planes (§3) and the end caps C_s, C_e (§4.3).
#pragma once

#include "engine/core/grid_types.h"
#include "engine/cutting/cutting_plane.h"

namespace engine {

struct RegionResult {
    MaskGrid::Ptr region;    ///< M
    bool reachedWorkBox = false;  ///< the propagation touched the working box (see warnings)
};

/// @brief M: boundary points between π_s and π_e, by the propagation of §3 from N+(π_s) over
/// B with the barrier on both sides, y := (U(x) ∩ B) \ (N−(π_s) ∪ N+(π_e) ∪ M) (slip 4). U is
/// the 26-neighbourhood here: B is a digital surface, connected through edges and corners, not
/// faces (6-neighbours would strand every oblique stretch of it).
RegionResult extractRegion(const MaskGrid& boundary, const PlaneNeighbourhood& start,
                           const PlaneNeighbourhood& end, const Pick& pickStart, const Pick& pickEnd,
                           const CuttingParams& params);

/// @brief An end cap: all grid points 6-connected to the seeds within the axis-aligned box of
/// the seeds and the δ-thick slab on the seeds' side of the plane (§4.3, slip 5). For C_s the
/// seeds are N−(π_s) and the slab −δ < dis < 0; for C_e, N+(π_e) and 0 < dis < δ... the slab
/// side is given by `back`.
MaskGrid::Ptr endCap(const openvdb::GridBase& like, const std::vector<Coord>& seeds, const Plane& plane,
                     double deltaVoxels, bool back, const std::string& name);

}  // namespace engine
