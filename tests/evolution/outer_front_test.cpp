// SPDX-License-Identifier: Apache-2.0
#include "engine/core/errors.h"
#include "engine/core/mask_ops.h"
#include "engine/core/volume_info.h"
#include "engine/evolution/detail/front_output.h"
#include "engine/evolution/detail/front_rules.h"
#include "engine/evolution/detail/normal_cone.h"
#include "engine/evolution/detail/rays.h"
#include "engine/evolution/outer_front.h"
#include "engine/pipeline/pipeline.h"
#include "tests/support/front_checks.h"
#include "tests/support/test_support.h"

#include <gtest/gtest.h>
#include <openvdb/tools/Morphology.h>

#include <cmath>
#include <cstring>
#include <map>
#include <random>

using namespace engine;

namespace {

struct Scene {
    PhantomParams params;
    std::unique_ptr<Phantom> phantom;
    VolumeStages volume;
    CutResult cut;
    double h = 1.0;
};

Scene makeScene(PhantomParams p, double deltaMm = -1.0) {
    Scene s;
    s.params = p;
    s.h = p.spacingMm[0];
    s.phantom = std::make_unique<Phantom>(p);
    CtLoadParams load;
    const float rho0 = testing_support::suggestedThreshold(p);
    load.boneBandThreshold = rho0;
    s.volume.ct = testing_support::loadPhantom(*s.phantom, load);
    ThresholdParams t;
    t.boneThreshold = rho0;
    s.volume.chi = threshold(*s.volume.ct, t);
    s.volume.boundary = boundaryPoints(*s.volume.chi);
    CuttingParams c;
    c.holeDiameterMm = deltaMm > 0 ? deltaMm : p.suggestedHoleDiameterMm;
    StageLog log;
    s.cut = runCut(s.volume, p.pickStartMm, p.pickEndMm, c, log, Progress::none());
    return s;
}

OuterFrontResult evolve(const Scene& s, OuterFrontParams p, FrontEngine engine = FrontEngine::Sparse) {
    if (p.holeDiameterMm <= 0) p.holeDiameterMm = s.params.suggestedHoleDiameterMm;
    StageLog log;
    return runOuterFront(s.volume, s.cut, p, engine, log, Progress::none()).front;
}

OuterFrontParams defaults(const Scene& s) {
    OuterFrontParams p;
    p.holeDiameterMm = s.params.suggestedHoleDiameterMm;
    return p;
}

using testing_support::expectSameEvolution;
using testing_support::maskDifferences;

/// Front points strictly between the planes (δ away from both) on the picked bone.
template <typename Fn>
void forFrontBetweenPlanes(const Scene& s, const OuterFrontResult& f, Fn fn) {
    const double margin = s.params.suggestedHoleDiameterMm / s.h + 1.0;
    for (auto it = f.front->cbeginValueOn(); it; ++it) {
        const Coord c = it.getCoord();
        if (s.cut.planeStart.plane.signedDistance(c) < margin || s.cut.planeEnd.plane.signedDistance(c) > -margin)
            continue;
        const Vec3d x = s.volume.ct->transform().indexToWorld(c);
        const double d = s.phantom->outerWallDistance(x);
        if (d > 3.0 * s.params.suggestedHoleDiameterMm) continue;  // not this bone
        if (std::abs(s.phantom->otherBonesDistance(x)) < std::abs(d)) continue;  // nearer the other bone
        fn(c, x);
    }
}

PhantomParams smallBone(std::uint64_t seed = 1) {
    PhantomParams p = testing_support::presetParams("long-bone", 80, 80, 96, Vec3d(0.7));
    p.seed = seed;
    return p;
}

TEST(OuterFront, SparseEqualsDenseReference) {
    const Scene s = makeScene(smallBone());
    const OuterFrontResult sparse = evolve(s, defaults(s));
    const OuterFrontResult dense = evolve(s, defaults(s), FrontEngine::DenseReference);
    EXPECT_TRUE(sparse.converged);
    expectSameEvolution(sparse, dense);
}

struct ParamCase {
    const char* name;
    double alpha;
    double speedFraction;  // γ / Δg
    int tauMax;            // -1: default
    double support;
};

class OuterFrontEquality : public ::testing::TestWithParam<ParamCase> {};

TEST_P(OuterFrontEquality, SparseEqualsDenseWithOneAndTwoThreads) {
    const ParamCase pc = GetParam();
    PhantomParams p = testing_support::presetParams(std::string(pc.name) == "bar" ? "bar" : "long-bone", 64, 64, 72,
                                                    Vec3d(0.8));
    const Scene s = makeScene(p);
    OuterFrontParams fp = defaults(s);
    fp.normalAlignment = pc.alpha;
    fp.speedMm = pc.speedFraction * s.h;
    if (pc.tauMax >= 0) fp.tauMax = pc.tauMax;
    fp.supportThreshold = pc.support;
    const OuterFrontResult dense = evolve(s, fp, FrontEngine::DenseReference);
    OuterFrontResult one, two;
    {
        testing_support::ThreadLimit limit(1);
        one = evolve(s, fp);
    }
    {
        testing_support::ThreadLimit limit(2);
        two = evolve(s, fp);
    }
    expectSameEvolution(one, dense);
    expectSameEvolution(two, dense);
}

INSTANTIATE_TEST_SUITE_P(Parameters, OuterFrontEquality,
                         ::testing::Values(ParamCase{"defaults", 0.5, 1.0, -1, 0.25},
                                           ParamCase{"slow", 0.6, 0.5, -1, 0.25},
                                           ParamCase{"nowait", 0.4, 1.0, 0, 0.25},
                                           ParamCase{"strict", 0.8, 0.75, 2, 0.5},
                                           ParamCase{"bar", 0.5, 1.0, -1, 0.25}),
                         [](const ::testing::TestParamInfo<ParamCase>& i) { return std::string(i.param.name); });

// Coarse bones (few voxels per leaf of bone surface), where bone front points give way after a
// short wait: leaves empty of front points and normals change next to bone, the events that
// lower the sparse engine's bounds on |Ŵ| (HatBound). Every step must still equal the dense
// reference's.
struct CoarseCase {
    const char* name;
    std::uint64_t seed;
    int tauMax;  // -1: default
};

class OuterFrontCoarse : public ::testing::TestWithParam<CoarseCase> {};

TEST_P(OuterFrontCoarse, SparseEqualsDenseWhereBoneGivesWay) {
    const CoarseCase c = GetParam();
    PhantomParams p = testing_support::presetParams("long-bone", 48, 48, 56, Vec3d(1.0));
    p.seed = c.seed;
    const Scene s = makeScene(p);
    OuterFrontParams fp = defaults(s);
    if (c.tauMax >= 0) fp.tauMax = c.tauMax;
    const OuterFrontResult sparse = evolve(s, fp);
    const OuterFrontResult dense = evolve(s, fp, FrontEngine::DenseReference);
    expectSameEvolution(sparse, dense);
}

INSTANTIATE_TEST_SUITE_P(Bones, OuterFrontCoarse,
                         ::testing::Values(CoarseCase{"seed1", 1, -1}, CoarseCase{"seed2", 2, -1},
                                           CoarseCase{"seed3wait1", 3, 1}, CoarseCase{"seed4nowait", 4, 0}),
                         [](const ::testing::TestParamInfo<CoarseCase>& i) { return std::string(i.param.name); });

TEST(OuterFront, ShrinksToNothingInOpenAir) {
    // No bone at all: M only shapes the sphere.
    PhantomParams p = testing_support::presetParams("long-bone", 48, 48, 48, Vec3d(1.0));
    Phantom phantom(p);
    const CtGrid::Ptr ct = testing_support::loadPhantom(phantom);
    auto chi = emptyMaskLike(*ct, "chi");
    auto region = emptyMaskLike(*ct, "region");
    region->tree().setValueOn(Coord(10, 12, 9), true);
    region->tree().setValueOn(Coord(37, 33, 40), true);
    auto none = emptyMaskLike(*ct, "none");
    FrontInputs in;
    in.chi = chi.get();
    in.region = region.get();
    in.capStart = none.get();
    in.capEnd = none.get();
    OuterFrontParams fp;
    fp.holeDiameterMm = 3.0;
    for (FrontEngine engine : {FrontEngine::Sparse, FrontEngine::DenseReference}) {
        const OuterFrontResult r = engine == FrontEngine::Sparse ? evolveOuterFront(in, fp) : evolveOuterFrontDense(in, fp);
        EXPECT_TRUE(r.converged);
        EXPECT_EQ(r.inside->activeVoxelCount(), 0u) << "the front stalled in open air";
        EXPECT_EQ(r.front->activeVoxelCount(), 0u);
        EXPECT_LT(r.iterations, 60);
    }
}

// The quiet steps count from the first sign change in the watched voxels, not from the first
// front point there. Here M is a bone cube in the middle and two points at corners of its box
// inside bone blocks (as where M reaches the edge of the working box): the sphere, built through
// the box's corners, crosses those blocks at step 0 and their bone holds, with nothing else
// watched near. The run must still go on until the front lies on the cube.
TEST(OuterFront, QuietStepsCountOnlyOnceTheFrontHasChangedTheWatchedVoxels) {
    PhantomParams p = testing_support::presetParams("long-bone", 48, 48, 48, Vec3d(1.0));
    Phantom phantom(p);
    const CtGrid::Ptr ct = testing_support::loadPhantom(phantom);
    auto chi = emptyMaskLike(*ct, "chi");
    auto region = emptyMaskLike(*ct, "region");
    auto watch = emptyMaskLike(*ct, "watch");
    auto none = emptyMaskLike(*ct, "none");
    const CoordBBox cube(Coord(19), Coord(28));
    chi->tree().fill(cube, true);
    std::size_t cubeSurface = 0;
    for (auto it = cube.begin(); it; ++it) {
        const Coord c = *it;
        const bool surface = c.x() == 19 || c.x() == 28 || c.y() == 19 || c.y() == 28 || c.z() == 19 || c.z() == 28;
        if (!surface) continue;
        region->tree().setValueOn(c, true);
        ++cubeSurface;
    }
    for (const Coord corner : {Coord(2), Coord(45)}) {
        CoordBBox block(corner - Coord(6), corner + Coord(6));
        block.intersect(volumeIndexBox(*ct));
        chi->tree().fill(block, true);
        region->tree().setValueOn(corner, true);
    }
    // Watched: M and two voxels around it (the pipeline dilates M by ⌈δ/Δg⌉ + 1).
    watch->tree().topologyUnion(region->tree());
    openvdb::tools::dilateActiveValues(watch->tree(), 2, openvdb::tools::NN_FACE_EDGE_VERTEX);
    FrontInputs in;
    in.chi = chi.get();
    in.region = region.get();
    in.capStart = none.get();
    in.capEnd = none.get();
    in.watch = watch.get();
    OuterFrontParams fp;
    fp.holeDiameterMm = 3.0;
    for (FrontEngine engine : {FrontEngine::Sparse, FrontEngine::DenseReference}) {
        SCOPED_TRACE(engine == FrontEngine::Sparse ? "sparse" : "dense");
        const OuterFrontResult r = engine == FrontEngine::Sparse ? evolveOuterFront(in, fp) : evolveOuterFrontDense(in, fp);
        EXPECT_TRUE(r.converged);
        // The sphere (radius ~37 voxels) reaches the cube (~7 voxels from the centre) after
        // about 30 steps of one voxel.
        EXPECT_GT(r.iterations, 25);
        std::size_t onFront = 0;
        auto acc = r.front->getConstAccessor();
        for (auto it = region->cbeginValueOn(); it; ++it)
            if (cube.isInside(it.getCoord()) && acc.isValueOn(it.getCoord())) ++onFront;
        EXPECT_GE(double(onFront), 0.9 * double(cubeSurface)) << "the front did not reach the cube";
    }
}

TEST(OuterFront, StopsOnTheOuterSurfaceAndBridgesForamina) {
    const Scene s = makeScene(smallBone());
    const OuterFrontResult f = evolve(s, defaults(s));
    ASSERT_TRUE(f.converged);
    std::size_t n = 0, awayFromHoles = 0, offWall = 0, farOffWall = 0, inCanal = 0, intoForamen = 0;
    const double cortex = s.params.longBones[0].cortexMm;
    forFrontBetweenPlanes(s, f, [&](const Coord&, const Vec3d& x) {
        ++n;
        // Away from the foramina the front lies on the outer wall (within one voxel).
        bool nearHole = false;
        for (std::size_t hIdx = 0; hIdx < s.params.longBones[0].holes.size(); ++hIdx)
            nearHole |= (x - s.phantom->holeCentreOnWall(hIdx)).length() <
                        s.params.longBones[0].holes[hIdx].diameterMm + 2.0 * s.h;
        const double d = s.phantom->outerWallDistance(x);
        if (!nearHole) {
            ++awayFromHoles;
            if (std::abs(d) > s.h) ++offWall;
            if (std::abs(d) > 1.5 * s.h) ++farOffWall;
        }
        if (s.phantom->canalDistance(x) < 0.0) ++inCanal;
        // The front may dip into a foramen narrower than δ (its air points keep moving while they
        // have support), but never through the inner quarter of the cortex.
        if (d < -0.75 * cortex) ++intoForamen;
    });
    EXPECT_GT(n, 1000u);
    // Front points are voxel centres: bone voxels of B sit up to about a voxel inside the wall,
    // and a few air voxels in the digital surface's crevices keep too little support to move.
    EXPECT_LE(double(offWall), 0.005 * double(awayFromHoles)) << "front points more than one voxel off the outer wall";
    EXPECT_EQ(farOffWall, 0u) << "front points more than 1.5 voxels off the outer wall";
    EXPECT_EQ(inCanal, 0u) << "the front reached the medullary canal";
    EXPECT_EQ(intoForamen, 0u) << "the front went down a foramen";
    // No false alarm: bridged foramina are not leaks.
    StageLog log;
    const FrontStageResult fs = runOuterFront(s.volume, s.cut, defaults(s), FrontEngine::Sparse, log, Progress::none());
    EXPECT_TRUE(fs.leaks.empty());
}

TEST(OuterFront, CapsHoldTheCutEnds) {
    PhantomParams p = smallBone();
    p.longBones[0].holes.clear();  // the canal is open only at the volume's ends
    const Scene s = makeScene(p);
    const OuterFrontResult f = evolve(s, defaults(s));
    std::size_t inCanal = 0, n = 0;
    forFrontBetweenPlanes(s, f, [&](const Coord&, const Vec3d& x) {
        ++n;
        inCanal += s.phantom->canalDistance(x) < 0.0;
    });
    EXPECT_GT(n, 1000u);
    EXPECT_EQ(inCanal, 0u) << "the front entered the canal through a cut end";
    // Without caps it does: the canal is open at the sphere.
    Scene open = makeScene(p);
    open.cut.capStart = emptyMaskLike(*open.volume.chi, "cap_start");
    open.cut.capEnd = emptyMaskLike(*open.volume.chi, "cap_end");
    const OuterFrontResult g = evolve(open, defaults(open));
    std::size_t openInCanal = 0;
    forFrontBetweenPlanes(open, g, [&](const Coord&, const Vec3d& x) { openInCanal += open.phantom->canalDistance(x) < 0.0; });
    EXPECT_GT(openInCanal, 100u) << "the test should show what the caps prevent";
}

TEST(OuterFront, EntersAnOpeningWiderThanDelta) {
    const Scene s = makeScene(testing_support::presetParams("defect-bone", 80, 80, 96, Vec3d(0.7)));
    const OuterFrontResult f = evolve(s, defaults(s));
    std::size_t inCanal = 0;
    forFrontBetweenPlanes(s, f, [&](const Coord&, const Vec3d& x) { inCanal += s.phantom->canalDistance(x) < 0.0; });
    EXPECT_GT(inCanal, 50u) << "an opening much wider than δ should be entered";
    // … and reported: where the opening is and which δ would have bridged it.
    StageLog log;
    const FrontStageResult fs = runOuterFront(s.volume, s.cut, defaults(s), FrontEngine::Sparse, log, Progress::none());
    const std::vector<FrontLeak>& leaks = fs.leaks;
    ASSERT_FALSE(leaks.empty()) << "the leak went unreported";
    const auto& defect = s.params.longBones[0].holes.back();
    EXPECT_LT((leaks[0].openingLps - s.phantom->holeCentreOnWall(s.params.longBones[0].holes.size() - 1)).length(),
              0.5 * defect.diameterMm + 2.0);
    EXPECT_GT(leaks[0].openingDiameterMm, 0.7 * defect.diameterMm);
    EXPECT_LT(leaks[0].openingDiameterMm, 1.3 * defect.diameterMm);
    EXPECT_GT(leaks[0].bridgingHoleDiameterMm, leaks[0].openingDiameterMm);
}

TEST(OuterFront, WaitingTimeKeepsTheFrontOutOfCorners) {
    // The paper's Fig. 10: a bar whose edges the shrinking sphere touches first.
    const Scene s = makeScene(testing_support::presetParams("bar", 72, 72, 80, Vec3d(0.8)));
    const auto bonesLost = [&](const OuterFrontResult& f) {
        std::size_t lost = 0;
        auto insideAcc = f.inside->getConstAccessor();
        for (auto it = s.cut.region->cbeginValueOn(); it; ++it) lost += !insideAcc.isValueOn(it.getCoord());
        return lost;
    };
    OuterFrontParams noWait = defaults(s);
    noWait.tauMax = 0;
    const std::size_t without = bonesLost(evolve(s, noWait));
    const std::size_t with = bonesLost(evolve(s, defaults(s)));
    EXPECT_GT(without, 20u) << "with τ_max = 0 the front should cut into the edges";
    EXPECT_EQ(with, 0u) << "with the default waiting time the front should hold at the edges";
}

TEST(OuterFront, RejectsParametersOutOfRange) {
    const Scene s = makeScene(testing_support::presetParams("long-bone", 48, 48, 56, Vec3d(1.0)));
    OuterFrontParams p = defaults(s);
    p.speedMm = 1.5;  // > Δg
    EXPECT_THROW(evolve(s, p), InvalidInput);
    p = defaults(s);
    p.normalAlignment = 1.0;
    EXPECT_THROW(evolve(s, p), InvalidInput);
    p = defaults(s);
    p.tauMax = -3;
    EXPECT_THROW(evolve(s, p), InvalidInput);
    p = defaults(s);
    p.supportThreshold = 0.0;
    EXPECT_THROW(evolve(s, p), InvalidInput);
    p = defaults(s);
    p.maxIterations = 5;
    const OuterFrontResult capped = evolve(s, p);
    EXPECT_FALSE(capped.converged);
    EXPECT_EQ(capped.iterations, 5);
}

TEST(OuterFront, SnapshotsAreTheStatesOfTheirSteps) {
    const Scene s = makeScene(testing_support::presetParams("long-bone", 48, 48, 56, Vec3d(1.0)));
    OuterFrontParams p = defaults(s);
    p.snapshotEvery = 10;
    const OuterFrontResult sparse = evolve(s, p);
    const OuterFrontResult dense = evolve(s, p, FrontEngine::DenseReference);
    ASSERT_EQ(sparse.snapshots.size(), dense.snapshots.size());
    ASSERT_GE(sparse.snapshots.size(), 3u);
    for (std::size_t i = 0; i < sparse.snapshots.size(); ++i) {
        EXPECT_EQ(sparse.snapshots[i].step, int(10 * i));
        EXPECT_EQ(sparse.snapshots[i].phi->getName(), dense.snapshots[i].phi->getName());
        EXPECT_EQ(sparse.snapshots[i].phi->activeVoxelCount(), dense.snapshots[i].phi->activeVoxelCount());
        // The values too: the sparse engine computes the φ of settled points only for outputs.
        auto phiDense = dense.snapshots[i].phi->getConstAccessor();
        auto tauDense = dense.snapshots[i].tau->getConstAccessor();
        for (auto it = sparse.snapshots[i].tau->cbeginValueOn(); it; ++it) {
            ASSERT_EQ(sparse.snapshots[i].phi->tree().getValue(it.getCoord()), phiDense.getValue(it.getCoord()))
                << "step " << sparse.snapshots[i].step << " at " << it.getCoord();
            ASSERT_EQ(*it, tauDense.getValue(it.getCoord())) << it.getCoord();
        }
    }
    EXPECT_EQ(sparse.snapshots[1].phi->getName(), "phi_0010");
    EXPECT_EQ(sparse.snapshots[1].phi->getGridClass(), openvdb::GRID_LEVEL_SET);
}

}  // namespace

