// SPDX-License-Identifier: Apache-2.0
// Masks as a 3D Slicer segmentation (.seg.nrrd), written with teem's nrrd library.
#pragma once

#include "engine/core/grid_types.h"

#include <string>
#include <vector>

namespace engine {

/// One segment: a mask on the CT's grid, with the name and colour (RGB 0–1) Slicer shows.
struct Segment {
    std::string id;    ///< e.g. "chi"
    std::string name;  ///< e.g. "bone χ (threshold)"
    Vec3f colour{0.5f, 0.5f, 0.5f};
    const MaskGrid* mask = nullptr;
};

/// @brief Write `segments` as 3D Slicer's segmentation NRRD over the index box `box` of a grid
/// with transform `xform` (index → LPS mm): one layer per segment (segments may overlap, as the
/// stages nest), an unsigned char array of layers × box (`kinds: list domain domain domain`),
/// 1 where the segment's mask is on; `space: left-posterior-superior`, the origin at the box's
/// first voxel centre, the directions the grid's; per segment `SegmentN_ID`, `_Name`, `_Color`,
/// `_Layer` N, `_LabelValue` 1, `_Extent` the whole box; gzip. Slicer and ITK-SNAP open it over
/// the CT in place.
/// @throw InvalidInput for an empty box or no segments, IoError if the file cannot be written.
void writeSlicerSegmentation(const std::string& path, const openvdb::math::Transform& xform, const CoordBBox& box,
                             const std::vector<Segment>& segments, bool overwrite = false);

}  // namespace engine
