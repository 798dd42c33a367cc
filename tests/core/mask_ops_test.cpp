// SPDX-License-Identifier: Apache-2.0
// clippedCopy: the voxels of a mask inside a box, as a deep copy clipped to the box would give.
#include "engine/core/mask_ops.h"

#include <gtest/gtest.h>
#include <openvdb/openvdb.h>

#include <random>

using engine::Coord;
using engine::CoordBBox;
using engine::MaskGrid;

namespace {

void expectSameVoxels(const MaskGrid& a, const MaskGrid& b) {
    EXPECT_EQ(a.activeVoxelCount(), b.activeVoxelCount());
    for (auto it = a.cbeginValueOn(); it; ++it) {
        if (it.isTileValue()) {
            const CoordBBox t = it.getBoundingBox();
            for (auto c = t.begin(); c; ++c) ASSERT_TRUE(b.tree().isValueOn(*c)) << *c;
        } else {
            ASSERT_TRUE(b.tree().isValueOn(it.getCoord())) << it.getCoord();
        }
    }
}

TEST(MaskOps, ClippedCopyEqualsADeepCopyClippedToTheBox) {
    openvdb::initialize();
    auto mask = MaskGrid::create(false);
    mask->setName("b");
    mask->setTransform(openvdb::math::Transform::createLinearTransform(0.5));
    std::mt19937 rng(5);
    std::bernoulli_distribution on(0.2);
    auto acc = mask->getAccessor();
    for (int x = -20; x < 40; ++x)
        for (int y = -5; y < 30; ++y)
            for (int z = 0; z < 50; ++z)
                if (on(rng)) acc.setValueOn(Coord(x, y, z), true);
    // Boxes cutting through leaves, one holding whole leaves, one outside the mask, one around all.
    const CoordBBox boxes[] = {CoordBBox(Coord(-13, 3, 5), Coord(9, 17, 22)), CoordBBox(Coord(0, 0, 8), Coord(15, 15, 23)),
                               CoordBBox(Coord(100, 100, 100), Coord(120, 120, 120)),
                               CoordBBox(Coord(-100), Coord(100))};
    for (const CoordBBox& box : boxes) {
        auto reference = mask->deepCopy();
        reference->clip(box);
        const MaskGrid::Ptr copy = engine::clippedCopy(*mask, box);
        expectSameVoxels(*copy, *reference);
        expectSameVoxels(*reference, *copy);
        EXPECT_EQ(copy->getName(), "b");
        EXPECT_EQ(copy->voxelSize(), mask->voxelSize());
    }
    // A mask with an active tile (the general way).
    auto tiled = mask->deepCopy();
    tiled->tree().addTile(1, Coord(64, 0, 0), true, true);  // an 8³ tile
    const CoordBBox box(Coord(60, 2, 3), Coord(70, 5, 6));
    auto reference = tiled->deepCopy();
    reference->clip(box);
    const MaskGrid::Ptr copy = engine::clippedCopy(*tiled, box);
    expectSameVoxels(*copy, *reference);
    expectSameVoxels(*reference, *copy);
    EXPECT_GT(copy->activeVoxelCount(), 0u);
}

}  // namespace