// The O(1) interior φ must be bit-identical to adding γ step by step (the dense rule), for
// dyadic speeds (exact closed form) and others (fallback), over the whole range of φ(0).
TEST(OuterFront, ClosedFormInteriorPhiEqualsStepByStepAdditions) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> mag(-9.0f, 9.0f);  // log2 |φ0| in mm
    std::uniform_int_distribution<int> steps(0, 3000);
    for (const float gamma : {0.5f, 0.25f, 1.0f, 0.125f, 0.375f, 0.6f, 0.3f, 0.8f, 0.7f, 1.2f}) {
        for (int i = 0; i < 20000; ++i) {
            const float phi0 = -std::exp2(mag(rng)) * (i % 7 == 0 ? 300.0f : 1.0f);
            const int t = steps(rng);
            const float a = detail::interiorPhi(phi0, t, gamma);
            const float b = detail::interiorPhiByAdditions(phi0, t, gamma);
            std::uint32_t ua, ub;
            std::memcpy(&ua, &a, 4);
            std::memcpy(&ub, &b, 4);
            ASSERT_EQ(ua, ub) << "phi0 " << phi0 << " steps " << t << " gamma " << gamma << ": " << a << " vs " << b;
        }
    }
}

// A joining point's φ is not stored when it has settled; the test for that is one comparison of
// its squared distance with settledSquaredDistance(). It must agree with the rule itself
// (interiorPhi(φ(0), t) ≥ −γ) at every point, for dyadic and other speeds, voxel sizes, radii,
// centres off the grid and steps from 0 to past the sphere's depth; both sides of the
// threshold must occur (a threshold of 0 or ∞ would pass vacuously otherwise).
TEST(OuterFront, SettledSquaredDistanceMatchesTheInteriorRule) {
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> offset(-0.5, 0.5);
    struct Case { double h; float gamma; double r; };
    for (const Case c : {Case{0.5, 0.5f, 41.3}, Case{1.0, 1.0f, 17.77}, Case{0.5, 0.3f, 40.0}, Case{0.8, 0.6f, 25.1},
                         Case{0.35, 0.35f, 60.5}}) {
        const Vec3d centre(offset(rng), offset(rng), offset(rng));
        const detail::InteriorPhi interior(c.gamma);
        const int rv = int(std::ceil(c.r));
        for (int t : {0, 1, 2, 5, 13, 30, 57, 200}) {
            const double from = detail::settledSquaredDistance(interior, c.gamma, c.r, c.h, t);
            // The least such d2: settled at `from`, not at the double just below it.
            const auto settledAt = [&](double d2) {
                return !(interior(detail::initialPhiOfSquaredDistance(d2, c.r, c.h), t) < -c.gamma);
            };
            ASSERT_TRUE(settledAt(from)) << "t " << t;
            if (from > 0.0) {
                ASSERT_FALSE(settledAt(std::nextafter(from, 0.0))) << "t " << t;
            }
            std::size_t settled = 0, notSettled = 0;
            for (int x = -rv; x <= rv; x += 1)
                for (int y = -rv; y <= rv; y += 3)
                    for (int z = -rv; z <= rv; z += 2) {
                        const Coord p(x, y, z);
                        const float phi0 = detail::initialPhi(centre, c.r, c.h, p);
                        if (!(phi0 < 0.0f)) continue;  // inside points only
                        const bool want = !(interior(phi0, t) < -c.gamma);
                        const bool got = detail::squaredDistance(centre, p) >= from;
                        ASSERT_EQ(got, want) << "h " << c.h << " gamma " << c.gamma << " t " << t << " at " << p;
                        (want ? settled : notSettled) += 1;
                    }
            if (t >= 2 && t * c.gamma < 0.5 * c.r * c.h) {
                EXPECT_GT(settled, 0u) << "t " << t;
                EXPECT_GT(notSettled, 0u) << "t " << t;
            }
        }
    }
}

