// SPDX-License-Identifier: Apache-2.0
#include "engine/core/dense_mask.h"

#include "engine/core/mask_ops.h"

#include <algorithm>

namespace engine {

DenseMask::DenseMask(const CoordBBox& box) : mBox(box), mDim(box.dim()) {
    const std::size_t n = box.empty() ? 0 : std::size_t(box.volume());
    mBits.assign((n + 63) / 64, 0);
}

void DenseMask::clear() { std::fill(mBits.begin(), mBits.end(), 0); }

void DenseMask::load(const MaskGrid& mask) {
    for (auto leaf = mask.tree().cbeginLeaf(); leaf; ++leaf) {
        if (!mBox.hasOverlap(leaf->getNodeBoundingBox())) continue;
        for (auto it = leaf->cbeginValueOn(); it; ++it)
            if (mBox.isInside(it.getCoord())) set(it.getCoord());
    }
    // Active tiles (rare in masks built from voxels).
    for (auto it = mask.tree().cbeginValueOn(); it; ++it) {
        if (it.isVoxelValue()) continue;
        CoordBBox tile;
        it.getBoundingBox(tile);
        tile.intersect(mBox);
        if (tile.empty()) continue;
        for (int x = tile.min().x(); x <= tile.max().x(); ++x)
            for (int y = tile.min().y(); y <= tile.max().y(); ++y)
                for (int z = tile.min().z(); z <= tile.max().z(); ++z) set(Coord(x, y, z));
    }
}

MaskGrid::Ptr DenseMask::toGrid(const openvdb::GridBase& like, const std::string& name) const {
    auto grid = emptyMaskLike(like, name);
    auto acc = grid->getAccessor();
    if (mBox.empty()) return grid;
    for (int x = mBox.min().x(); x <= mBox.max().x(); ++x)
        for (int y = mBox.min().y(); y <= mBox.max().y(); ++y) {
            const std::size_t row = index(Coord(x, y, mBox.min().z()));
            for (int z = 0; z < mDim.z(); ++z) {
                const std::size_t i = row + std::size_t(z);
                if ((mBits[i >> 6] >> (i & 63)) & 1u) acc.setValueOn(Coord(x, y, mBox.min().z() + z), true);
            }
        }
    return grid;
}

std::uint64_t DenseMask::count() const {
    std::uint64_t n = 0;
    for (auto w : mBits) n += std::uint64_t(__builtin_popcountll(w));
    return n;
}

const std::vector<Coord>& neighbours26() {
    static const std::vector<Coord> offsets = [] {
        std::vector<Coord> v;
        for (int x = -1; x <= 1; ++x)
            for (int y = -1; y <= 1; ++y)
                for (int z = -1; z <= 1; ++z)
                    if (x || y || z) v.emplace_back(x, y, z);
        return v;
    }();
    return offsets;
}

const std::vector<Coord>& neighbours6() {
    static const std::vector<Coord> offsets = {Coord(1, 0, 0), Coord(-1, 0, 0), Coord(0, 1, 0),
                                               Coord(0, -1, 0), Coord(0, 0, 1), Coord(0, 0, -1)};
    return offsets;
}

}  // namespace engine
