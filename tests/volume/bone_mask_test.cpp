// SPDX-License-Identifier: Apache-2.0
#include "engine/core/errors.h"
#include "engine/core/volume_info.h"
#include "engine/volume/bone_mask.h"
#include "tests/support/test_support.h"

#include <gtest/gtest.h>

#include <cmath>

using namespace engine;

namespace {

struct SphereCase {
    CtGrid::Ptr ct;
    PhantomParams params;
};

SphereCase sphere(double spacing, double noise = 0.0) {
    PhantomParams p = testing_support::presetParams("sphere", 48, 48, 48, Vec3d(spacing));
    p.noiseHu = noise;
    p.hasBead = false;
    Phantom phantom(p);
    return {testing_support::loadPhantom(phantom), p};
}

TEST(Threshold, SphereVolumeMatchesWithinOnePercent) {
    const SphereCase s = sphere(0.5);
    ThresholdParams t;
    t.boneThreshold = testing_support::suggestedThreshold(s.params);
    const ChiGrid::Ptr chi = threshold(*s.ct, t);
    const double h = uniformVoxelSize(*chi, "test");
    const double volume = double(chi->activeVoxelCount()) * h * h * h;
    const double r = s.params.spheres[0].radiusMm;
    const double expected = 4.0 / 3.0 * M_PI * r * r * r;
    EXPECT_NEAR(volume / expected, 1.0, 0.01);
    EXPECT_EQ(chi->getName(), "chi");
}

TEST(Threshold, RaisingTheThresholdNeverAddsVoxels) {
    const SphereCase s = sphere(0.6, 40.0);
    ChiGrid::Ptr previous;
    for (float rho0 : {200.0f, 500.0f, 800.0f, 1100.0f, 1400.0f}) {
        ThresholdParams t;
        t.boneThreshold = rho0;
        const ChiGrid::Ptr chi = threshold(*s.ct, t);
        if (previous) {
            auto acc = previous->getConstAccessor();
            for (auto it = chi->cbeginValueOn(); it; ++it) ASSERT_TRUE(acc.isValueOn(it.getCoord()));
            EXPECT_LT(chi->activeVoxelCount(), previous->activeVoxelCount());
        }
        previous = chi;
    }
}

TEST(Threshold, RejectsBadParametersAndCancels) {
    const SphereCase s = sphere(1.0);
    ThresholdParams t;
    t.boneThreshold = std::nanf("");
    EXPECT_THROW(threshold(*s.ct, t), InvalidInput);
    t.boneThreshold = -2000.0f;  // below the air background: everything would be bone
    EXPECT_THROW(threshold(*s.ct, t), InvalidInput);
    struct StopNow : Progress {
        bool pollStop() const override { return true; }
    } stop;
    t.boneThreshold = 700.0f;
    EXPECT_THROW(threshold(*s.ct, t, stop), Cancelled);
}

TEST(Boundary, IsExactlyTheBoneVoxelsWithAnOutsideFaceNeighbour) {
    const SphereCase s = sphere(0.7, 30.0);
    ThresholdParams t;
    t.boneThreshold = 775.0f;
    const ChiGrid::Ptr chi = threshold(*s.ct, t);
    const MaskGrid::Ptr b = boundaryPoints(*chi);
    auto chiAcc = chi->getConstAccessor();
    auto bAcc = b->getConstAccessor();
    std::size_t boundary = 0;
    for (auto it = chi->cbeginValueOn(); it; ++it) {
        const Coord p = it.getCoord();
        bool hasOutside = false;
        for (const Coord d : {Coord(1, 0, 0), Coord(-1, 0, 0), Coord(0, 1, 0), Coord(0, -1, 0),
                              Coord(0, 0, 1), Coord(0, 0, -1)})
            hasOutside |= !chiAcc.isValueOn(p + d);
        ASSERT_EQ(bAcc.isValueOn(p), hasOutside) << p;
        boundary += hasOutside;
    }
    EXPECT_EQ(boundary, b->activeVoxelCount());
    EXPECT_GT(boundary, 0u);
}

TEST(Normals, PointRadiallyIntoTheSphere) {
    const SphereCase s = sphere(0.5, 20.0);
    ThresholdParams t;
    t.boneThreshold = 775.0f;
    const ChiGrid::Ptr chi = threshold(*s.ct, t);
    const MaskGrid::Ptr b = boundaryPoints(*chi);
    const NormalGrid::Ptr n = boundaryNormals(*s.ct, *b);
    EXPECT_EQ(n->activeVoxelCount(), b->activeVoxelCount());
    const Vec3d centre = s.ct->transform().worldToIndex(s.params.spheres[0].centreMm);
    double worst = 0.0;
    for (auto it = n->cbeginValueOn(); it; ++it) {
        Vec3d inward = centre - it.getCoord().asVec3d();
        inward.normalize();
        const double angle = std::acos(std::min(1.0, double(Vec3d(*it).dot(inward))));
        worst = std::max(worst, angle * 180.0 / M_PI);
    }
    EXPECT_LT(worst, 8.0);
}

TEST(VolumeStages, SameResultWithOneAndTwoThreads) {
    PhantomParams p = testing_support::presetParams("long-bone", 48, 44, 40, Vec3d(0.8));
    Phantom phantom(p);
    const CtGrid::Ptr ct = testing_support::loadPhantom(phantom);
    ThresholdParams t;
    t.boneThreshold = testing_support::suggestedThreshold(p);
    MaskGrid::Ptr b1, b2;
    NormalGrid::Ptr n1, n2;
    {
        testing_support::ThreadLimit limit(1);
        b1 = boundaryPoints(*threshold(*ct, t));
        n1 = boundaryNormals(*ct, *b1);
    }
    {
        testing_support::ThreadLimit limit(2);
        b2 = boundaryPoints(*threshold(*ct, t));
        n2 = boundaryNormals(*ct, *b2);
    }
    EXPECT_EQ(b1->activeVoxelCount(), b2->activeVoxelCount());
    auto acc = n2->getConstAccessor();
    for (auto it = n1->cbeginValueOn(); it; ++it) ASSERT_EQ(*it, acc.getValue(it.getCoord()));
}

}  // namespace