// The level set sums a joining point's squared distance from per-axis squares of its leaf; the
// settled test compares it with settledSquaredDistance(), which is exact for squaredDistance():
// the two sums must agree bit for bit, for any centre and leaf.
TEST(OuterFront, LeafAxisSquaresSumToTheSquaredDistanceBitForBit) {
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> centreCoord(-300.0, 300.0);
    std::uniform_int_distribution<int> leaf(-40, 40);
    for (int trial = 0; trial < 200; ++trial) {
        // Integer, half-integer and arbitrary centres.
        Vec3d centre(centreCoord(rng), centreCoord(rng), centreCoord(rng));
        if (trial % 3 == 0) centre = Vec3d(std::round(centre[0]), std::round(centre[1]), std::round(centre[2]));
        if (trial % 3 == 1) centre = Vec3d(std::round(centre[0]) + 0.5, std::round(centre[1]), std::round(centre[2]) + 0.5);
        const Coord origin(8 * leaf(rng), 8 * leaf(rng), 8 * leaf(rng));
        const detail::LeafAxisSquares sq(centre, origin);
        for (int x = 0; x < 8; ++x)
            for (int y = 0; y < 8; ++y)
                for (int z = 0; z < 8; ++z) {
                    const double a = sq.at(x, y, z), b = detail::squaredDistance(centre, origin + Coord(x, y, z));
                    ASSERT_EQ(std::memcmp(&a, &b, sizeof a), 0) << "centre " << centre << " at " << origin + Coord(x, y, z);
                }
    }
}

