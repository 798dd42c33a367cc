// SPDX-License-Identifier: Apache-2.0
// The only code that knows the order of the stages.
#pragma once

#include "engine/io/ct_volume.h"
#include "engine/meshing/dual_contouring.h"
#include "engine/meshing/mesh_quality.h"
#include "engine/pipeline/stage_log.h"
#include "engine/volume/bone_mask.h"

#include <string>

namespace engine {

/// Load → χ → B: the volume stages every command starts with.
struct VolumeJob {
    std::string ctPath;
    CtLoadParams load;            ///< boneBandThreshold is set from `threshold`
    ThresholdParams threshold;
};

struct VolumeStages {
    CtHeader header;
    CtGrid::Ptr ct;
    ChiGrid::Ptr chi;
    MaskGrid::Ptr boundary;
};

/// @throw InvalidInput if no voxel reaches the threshold (naming the CT's maximum).
VolumeStages runVolumeStages(const VolumeJob& job, StageLog& log, Progress& progress);

/// Volume stages + the iso-surface T with its relation g.
struct MeshResult {
    VolumeStages volume;
    SurfaceMesh surface;
    MeshQuality quality;
};
MeshResult runMesh(const VolumeJob& job, StageLog& log, Progress& progress);

}  // namespace engine
