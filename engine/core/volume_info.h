// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/core/grid_types.h"

#include <string>

namespace engine {

/// Metadata key of the CT volume's index bounding box (the voxels the scanner sampled).
/// Grids derived from the CT copy it: everything outside counts as air.
inline constexpr const char* kVolumeMinKey = "volume_index_min";
inline constexpr const char* kVolumeMaxKey = "volume_index_max";

/// @brief The index box of the sampled volume stored on `grid`.
/// @throw InvalidInput if the grid carries no volume box.
CoordBBox volumeIndexBox(const openvdb::GridBase& grid);
bool hasVolumeIndexBox(const openvdb::GridBase& grid);
void setVolumeIndexBox(openvdb::GridBase& grid, const CoordBBox& box);

/// @brief Give `to` the transform and volume box of `from`, and the name `name`.
void copyVolumeInfo(const openvdb::GridBase& from, openvdb::GridBase& to, const std::string& name);

/// @brief Δg in mm.
/// @throw InvalidInput (naming `stage`) if the transform is not linear with cubic voxels.
double uniformVoxelSize(const openvdb::GridBase& grid, const char* stage);

/// @brief True if index → world flips handedness (then mesh windings must be reversed).
bool isLeftHanded(const openvdb::math::Transform& transform);

/// @brief The linear part of index → world (columns: world direction of each index axis, scaled).
openvdb::Mat3d indexToWorldLinear(const openvdb::math::Transform& transform);

}  // namespace engine