// φ(0)'s narrow band is built row by row from runs (sphereRowRun); it must hold exactly the
// voxels, and values, that testing every voxel of the box with the rule gives — for integer and
// half-integer centres, spheres clipped by the volume, and several voxel sizes.
TEST(OuterFront, InitialPhiBandEqualsTheVoxelByVoxelRule) {
    auto like = MaskGrid::create(false);
    struct Case { Vec3d centre; double r; double h; CoordBBox volume; };
    const std::vector<Case> cases{
        {Vec3d(20.0, 21.5, 19.5), 11.3, 0.5, CoordBBox(Coord(0), Coord(40))},
        {Vec3d(3.5, 30.0, 30.0), 17.9, 0.7, CoordBBox(Coord(0), Coord(50, 60, 45))},  // clipped at x = 0
        {Vec3d(10.0, 10.0, 10.0), 2.1, 1.0, CoordBBox(Coord(-5), Coord(30))},
        {Vec3d(15.5, 15.5, 15.5), 25.0, 0.25, CoordBBox(Coord(0), Coord(31))},   // the volume's corners only
        {Vec3d(15.5, 15.5, 15.5), 40.0, 0.5, CoordBBox(Coord(0), Coord(31))},    // no band: all inside
    };
    for (const Case& c : cases) {
        const InitialSphere sphere{c.centre, c.r};
        const PhiGrid::Ptr phi = detail::initialPhiGrid(*like, sphere, c.h, c.volume);
        const float band = float(3.0 * c.h);
        auto acc = phi->getConstAccessor();
        std::size_t expected = 0;
        for (auto it = c.volume.begin(); it; ++it) {
            const Coord p = *it;
            const float v = detail::initialPhi(sphere.centre, sphere.radiusVoxels, c.h, p);
            if (std::abs(v) < band) {
                ++expected;
                ASSERT_TRUE(acc.isValueOn(p)) << p << " r " << c.r;
                ASSERT_EQ(acc.getValue(p), v) << p;
            } else {
                ASSERT_FALSE(acc.isValueOn(p)) << p << " r " << c.r;
                ASSERT_EQ(acc.getValue(p) < 0.0f, v < 0.0f) << p << ": the flood fill's sign";
            }
        }
        EXPECT_EQ(phi->activeVoxelCount(), expected);
        EXPECT_EQ(expected > 0u, c.r < 30.0) << "the cases: a band in the volume, but for the last";
    }
}

