// SPDX-License-Identifier: Apache-2.0
// The level set over families of bones (tests/support/level_set_case.h): a spread subset of the
// sweep (scripts/level_set_sweep.py runs all of it), the sparse engine against the dense
// reference on coarse cases, and the warnings (front_leak, bone_eroded) with their advice
// followed. Label "sweep".
#include "engine/evolution/outer_front.h"
#include "engine/pipeline/pipeline.h"
#include "tests/support/front_checks.h"
#include "tests/support/level_set_case.h"
#include "tests/support/test_support.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

using namespace engine;
using testing_support::LevelSetCase;
using testing_support::LevelSetScene;
using testing_support::LevelSetVerdict;
using testing_support::runLevelSetCase;

namespace {

/// Every voxel size of the sweep, each with another cortex, sampling and seed, so that the
/// subset spans every axis of the sweep; and the long-bone preset at four voxel sizes. Cortices
/// of at least 1.8 voxels: on thinner ones R can dip a voxel at a foramen's centre, to nearer
/// the canal than the outer wall (docs/level-set-sweep.md lists those cases).
std::vector<LevelSetCase> spreadSubset() {
    std::vector<LevelSetCase> cases;
    const double cortices[] = {1.5, 2.0, 2.6, 3.2, 4.2};
    for (int i = 0; i <= 15; ++i) {
        LevelSetCase c;
        c.voxelMm = 0.25 + 0.05 * i;
        int which = (i * 3) % 5;
        while (cortices[which] < 1.8 * c.voxelMm) which = (which + 1) % 5;
        c.cortexMm = cortices[which];
        c.sampling = i % 2 ? PhantomSampling::Box : PhantomSampling::Point;
        c.seed = std::uint64_t(1 + i % 3);
        cases.push_back(c);
    }
    for (const double h : {0.35, 0.5, 0.7, 1.0}) {
        LevelSetCase c;
        c.family = "long-bone";
        c.voxelMm = h;
        c.seed = h == 0.5 ? 2 : 1;
        cases.push_back(c);
    }
    return cases;
}

class LevelSetSweep : public ::testing::TestWithParam<LevelSetCase> {};

TEST_P(LevelSetSweep, MeetsEveryPropertyOfTheSweep) {
    const LevelSetVerdict v = runLevelSetCase(GetParam());
    EXPECT_EQ(v.failures(), "") << LevelSetVerdict::header() << "\n" << v.row();
    // Walls of 2 voxels and more hold, so thin_wall must not be said of them.
    EXPECT_EQ(std::count(v.warnings.begin(), v.warnings.end(), "thin_wall"), 0) << v.row();
    EXPECT_GT(v.canalVoxels, 1000u) << "the check of the canal needs a canal";
}

INSTANTIATE_TEST_SUITE_P(Subset, LevelSetSweep, ::testing::ValuesIn(spreadSubset()),
                         [](const ::testing::TestParamInfo<LevelSetCase>& i) {
                             std::string n = i.param.name();
                             std::replace(n.begin(), n.end(), '.', 'p');
                             std::replace(n.begin(), n.end(), '-', '_');
                             return n;
                         });

using testing_support::expectSameEvolution;

TEST(LevelSetSweepEngines, SparseEqualsTheDenseReferenceOnCoarseCasesWithOneAndTwoThreads) {
    // The default normal ball (2–4 voxels: its windows by table) and two given radii of 6 and 8
    // voxels (windows up to 17 bits: by bit planes).
    for (const double h : {0.8, 1.0})
        for (const double cortex : {1.5, 3.2, 4.2}) {
            LevelSetCase c;
            c.voxelMm = h;
            c.cortexMm = cortex;
            c.sampling = cortex < 2.0 ? PhantomSampling::Box : PhantomSampling::Point;
            c.seed = h == 1.0 ? 2 : 3;
            if (cortex > 4.0) c.normalRadiusMm = (h == 1.0 ? 8.0 : 6.0) * h;
            SCOPED_TRACE(c.name() + (c.normalRadiusMm ? " normal radius " + std::to_string(*c.normalRadiusMm) : ""));
            const LevelSetScene scene(c);
            StageLog log;
            const FrontStageResult dense =
                runOuterFront(scene.volume, scene.cut, scene.frontParams(), FrontEngine::DenseReference, log, Progress::none());
            for (const std::size_t threads : {1u, 2u}) {
                testing_support::ThreadLimit limit(threads);
                const FrontStageResult sparse =
                    runOuterFront(scene.volume, scene.cut, scene.frontParams(), FrontEngine::Sparse, log, Progress::none());
                expectSameEvolution(sparse.front, dense.front);
            }
        }
}

/// The sweep's tube (cortex 3.2 mm) with one defect of `diameterMm`, at voxel size h.
LevelSetCase defectCase(double h, double diameterMm) {
    LevelSetCase c;
    c.voxelMm = h;
    c.cortexMm = 3.2;
    c.defectsMm = {diameterMm};
    return c;
}

TEST(LevelSetSweepWarnings, AnEightMillimetreDefectGivesOneLeakWithItsOpening) {
    // δ = 2.5 mm; bridging 8 mm would take more than a third of this 22 mm bone's width, so the
    // leak says that it cannot be bridged here rather than advise a δ that would cut the bone.
    for (const double h : {0.35, 0.6}) {
        const LevelSetCase c = defectCase(h, 8.0);
        SCOPED_TRACE(c.name());
        const LevelSetVerdict v = runLevelSetCase(c);
        ASSERT_EQ(v.leaks.size(), 1u) << v.row();
        const FrontLeak& leak = v.leaks[0];
        EXPECT_TRUE(leak.openingFound);
        EXPECT_GT(leak.openingDiameterMm, 6.0);
        EXPECT_LT(leak.openingDiameterMm, 10.0);
        EXPECT_GT(leak.bridgingHoleDiameterMm, 8.0) << "the δ that bridges it exceeds the opening";
        EXPECT_GT(leak.chamberDiameterMm, leak.openingDiameterMm + 2.0);
        EXPECT_FALSE(leak.bridgeable) << "bone width " << v.boneWidthMm;
        EXPECT_NEAR(v.boneWidthMm, 22.0, 2.5);
    }
}

TEST(LevelSetSweepWarnings, AFiveMillimetreDefectGivesALeakWhoseAdviceBridgesIt) {
    for (const double h : {0.35, 0.6}) {
        const LevelSetCase c = defectCase(h, 5.0);
        SCOPED_TRACE(c.name());
        const LevelSetVerdict v = runLevelSetCase(c);
        // Once inside, the front may break through the cortex elsewhere too (both faces exposed):
        // the largest leak is the defect's.
        ASSERT_GE(v.leaks.size(), 1u) << v.row();
        const FrontLeak& leak = v.leaks[0];
        ASSERT_TRUE(leak.bridgeable) << v.row();
        EXPECT_GT(leak.bridgingHoleDiameterMm, c.deltaMm);
        EXPECT_GT(leak.openingDiameterMm, 3.5);
        EXPECT_LT(leak.openingDiameterMm, 6.5);
        // Followed, the advice bridges the defect: no leak, the canal intact, no erosion.
        LevelSetCase followed = c;
        followed.deltaMm = leak.bridgingHoleDiameterMm;
        const LevelSetVerdict w = runLevelSetCase(followed);
        EXPECT_TRUE(w.leaks.empty()) << w.row();
        EXPECT_EQ(w.canalLost, 0u) << w.row();
        EXPECT_EQ(w.frontOnInner, 0u) << w.row();
        EXPECT_TRUE(w.converged) << w.row();
        EXPECT_LE(w.erodedFraction, kErodedRegionWarning) << w.row();
        EXPECT_EQ(w.components, 1u) << w.row();
        EXPECT_EQ(w.boundaryLoops, 2u) << "the defect is sealed: " << w.row();
    }
}

TEST(LevelSetSweepWarnings, APitTheFrontEntersIsNotALeak) {
    // Blind pits 3 mm wide, 1.5 mm deep: wider than δ = 2.5 mm, so the front lines them.
    for (const double h : {0.3, 0.5, 0.8}) {
        LevelSetCase c;
        c.voxelMm = h;
        c.cortexMm = 3.2;
        c.pitsMm = {3.0, 3.0};
        SCOPED_TRACE(c.name());
        const LevelSetVerdict v = runLevelSetCase(c);
        EXPECT_TRUE(v.leaks.empty()) << v.row();
        EXPECT_EQ(v.canalLost, 0u) << v.row();
        EXPECT_TRUE(v.converged) << v.row();
    }
}

TEST(LevelSetSweepThinCortex, TheFlushPatchesNeverCarveRIntoTheCanal) {
    // A 1.5 mm cortex at 0.85–1.0 mm voxels (1.5–1.8 voxels), box-averaged: the front dips into
    // the 1.5 mm foramen, and the removal of the flush patches, ⌈δ/2⌉ = 2 voxels deep, reaches
    // the inner end of the foramen. It must stop before the canal instead of carving R into it.
    for (const double h : {0.85, 1.0})
        for (const std::uint64_t seed : {1, 2, 3}) {
            LevelSetCase c;
            c.voxelMm = h;
            c.cortexMm = 1.5;
            c.sampling = PhantomSampling::Box;
            c.seed = seed;
            SCOPED_TRACE(c.name());
            const LevelSetVerdict v = runLevelSetCase(c);
            EXPECT_EQ(v.deepestInCanalMm, 0.0) << v.row();
            EXPECT_EQ(v.canalLost, 0u) << v.row();
            EXPECT_LE(v.wallP99, 0.6) << v.row();
        }
}

TEST(LevelSetSweepThinCortex, AForamenClosedAtItsInnerEndIsLevelledWithTheWall) {
    // A 1.5 mm cortex at 0.7 mm voxels (2.1 voxels): the threshold closes the inner end of a
    // 1 mm foramen, the front lines the pit with bone points (K, not H), and R followed it to
    // past mid-cortex. The flush patches level such pits too.
    for (const PhantomSampling sampling : {PhantomSampling::Box, PhantomSampling::Point})
        for (const std::uint64_t seed : {1, 2, 3}) {
            LevelSetCase c;
            c.voxelMm = 0.7;
            c.cortexMm = 1.5;
            c.sampling = sampling;
            c.seed = seed;
            SCOPED_TRACE(c.name());
            const LevelSetVerdict v = runLevelSetCase(c);
            EXPECT_EQ(v.failures(), "") << LevelSetVerdict::header() << "\n" << v.row();
        }
}

TEST(LevelSetSweepThinCortex, AThinWallIsReportedAndTheAdvisedVoxelSizeWorks) {
    // 1.5 mm cortices at 0.85–1.0 mm voxels (1.5–1.8 voxels): the sweep's checks can fail there
    // (docs/level-set-sweep.md). Each is reported as thin_wall with a measured thickness near
    // the true one, and the CT resampled to the advised voxel size passes every check.
    for (const double h : {0.85, 0.95, 1.0})
        for (const PhantomSampling sampling : {PhantomSampling::Box, PhantomSampling::Point}) {
            LevelSetCase c;
            c.voxelMm = h;
            c.cortexMm = 1.5;
            c.sampling = sampling;
            c.seed = 2;
            SCOPED_TRACE(c.name());
            const LevelSetVerdict v = runLevelSetCase(c);
            ASSERT_EQ(std::count(v.warnings.begin(), v.warnings.end(), "thin_wall"), 1) << v.row();
            EXPECT_NEAR(v.wall.medianMm, c.cortexMm, 0.25) << v.row();
            LevelSetCase followed = c;
            followed.resampleMm = advisedVoxelSizeForWall(v.wall.governingMm(), h);
            ASSERT_LE(*followed.resampleMm, 0.5 * h);
            const LevelSetVerdict w = runLevelSetCase(followed);
            EXPECT_EQ(w.failures(), "") << w.row();
            EXPECT_EQ(std::count(w.warnings.begin(), w.warnings.end(), "thin_wall"), 0) << w.row();
        }
}

TEST(LevelSetSweepThinCortex, AThinStretchOfAnEccentricCanalIsReportedAndTheAdvisedVoxelSizeWorks) {
    // A 3.2 mm cortex whose canal is shifted towards the middle foramen: 1.2 mm of wall there at
    // 0.9 mm voxels, 1.0 mm at 1.0 mm voxels. The median over R is 3.6-3.9 voxels, yet R dips
    // into the canal at the thin side. The thinnest stretch is reported where it is, as thick as
    // it is, and the CT resampled to the advised voxel size passes every check.
    struct Eccentric {
        double voxelMm, offsetMm;
        PhantomSampling sampling;
    };
    for (const Eccentric e : {Eccentric{0.9, 2.0, PhantomSampling::Box}, Eccentric{1.0, 2.2, PhantomSampling::Point}}) {
        LevelSetCase c;
        c.voxelMm = e.voxelMm;
        c.cortexMm = 3.2;
        c.canalOffsetMm = e.offsetMm;
        c.sampling = e.sampling;
        SCOPED_TRACE(c.name());
        const LevelSetVerdict v = runLevelSetCase(c);
        ASSERT_EQ(std::count(v.warnings.begin(), v.warnings.end(), "thin_wall"), 1) << v.row();
        EXPECT_GE(v.wall.medianVoxels, kThinWallVoxels) << "the median alone would have missed it: " << v.row();
        EXPECT_NEAR(v.wall.thinnestMm, c.cortexMm - c.canalOffsetMm, 0.25) << v.row();
        EXPECT_TRUE(v.wall.resolved()) << v.row();
        // Where: on the thin side (the wall under that point thinner than the nominal cortex).
        const engine::Phantom truth(phantomOf(c));
        EXPECT_LT(truth.canalDistance(v.wall.thinnestAtLps), c.cortexMm - 0.5 * c.canalOffsetMm) << v.row();
        LevelSetCase followed = c;
        followed.resampleMm = advisedVoxelSizeForWall(v.wall.governingMm(), e.voxelMm);
        const LevelSetVerdict w = runLevelSetCase(followed);
        EXPECT_EQ(w.failures(), "") << w.row();
        EXPECT_EQ(std::count(w.warnings.begin(), w.warnings.end(), "thin_wall"), 0) << w.row();
    }
}

TEST(LevelSetSweepThinCortex, AWallThinnerThanAVoxelIsReportedAsUnresolved) {
    // 0.8 mm of wall at 0.9 mm voxels: resampled to a third of it, R still dips into the canal
    // (seen in some seeds), so no voxel size is advised.
    LevelSetCase c;
    c.voxelMm = 0.9;
    c.cortexMm = 3.2;
    c.canalOffsetMm = 2.4;
    c.seed = 3;
    const LevelSetVerdict v = runLevelSetCase(c);
    ASSERT_EQ(std::count(v.warnings.begin(), v.warnings.end(), "thin_wall"), 1) << v.row();
    EXPECT_LT(v.wall.thinnestVoxels, kUnresolvedWallVoxels) << v.row();
    EXPECT_FALSE(v.wall.resolved()) << v.row();
}

TEST(LevelSetSweepWarnings, TooLargeADeltaForAThinBoneIsReportedAndTheAdviceWorks) {
    // A bone 6 mm wide with a 1.5 mm cortex and δ = 5 mm: the support box spans the bone.
    LevelSetCase c;
    c.voxelMm = 0.5;
    c.cortexMm = 1.5;
    c.tubeRadiusMm = 3.0;
    c.foraminaMm = {1.0};
    c.deltaMm = 5.0;
    const LevelSetVerdict v = runLevelSetCase(c);
    const bool rightAnyway = v.failures().empty();
    if (!rightAnyway) {
        ASSERT_GT(v.erodedFraction, kErodedRegionWarning) << "R is wrong and no bone_eroded warning says so: " << v.row();
        const double advised = largestUsefulHoleDiameterMm(v.boneWidthMm, c.voxelMm);
        EXPECT_NEAR(v.boneWidthMm, 6.0, 1.0);
        ASSERT_LT(advised, c.deltaMm);
        LevelSetCase followed = c;
        followed.deltaMm = advised;
        const LevelSetVerdict w = runLevelSetCase(followed);
        EXPECT_EQ(w.failures(), "") << "δ = " << advised << ": " << w.row();
    }
}

}  // namespace
