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

/// A copy of `grid` (transform, metadata, background) holding only its leaves that overlap
/// `box`, whole. For grids of leaves only (the engine's CT and masks have no active tiles).
template <typename GridT>
typename GridT::Ptr leavesOverlapping(const GridT& grid, const CoordBBox& box) {
    auto out = openvdb::gridPtrCast<GridT>(grid.copyGridWithNewTree());
    for (auto it = grid.tree().cbeginLeaf(); it; ++it)
        if (box.hasOverlap(it->getNodeBoundingBox()))
            out->tree().addLeaf(new typename GridT::TreeType::LeafNodeType(*it));
    return out;
}

/// The active voxels of `mask` inside `box`, as a copy (transform, metadata): what
/// `mask.deepCopy()` then `clip(box)` gives, without copying the whole mask first (only the
/// leaves that overlap the box are copied; a mask with active tiles takes the general way).
inline MaskGrid::Ptr clippedCopy(const MaskGrid& mask, const CoordBBox& box) {
    MaskGrid::Ptr out = mask.tree().activeTileCount() > 0 ? mask.deepCopy() : leavesOverlapping(mask, box);
    out->clip(box);
    return out;
}

}  // namespace engine
