// SPDX-License-Identifier: Apache-2.0
// A dense bit set over an index box, for flood fills in a bounded region (cutting planes, the
// region M, the caps): a bit test is an index computation, not a tree walk.
#pragma once

#include "engine/core/grid_types.h"

#include <cstdint>
#include <vector>

namespace engine {

class DenseMask {
public:
    DenseMask() = default;
    explicit DenseMask(const CoordBBox& box);

    const CoordBBox& box() const { return mBox; }
    bool contains(const Coord& c) const { return mBox.isInside(c); }
    /// False outside the box.
    bool test(const Coord& c) const {
        if (!mBox.isInside(c)) return false;
        const std::size_t i = index(c);
        return (mBits[i >> 6] >> (i & 63)) & 1u;
    }
    void set(const Coord& c) {
        const std::size_t i = index(c);
        mBits[i >> 6] |= std::uint64_t(1) << (i & 63);
    }
    void reset(const Coord& c) {
        const std::size_t i = index(c);
        mBits[i >> 6] &= ~(std::uint64_t(1) << (i & 63));
    }
    /// Set the bit and return whether it was clear.
    bool testAndSet(const Coord& c) {
        const std::size_t i = index(c);
        const std::uint64_t bit = std::uint64_t(1) << (i & 63);
        const bool was = mBits[i >> 6] & bit;
        mBits[i >> 6] |= bit;
        return !was;
    }
    void clear();

    /// Linear access for tight loops: index(c + d) = index(c) + offset(d) inside the box.
    std::size_t linearIndex(const Coord& c) const { return index(c); }
    std::int64_t offset(const Coord& d) const {
        return (std::int64_t(d.x()) * mDim.y() + d.y()) * mDim.z() + d.z();
    }
    bool testIndex(std::size_t i) const { return (mBits[i >> 6] >> (i & 63)) & 1u; }
    bool testAndSetIndex(std::size_t i) {
        const std::uint64_t bit = std::uint64_t(1) << (i & 63);
        const bool was = mBits[i >> 6] & bit;
        mBits[i >> 6] |= bit;
        return !was;
    }
    void resetIndex(std::size_t i) { mBits[i >> 6] &= ~(std::uint64_t(1) << (i & 63)); }
    /// Copy the active voxels of `mask` that fall in the box.
    void load(const MaskGrid& mask);
    /// Active voxels of this set as a new mask grid (transform/volume box from `like`).
    MaskGrid::Ptr toGrid(const openvdb::GridBase& like, const std::string& name) const;
    std::uint64_t count() const;

private:
    /// Bits `bits` (at most 8) into the set from linear index `i` on, with atomic ORs (the
    /// bits may straddle two words; parallel callers may share words).
    void orAt(std::size_t i, std::uint64_t bits) {
        const unsigned shift = unsigned(i & 63);
        __atomic_fetch_or(&mBits[i >> 6], bits << shift, __ATOMIC_RELAXED);
        const std::uint64_t high = shift > 56 ? bits >> (64 - shift) : 0;  // set bits only: in the box
        if (high) __atomic_fetch_or(&mBits[(i >> 6) + 1], high, __ATOMIC_RELAXED);
    }
    std::size_t index(const Coord& c) const {
        return (std::size_t(c.x() - mBox.min().x()) * std::size_t(mDim.y()) +
                std::size_t(c.y() - mBox.min().y())) *
                   std::size_t(mDim.z()) +
               std::size_t(c.z() - mBox.min().z());
    }
    CoordBBox mBox;
    Coord mDim{0};
    std::vector<std::uint64_t> mBits;
};

/// The 26 neighbour offsets (face, edge, vertex).
const std::vector<Coord>& neighbours26();
/// The 6 face-neighbour offsets.
const std::vector<Coord>& neighbours6();

}  // namespace engine
