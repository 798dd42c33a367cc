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
    const std::size_t ny = std::size_t(mDim.y()), nz = std::size_t(mDim.z());
    for (std::size_t w = 0; w < mBits.size(); ++w) {
        std::uint64_t word = mBits[w];
        while (word) {
            const std::size_t i = (w << 6) + std::size_t(__builtin_ctzll(word));
            word &= word - 1;
            const std::size_t z = i % nz, y = (i / nz) % ny, x = i / (nz * ny);
            acc.setValueOn(mBox.min() + Coord(int(x), int(y), int(z)), true);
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
