// SPDX-License-Identifier: Apache-2.0
#include "engine/core/mask_ops.h"

#include "engine/core/volume_info.h"

#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/Prune.h>

namespace engine {

MaskGrid::Ptr innerBoundary(const MaskGrid& mask, const std::string& name) {
    auto interior = mask.deepCopy();
    openvdb::tools::erodeActiveValues(interior->tree(), 1, openvdb::tools::NN_FACE,
                                      openvdb::tools::IGNORE_TILES);
    auto boundary = mask.deepCopy();
    copyVolumeInfo(mask, *boundary, name);
    boundary->tree().topologyDifference(interior->tree());
    boundary->tree().voxelizeActiveTiles();
    openvdb::tools::pruneInactive(boundary->tree());
    return boundary;
}

MaskGrid::Ptr emptyMaskLike(const openvdb::GridBase& like, const std::string& name) {
    auto m = MaskGrid::create(false);
    copyVolumeInfo(like, *m, name);
    return m;
}

std::uint64_t countVoxels(const MaskGrid& mask) { return mask.activeVoxelCount(); }

}  // namespace engine
