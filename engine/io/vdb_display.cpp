// SPDX-License-Identifier: Apache-2.0
#include "engine/io/vdb_display.h"

#include <openvdb/tools/TopologyToLevelSet.h>

namespace engine {

std::size_t masksAsLevelSets(openvdb::GridPtrVec& grids, std::size_t maxVoxels) {
    std::size_t replaced = 0;
    for (auto& g : grids) {
        auto mask = openvdb::gridPtrCast<openvdb::BoolGrid>(g);
        if (!mask || mask->activeVoxelCount() == 0 || mask->activeVoxelCount() > maxVoxels) continue;
        openvdb::FloatGrid::Ptr ls = openvdb::tools::topologyToLevelSet(*mask, /*halfWidth=*/3);
        for (auto it = mask->beginMeta(); it != mask->endMeta(); ++it)
            if (it->first != openvdb::GridBase::META_GRID_CLASS) ls->insertMeta(it->first, *it->second);
        ls->setName(mask->getName());
        ls->setTransform(mask->transform().copy());
        ls->setGridClass(openvdb::GRID_LEVEL_SET);
        ls->insertMeta("ctfix_shown_as", openvdb::StringMetadata("level set of the mask's voxels (ctfix view)"));
        g = ls;
        ++replaced;
    }
    return replaced;
}

}  // namespace engine