// The runs themselves: for random rows, spheres and both kinds of limit, sphereRowRun keeps
// exactly the z the rule keeps (a contiguous run; nothing outside it).
TEST(OuterFront, SphereRowRunsAreExactlyTheRulesRuns) {
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int i = 0; i < 4000; ++i) {
        const Vec3d centre(std::round(40.0 * u(rng)) * 0.5, std::round(40.0 * u(rng)) * 0.5, std::round(40.0 * u(rng)) * 0.5);
        const double r = 1.0 + 20.0 * std::abs(u(rng)), h = 0.25 + std::abs(u(rng));
        const float limit = float(h * 4.0 * u(rng));
        const int x = int(std::lround(centre[0] + 25.0 * u(rng))), y = int(std::lround(centre[1] + 25.0 * u(rng)));
        const int zmin = -30 + int(10 * u(rng)), zmax = 30 + int(10 * u(rng));
        const bool strict = i % 2 == 0;
        const auto below = [&](float v) { return strict ? v < limit : v <= limit; };
        const detail::ZRun run = detail::sphereRowRun(centre, r, h, x, y, zmin, zmax, r + double(limit) / h + 1.0, below);
        for (int z = zmin; z <= zmax; ++z) {
            const bool want = below(detail::initialPhi(centre, r, h, Coord(x, y, z)));
            ASSERT_EQ(want, !run.empty() && z >= run.lo && z <= run.hi) << "case " << i << " z " << z;
        }
    }
}

