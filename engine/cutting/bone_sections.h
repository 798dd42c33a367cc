// SPDX-License-Identifier: Apache-2.0
// The picked bone between the cutting planes, section by section: χ cut by planes ⊥ the bone
// axis, keeping the pieces that M (the picks' boundary points) reaches. One piece per section is
// one bone; two or more are bones that touch within the slab; a flat piece is not a shaft.
#pragma once

#include "engine/core/grid_types.h"
#include "engine/core/plane.h"
#include "engine/meshing/section_shape.h"

namespace engine {

/// @brief Sections of χ ⊥ the mean of the planes' normals (index space; normals along the bone,
/// start → end), every `stepVoxels` from the start of M to its end, leaving out sections that a
/// cutting plane crosses within 2 voxels of the bone. χ is sampled at half-voxel spacing; a 2-D
/// piece counts when it holds a voxel of M, covers at least 3 mm² and a tenth of the section's
/// largest piece. Positions and areas in the result are in LPS mm (through `xform`).
SectionShape examineBoneSections(const ChiGrid& chi, const MaskGrid& region, const Plane& start, const Plane& end,
                                 const openvdb::math::Transform& xform, double stepVoxels);

}  // namespace engine
