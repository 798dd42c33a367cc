// SPDX-License-Identifier: Apache-2.0
// The bone indicator χ, the boundary points B and their normals n (paper §2, §4.1).
#pragma once

#include "engine/core/grid_types.h"
#include "engine/core/progress.h"

namespace engine {

struct ThresholdParams {
    float boneThreshold = 226.0f;  ///< ρ0 [HU], §2 (a preset: print it when used)
};
/// @throw InvalidInput if ρ0 is not finite.
void validate(const ThresholdParams& params);

/// @brief χ = { p : ρ(p) ≥ ρ0 }, the bone indicator (§4.1), as a mask named "chi".
/// @throw InvalidInput if `ct` has non-cubic voxels or no volume box; Cancelled on a stop.
ChiGrid::Ptr threshold(const CtGrid& ct, const ThresholdParams& params,
                       Progress& progress = Progress::none());

/// @brief B: bone voxels with at least one 6-neighbour outside χ (outside the volume counts
/// as air), as a mask named "boundary" (§2).
MaskGrid::Ptr boundaryPoints(const ChiGrid& chi, Progress& progress = Progress::none());

struct NormalParams {
    /// σ of the Gaussian that smooths ρ before its gradient is taken [voxels].
    double smoothingVoxels = 1.0;
};

/// @brief n(p) = ∇ρ̃/|∇ρ̃| at every voxel of `where` (usually B), ρ̃ = ρ smoothed by a Gaussian.
/// The gradient points into the bone (towards higher ρ), as in §2. Where |∇ρ̃| vanishes the
/// normal is the zero vector (callers then fall back to another normal, see evolution).
/// Grid "normal", same transform as `ct`.
NormalGrid::Ptr boundaryNormals(const CtGrid& ct, const MaskGrid& where,
                                const NormalParams& params = {},
                                Progress& progress = Progress::none());

}  // namespace engine