// The cone shortcut of Ŵ: whenever alignedForAll() answers, every normal of the set must give
// that answer in detail::aligned() — for tight and wide clusters, α near ±1 and 0.5, normals
// exactly at the alignment threshold, and cones merged from parts.
TEST(OuterFront, NormalConeVerdictsAgreeWithTheFloatTestForEveryMember) {
    std::mt19937 rng(3);
    std::normal_distribution<double> g(0.0, 1.0);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const auto unit = [&](const Vec3d& v) { const Vec3d n = v / v.length(); return Vec3f(float(n[0]), float(n[1]), float(n[2])); };
    int decided = 0, checked = 0;
    for (int trial = 0; trial < 3000; ++trial) {
        const Vec3d axis(g(rng), g(rng), g(rng));
        const double spread = trial % 3 == 0 ? 0.05 : (trial % 3 == 1 ? 0.3 : 1.0);
        Vec3f normals[512];
        detail::Bits parts[2] = {};
        for (int i = 0; i < 512; ++i) normals[i] = unit(axis / axis.length() + Vec3d(g(rng), g(rng), g(rng)) * spread);
        for (int i = 0; i < 80; ++i) {
            const int idx = int(u(rng) * 511.999);
            parts[i % 2].w[idx >> 6] |= std::uint64_t(1) << (idx & 63);
        }
        const detail::NormalCone a = detail::coneOf(normals, parts[0]), b = detail::coneOf(normals, parts[1]);
        const detail::NormalCone* both[2] = {&a, &b};
        const detail::NormalCone merged = detail::mergeCones(both, 2);
        const float alpha = trial % 4 == 0 ? 0.5f : float(2.0 * u(rng) - 1.0);
        const double acosAlpha = std::acos(double(alpha));
        for (int j = 0; j < 20; ++j) {
            // p near the cone's edge of alignment half of the time: the hard cases
            Vec3f np = unit(axis / axis.length() + Vec3d(g(rng), g(rng), g(rng)) * (j % 2 ? spread : 2.0));
            for (const detail::NormalCone* cone : {&a, &merged}) {
                const int verdict = detail::alignedForAll(*cone, np, acosAlpha);
                if (verdict == 0) continue;
                ++decided;
                const detail::Bits set = cone == &a ? parts[0]
                                                    : detail::Bits{{parts[0].w[0] | parts[1].w[0], parts[0].w[1] | parts[1].w[1],
                                                                    parts[0].w[2] | parts[1].w[2], parts[0].w[3] | parts[1].w[3],
                                                                    parts[0].w[4] | parts[1].w[4], parts[0].w[5] | parts[1].w[5],
                                                                    parts[0].w[6] | parts[1].w[6], parts[0].w[7] | parts[1].w[7]}};
                for (int x = 0; x < 8; ++x)
                    for (std::uint64_t w = set.w[x]; w; w &= w - 1) {
                        const Vec3f& q = normals[(x << 6) | __builtin_ctzll(w)];
                        ++checked;
                        ASSERT_EQ(detail::aligned(q, np, alpha), verdict > 0)
                            << "trial " << trial << " alpha " << alpha << " dot " << q.dot(np);
                    }
            }
        }
    }
    EXPECT_GT(decided, 10000) << "the shortcut should decide often on such clusters";
    EXPECT_GT(checked, 100000);
    // A zero normal in the set (no gradient) gives no cone: no verdict.
    Vec3f normals[512];
    for (auto& n : normals) n = Vec3f(0.0f, 0.0f, 1.0f);
    normals[5] = Vec3f(0.0f);
    detail::Bits set{};
    set.w[0] = 0xff;
    EXPECT_EQ(detail::alignedForAll(detail::coneOf(normals, set), Vec3f(0.0f, 0.0f, 1.0f), std::acos(0.5)), 0);
    set.w[0] = 0xdf;  // without it: all aligned
    EXPECT_EQ(detail::alignedForAll(detail::coneOf(normals, set), Vec3f(0.0f, 0.0f, 1.0f), std::acos(0.5)), 1);
}

