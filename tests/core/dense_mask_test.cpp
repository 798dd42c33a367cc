// SPDX-License-Identifier: Apache-2.0
// DenseMask's load and toGrid work a row of a leaf at a time, in parallel: they must equal the
// voxel-by-voxel definition, also where the box cuts through leaves and rows straddle words.
#include "engine/core/dense_mask.h"

#include <gtest/gtest.h>
#include <openvdb/openvdb.h>
#include <tbb/global_control.h>

#include <random>

using engine::Coord;
using engine::CoordBBox;
using engine::DenseMask;
using engine::MaskGrid;

namespace {

MaskGrid::Ptr randomMask(std::uint32_t seed, const CoordBBox& within, double density) {
    auto m = MaskGrid::create(false);
    std::mt19937 rng(seed);
    std::bernoulli_distribution on(density);
    auto acc = m->getAccessor();
    for (int x = within.min().x(); x <= within.max().x(); ++x)
        for (int y = within.min().y(); y <= within.max().y(); ++y)
            for (int z = within.min().z(); z <= within.max().z(); ++z)
                if (on(rng)) acc.setValueOn(Coord(x, y, z), true);
    return m;
}

TEST(DenseMask, LoadAndToGridEqualTheVoxelByVoxelDefinition) {
    openvdb::initialize();
    // Boxes not aligned to leaves (origins and sizes off multiples of 8, negative coordinates),
    // z sizes that make rows straddle 64-bit words; masks reaching beyond the box; 1 and 2 threads.
    const std::vector<CoordBBox> boxes{CoordBBox(Coord(-13, 5, -7), Coord(20, 29, 30)),
                                       CoordBBox(Coord(0, -9, 1), Coord(11, 2, 60)),
                                       CoordBBox(Coord(0, 0, 0), Coord(15, 15, 15))};
    for (const int threads : {1, 2})
        for (std::size_t b = 0; b < boxes.size(); ++b) {
            tbb::global_control limit(tbb::global_control::max_allowed_parallelism, std::size_t(threads));
            const CoordBBox& box = boxes[b];
            CoordBBox around = box;
            around.expand(9);
            const auto mask = randomMask(std::uint32_t(17 + b), around, 0.3);
            // Active tiles too (loaded voxel by voxel): one inside the box, one that it cuts.
            mask->tree().addTile(1, Coord(8, 8, 8), true, true);
            mask->tree().addTile(1, Coord(16, 24, 24), true, true);
            DenseMask d(box);
            d.load(*mask);
            std::uint64_t expected = 0;
            for (int x = box.min().x(); x <= box.max().x(); ++x)
                for (int y = box.min().y(); y <= box.max().y(); ++y)
                    for (int z = box.min().z(); z <= box.max().z(); ++z) {
                        const bool on = mask->tree().isValueOn(Coord(x, y, z));
                        ASSERT_EQ(d.test(Coord(x, y, z)), on) << Coord(x, y, z) << " box " << b << " threads " << threads;
                        expected += on;
                    }
            EXPECT_EQ(d.count(), expected);
            // toGrid: the same voxels on, with the value true, and nothing outside the box.
            const auto g = d.toGrid(*mask, "back");
            EXPECT_EQ(g->getName(), "back");
            EXPECT_EQ(g->activeVoxelCount(), expected);
            for (auto it = g->cbeginValueOn(); it; ++it) {
                EXPECT_TRUE(box.isInside(it.getCoord())) << it.getCoord();
                EXPECT_TRUE(*it);
                EXPECT_TRUE(d.test(it.getCoord()));
            }
            for (auto it = g->tree().cbeginLeaf(); it; ++it) EXPECT_FALSE(it->isEmpty()) << it->origin();
            // Leaf for leaf the grid that setting each voxel on gives (active states and values).
            auto reference = MaskGrid::create(false);
            {
                auto acc = reference->getAccessor();
                for (int x = box.min().x(); x <= box.max().x(); ++x)
                    for (int y = box.min().y(); y <= box.max().y(); ++y)
                        for (int z = box.min().z(); z <= box.max().z(); ++z)
                            if (d.test(Coord(x, y, z))) acc.setValueOn(Coord(x, y, z), true);
            }
            ASSERT_EQ(g->tree().leafCount(), reference->tree().leafCount());
            for (auto it = reference->tree().cbeginLeaf(); it; ++it) {
                const auto* leaf = g->tree().probeConstLeaf(it->origin());
                ASSERT_NE(leaf, nullptr) << it->origin();
                EXPECT_TRUE(leaf->getValueMask() == it->getValueMask()) << it->origin();
                EXPECT_TRUE(leaf->buffer() == it->buffer()) << it->origin();
            }
        }
}

TEST(DenseMask, AnEmptyMaskGivesAnEmptyGrid) {
    openvdb::initialize();
    DenseMask d(CoordBBox(Coord(-3), Coord(40)));
    d.load(*MaskGrid::create(false));
    EXPECT_EQ(d.count(), 0u);
    const auto g = d.toGrid(*MaskGrid::create(false), "none");
    EXPECT_TRUE(g->empty());
    EXPECT_EQ(g->tree().leafCount(), 0u);
}

}  // namespace
