// SPDX-License-Identifier: Apache-2.0
// Stage grids as viewers draw them.
#pragma once

#include <openvdb/openvdb.h>

#include <cstddef>

namespace engine {

/// @brief Replace every boolean grid (a mask: χ, B, M, the caps, the fronts, the patches) of
/// `grids` by a narrow-band level set of its voxels (OpenVDB's topologyToLevelSet, ±3 voxels;
/// same name, transform and metadata, plus "ctfix_shown_as"), so that viewers that draw level
/// sets as surfaces (vdb_view) show the mask's shape instead of its leaf boxes. Masks with more
/// than `maxVoxels` active voxels stay as they are (a whole-body χ would take minutes).
/// Returns how many grids were replaced.
std::size_t masksAsLevelSets(openvdb::GridPtrVec& grids, std::size_t maxVoxels = 50'000'000);

}  // namespace engine
