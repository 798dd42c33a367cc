// SPDX-License-Identifier: Apache-2.0
// Small mask operations that several stages share.
#pragma once

#include "engine/core/grid_types.h"

#include <cstdint>

namespace engine {

/// Voxels of `mask` with at least one 6-neighbour outside it (the boundary points B of §2
/// when `mask` is χ). Returns a mask with the same transform and metadata, named `name`.
MaskGrid::Ptr innerBoundary(const MaskGrid& mask, const std::string& name);

/// A new empty mask with the transform and volume box of `like`.
MaskGrid::Ptr emptyMaskLike(const openvdb::GridBase& like, const std::string& name);

/// Number of active voxels (tiles counted voxel by voxel).
std::uint64_t countVoxels(const MaskGrid& mask);

}  // namespace engine
