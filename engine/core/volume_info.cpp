// SPDX-License-Identifier: Apache-2.0
#include "engine/core/volume_info.h"

#include "engine/core/errors.h"

#include <cmath>
#include <sstream>

namespace engine {

bool hasVolumeIndexBox(const openvdb::GridBase& grid) {
    return grid[kVolumeMinKey] && grid[kVolumeMaxKey];
}

CoordBBox volumeIndexBox(const openvdb::GridBase& grid) {
    if (!grid[kVolumeMinKey] || !grid[kVolumeMaxKey])
        throw InvalidInput("grid '" + grid.getName() + "' has no volume box metadata (" +
                           kVolumeMinKey + ")");
    // A file may hold these keys with another type (a damaged or foreign .vdb; found by
    // fuzz_vdb: OpenVDB's metaValue throws a TypeError, which is no documented outcome).
    const auto lo = grid.getMetadata<openvdb::Vec3IMetadata>(kVolumeMinKey);
    const auto hi = grid.getMetadata<openvdb::Vec3IMetadata>(kVolumeMaxKey);
    if (!lo || !hi)
        throw InvalidInput("grid '" + grid.getName() + "': metadata " + kVolumeMinKey + " / " + kVolumeMaxKey +
                           " must be vec3i (got " + grid[kVolumeMinKey]->typeName() + ", " +
                           grid[kVolumeMaxKey]->typeName() + ")");
    const CoordBBox box(Coord(lo->value()), Coord(hi->value()));
    if (box.empty())
        throw InvalidInput("grid '" + grid.getName() + "': its volume box metadata is empty (min > max)");
    return box;
}

void setVolumeIndexBox(openvdb::GridBase& grid, const CoordBBox& box) {
    grid.insertMeta(kVolumeMinKey, openvdb::Vec3IMetadata(box.min().asVec3i()));
    grid.insertMeta(kVolumeMaxKey, openvdb::Vec3IMetadata(box.max().asVec3i()));
}

void copyVolumeInfo(const openvdb::GridBase& from, openvdb::GridBase& to, const std::string& name) {
    to.setTransform(from.transform().copy());
    if (from[kVolumeMinKey] && from[kVolumeMaxKey]) setVolumeIndexBox(to, volumeIndexBox(from));
    to.setName(name);
}

openvdb::Mat3d indexToWorldLinear(const openvdb::math::Transform& transform) {
    const Vec3d o = transform.indexToWorld(Vec3d(0.0));
    openvdb::Mat3d m;
    for (int a = 0; a < 3; ++a) {
        Vec3d e(0.0);
        e[a] = 1.0;
        const Vec3d c = transform.indexToWorld(e) - o;
        for (int r = 0; r < 3; ++r) m(r, a) = c[r];
    }
    return m;
}

double uniformVoxelSize(const openvdb::GridBase& grid, const char* stage) {
    const auto& xf = grid.transform();
    if (!xf.isLinear())
        throw InvalidInput(std::string(stage) + ": grid '" + grid.getName() +
                           "' has a non-linear transform");
    const Vec3d vs = xf.voxelSize();
    const double h = vs[0];
    if (!(h > 0.0) || std::abs(vs[1] - h) > 1e-6 * h || std::abs(vs[2] - h) > 1e-6 * h) {
        std::ostringstream msg;
        msg << stage << ": voxel size must be uniform, got (" << vs[0] << ", " << vs[1] << ", "
            << vs[2] << ") mm";
        throw InvalidInput(msg.str());
    }
    return h;
}

bool isLeftHanded(const openvdb::math::Transform& transform) {
    return indexToWorldLinear(transform).det() < 0.0;
}

}  // namespace engine