// The leak check's ray test stops as soon as the remaining rays cannot change its verdict; it
// must give the verdict of counting every ray (the same ray march, rayIsOpen, for each), also
// for points whose open rays are just below and just at the threshold (5 and 6 of 28 or 26
// rays: the threshold is 5.6 and 5.2).
TEST(FrontLeaks, RayTestStoppingEarlyGivesTheFullCountsVerdict) {
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const CoordBBox box(Coord(-12), Coord(12));
    const double reach = 10.0;
    std::map<int, int> seen[2];  // open-ray counts met: [0] the hemisphere, [1] the 26 directions
    for (int trial = 0; trial < 300; ++trial) {
        DenseMask solid(box);
        const double density = 0.3 * u(rng);  // from open space to mostly blocked
        for (int x = box.min().x(); x <= box.max().x(); ++x)
            for (int y = box.min().y(); y <= box.max().y(); ++y)
                for (int z = box.min().z(); z <= box.max().z(); ++z)
                    if (u(rng) < density) solid.set(Coord(x, y, z));
        Vec3d axis(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
        axis.normalize();
        const Vec3d p(2.0 * u(rng) - 1.0, 2.0 * u(rng) - 1.0, 2.0 * u(rng) - 1.0);
        for (int set = 0; set < 2; ++set) {
            const std::vector<Vec3d> dirs = set == 0 ? detail::hemisphere(axis) : detail::unitNeighbours26();
            const double first = set == 0 ? 1.5 : 1.0;
            int open = 0;  // every ray
            for (const Vec3d& d : dirs) open += detail::rayIsOpen(solid, box, p, d, first, reach);
            const bool enclosed = double(open) < detail::kEscapeFraction * double(dirs.size());
            ASSERT_EQ(detail::enclosedByRays(solid, box, p, dirs, first, reach), enclosed)
                << "trial " << trial << ", " << dirs.size() << " rays, " << open << " open";
            ++seen[set][open];
        }
    }
    for (int set = 0; set < 2; ++set) {
        EXPECT_GT(seen[set][5], 0) << "no point with 5 open rays: the threshold was not exercised";
        EXPECT_GT(seen[set][6], 0) << "no point with 6 open rays: the threshold was not exercised";
    }
    EXPECT_EQ(detail::hemisphere(Vec3d(0, 0, 1)).size(), 28u);
    // A ray: blocked by a solid voxel on its way, open past it or when it leaves the box.
    DenseMask wall(box);
    wall.set(Coord(0, 0, 5));
    EXPECT_FALSE(detail::rayIsOpen(wall, box, Vec3d(0.0), Vec3d(0, 0, 1), 1.0, reach));
    EXPECT_TRUE(detail::rayIsOpen(wall, box, Vec3d(0.0), Vec3d(0, 0, 1), 1.0, 4.0));  // stops short of it
    EXPECT_TRUE(detail::rayIsOpen(wall, box, Vec3d(0.0), Vec3d(0, 0, -1), 1.0, reach));
    // No rays: nothing is open, but 0 < 0.2 · 0 is false, as the full count says: not enclosed.
    EXPECT_FALSE(detail::enclosedByRays(DenseMask(box), box, Vec3d(0.0), {}, 1.0, reach));
}
