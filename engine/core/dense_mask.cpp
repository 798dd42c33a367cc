// SPDX-License-Identifier: Apache-2.0
#include "engine/core/dense_mask.h"

#include "engine/core/mask_ops.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <memory>

namespace engine {

DenseMask::DenseMask(const CoordBBox& box) : mBox(box), mDim(box.dim()) {
    const std::size_t n = box.empty() ? 0 : std::size_t(box.volume());
    mBits.assign((n + 63) / 64, 0);
}

void DenseMask::clear() { std::fill(mBits.begin(), mBits.end(), 0); }

void DenseMask::load(const MaskGrid& mask) {
    // Leaf by leaf in parallel, a row of 8 voxels along z (one byte of the leaf's value mask) at
    // a time: the row's bits are contiguous in the box's index. Leaves share words only where
    // they meet, so the words are or-ed atomically (the result does not depend on the order).
    std::vector<const MaskTree::LeafNodeType*> leaves;
    for (auto leaf = mask.tree().cbeginLeaf(); leaf; ++leaf)
        if (mBox.hasOverlap(leaf->getNodeBoundingBox())) leaves.push_back(leaf.getLeaf());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size(), 64), [&](const tbb::blocked_range<std::size_t>& range) {
        for (std::size_t l = range.begin(); l != range.end(); ++l) {
            const auto& leaf = *leaves[l];
            const Coord o = leaf.origin();
            if (!mBox.isInside(leaf.getNodeBoundingBox())) {  // at the box's edge: voxel by voxel
                for (auto it = leaf.cbeginValueOn(); it; ++it)
                    if (mBox.isInside(it.getCoord())) orAt(index(it.getCoord()), 1);
                continue;
            }
            for (int x = 0; x < 8; ++x) {
                const std::uint64_t word = leaf.getValueMask().getWord<std::uint64_t>(openvdb::Index(x));
                for (int y = 0; y < 8; ++y) {
                    const std::uint64_t row = (word >> (8 * y)) & 0xffu;
                    if (!row) continue;
                    orAt(index(o + Coord(x, y, 0)), row);
                }
            }
        }
    });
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
    // The leaves over the box, each filled from its rows of bits in parallel, then added to
    // the tree in a fixed order: the same grid as setting each voxel on, in a fraction of the time.
    auto grid = emptyMaskLike(like, name);
    if (mBox.empty()) return grid;
    const Coord lo(mBox.min().x() & ~7, mBox.min().y() & ~7, mBox.min().z() & ~7);
    const Coord n((mBox.max().x() - lo.x()) / 8 + 1, (mBox.max().y() - lo.y()) / 8 + 1, (mBox.max().z() - lo.z()) / 8 + 1);
    const std::size_t count = std::size_t(n.x()) * std::size_t(n.y()) * std::size_t(n.z());
    std::vector<std::unique_ptr<MaskTree::LeafNodeType>> leaves(count);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, count, 16), [&](const tbb::blocked_range<std::size_t>& range) {
        for (std::size_t b = range.begin(); b != range.end(); ++b) {
            const Coord o = lo + Coord(int(b / (std::size_t(n.y()) * std::size_t(n.z()))) * 8,
                                       int(b / std::size_t(n.z()) % std::size_t(n.y())) * 8, int(b % std::size_t(n.z())) * 8);
            const int z0 = std::max(o.z(), mBox.min().z()), z1 = std::min(o.z() + 7, mBox.max().z());
            std::unique_ptr<MaskTree::LeafNodeType> leaf;
            for (int x = std::max(o.x(), mBox.min().x()); x <= std::min(o.x() + 7, mBox.max().x()); ++x)
                for (int y = std::max(o.y(), mBox.min().y()); y <= std::min(o.y() + 7, mBox.max().y()); ++y) {
                    // Bits z0..z1 of this row: contiguous from index(x, y, z0), in one or two words.
                    const std::size_t i = index(Coord(x, y, z0));
                    const unsigned shift = unsigned(i & 63), len = unsigned(z1 - z0 + 1);
                    std::uint64_t row = mBits[i >> 6] >> shift;
                    if (shift + len > 64) row |= mBits[(i >> 6) + 1] << (64 - shift);
                    row &= (std::uint64_t(1) << len) - 1;
                    if (!row) continue;
                    if (!leaf) leaf = std::make_unique<MaskTree::LeafNodeType>(o, false, false);
                    for (; row; row &= row - 1)
                        leaf->setValueOn(Coord(x, y, z0 + __builtin_ctzll(row)), true);
                }
            leaves[b] = std::move(leaf);
        }
    });
    for (auto& leaf : leaves)
        if (leaf) grid->tree().addLeaf(leaf.release());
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
