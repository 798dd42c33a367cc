// SPDX-License-Identifier: Apache-2.0
// Leaf bit masks as words, for stages that process masks 64 voxels at a time (.cpp only).
#pragma once

#include "engine/core/grid_types.h"

#include <cstdint>
#include <vector>

namespace engine::detail {

/// One leaf's 512 bits: word x holds (y, z) at bit 8y + z (OpenVDB's leaf layout).
struct Bits {
    std::uint64_t w[8];
    bool test(int x, int y, int z) const { return (w[x] >> ((y << 3) | z)) & 1u; }
    bool any() const {
        std::uint64_t a = 0;
        for (auto v : w) a |= v;
        return a != 0;
    }
};

template <typename TreeT>
Bits leafBits(const TreeT& tree, const Coord& origin) {
    Bits b;
    if (const auto* leaf = tree.probeConstLeaf(origin)) {
        for (int x = 0; x < 8; ++x) b.w[x] = leaf->getValueMask().template getWord<std::uint64_t>(openvdb::Index(x));
    } else {
        const std::uint64_t fill = tree.isValueOn(origin) ? ~std::uint64_t(0) : 0;
        for (auto& v : b.w) v = fill;
    }
    return b;
}

/// The bits of z in [lo, hi] (0 ≤ lo ≤ hi ≤ 7) in one row byte.
inline constexpr std::uint64_t zRunBits(int lo, int hi) {
    return ((std::uint64_t(2) << hi) - 1) & ~((std::uint64_t(1) << lo) - 1);
}

/// Origins of the leaves (8³) that overlap `box`, x-major.
inline std::vector<Coord> leafOrigins(const CoordBBox& box) {
    std::vector<Coord> origins;
    for (int x = box.min().x() & ~7; x <= box.max().x(); x += 8)
        for (int y = box.min().y() & ~7; y <= box.max().y(); y += 8)
            for (int z = box.min().z() & ~7; z <= box.max().z(); z += 8) origins.emplace_back(x, y, z);
    return origins;
}

inline constexpr std::uint64_t kLowZ = 0x0101010101010101ULL, kHighZ = 0x8080808080808080ULL;

/// The 3×3×3 leaves around a block: bits at local coordinates in [−8, 16)³.
struct BitNeighbourhood {
    Bits nb[3][3][3];
    /// All 27 leaves, from `bitsAt(origin)` (e.g. leafBits of a tree, or a leaf index).
    template <typename BitsAt>
    void loadWith(const BitsAt& bitsAt, const Coord& o) {
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j)
                for (int k = 0; k < 3; ++k) nb[i][j][k] = bitsAt(o + Coord((i - 1) * 8, (j - 1) * 8, (k - 1) * 8));
    }
    template <typename TreeT>
    void load(const TreeT& tree, const Coord& o) {
        loadWith([&](const Coord& c) { return leafBits(tree, c); }, o);
    }
    /// Only the centre and its six face neighbours: enough for neighbour(), not for test().
    template <typename BitsAt>
    void loadFacesWith(const BitsAt& bitsAt, const Coord& o) {
        nb[1][1][1] = bitsAt(o);
        nb[0][1][1] = bitsAt(o + Coord(-8, 0, 0));
        nb[2][1][1] = bitsAt(o + Coord(8, 0, 0));
        nb[1][0][1] = bitsAt(o + Coord(0, -8, 0));
        nb[1][2][1] = bitsAt(o + Coord(0, 8, 0));
        nb[1][1][0] = bitsAt(o + Coord(0, 0, -8));
        nb[1][1][2] = bitsAt(o + Coord(0, 0, 8));
    }
    bool test(int x, int y, int z) const {
        return nb[(x + 8) >> 3][(y + 8) >> 3][(z + 8) >> 3].test(x & 7, y & 7, z & 7);
    }
    /// out = the bit at p + e_d for every p of the centre block (d in kFaceNeighbours order).
    void neighbour(int d, Bits& out) const {
        const Bits& c = nb[1][1][1];
        for (int x = 0; x < 8; ++x) {
            switch (d) {
                case 0: out.w[x] = x < 7 ? c.w[x + 1] : nb[2][1][1].w[0]; break;
                case 1: out.w[x] = x > 0 ? c.w[x - 1] : nb[0][1][1].w[7]; break;
                case 2: out.w[x] = (c.w[x] >> 8) | ((nb[1][2][1].w[x] & 0xFFu) << 56); break;
                case 3: out.w[x] = (c.w[x] << 8) | (nb[1][0][1].w[x] >> 56); break;
                case 4: out.w[x] = ((c.w[x] >> 1) & ~kHighZ) | ((nb[1][1][2].w[x] & kLowZ) << 7); break;
                default: out.w[x] = ((c.w[x] << 1) & ~kLowZ) | ((nb[1][1][0].w[x] & kHighZ) >> 7); break;
            }
        }
    }
};

}  // namespace engine::detail
