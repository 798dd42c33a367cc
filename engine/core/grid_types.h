// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <openvdb/openvdb.h>

namespace engine {

/// ρ: CT values in HU. Index space → LPS millimetres through the grid transform.
using CtGrid = openvdb::FloatGrid;
using CtTree = CtGrid::TreeType;

/// Binary masks (χ, B, M, C_s, C_e, Z, Ẑ, H …): a voxel belongs to the set iff it is active.
/// BoolGrid rather than MaskGrid so that python3-openvdb and vdb_view can read every stage.
using MaskGrid = openvdb::BoolGrid;
using MaskTree = MaskGrid::TreeType;
using ChiGrid = MaskGrid;

/// φ: the level-set function (< 0 inside), GRID_LEVEL_SET.
using PhiGrid = openvdb::FloatGrid;
/// τ: waiting time in steps, on the front.
using TauGrid = openvdb::Int32Grid;
/// n: unit normals.
using NormalGrid = openvdb::Vec3SGrid;
/// Integer tables on voxels (e.g. first triangle of a boundary voxel).
using IndexGrid = openvdb::Int32Grid;

using openvdb::Coord;
using openvdb::CoordBBox;
using Vec3d = openvdb::Vec3d;
using Vec3f = openvdb::Vec3f;

}  // namespace engine
