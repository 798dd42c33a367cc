// SPDX-License-Identifier: Apache-2.0
#include "engine/core/errors.h"
#include "engine/core/volume_info.h"
#include "engine/io/ct_writer.h"
#include "engine/meshing/mesh_quality.h"
#include "engine/pipeline/pipeline.h"
#include "tests/support/surface_truth.h"
#include "tests/support/test_support.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>

using namespace engine;

namespace {

struct Extracted {
    PhantomParams params;
    std::unique_ptr<Phantom> phantom;
    VolumeStages volume;
    CutResult cut;
    FrontStageResult front;
    OuterSurfaceResult surface;
    double h = 1.0;  // output voxel size
};

Extracted extract(PhantomParams p, const std::string& viaFile = "", std::optional<SmoothingParams> smooth = {},
                  bool flushPatches = true, HoleFillingParams::Trim trim = HoleFillingParams::Trim::Planes) {
    Extracted e;
    e.params = p;
    e.phantom = std::make_unique<Phantom>(p);
    const float rho0 = testing_support::suggestedThreshold(p);
    VolumeJob job;
    job.threshold.boneThreshold = rho0;
    StageLog log;
    testing_support::TempDir dir;
    if (!viaFile.empty()) {
        job.ctPath = dir.file(viaFile);
        writeCtVolume(job.ctPath, formatFromPath(job.ctPath), *e.phantom);
        e.volume = runVolumeStages(job, log, Progress::none());
    } else {
        CtLoadParams load;
        load.boneBandThreshold = rho0;
        e.volume.ct = testing_support::loadPhantom(*e.phantom, load);
        e.volume.chi = threshold(*e.volume.ct, job.threshold);
        e.volume.boundary = boundaryPoints(*e.volume.chi);
    }
    e.h = uniformVoxelSize(*e.volume.ct, "test");
    CuttingParams c;
    c.holeDiameterMm = p.suggestedHoleDiameterMm;
    e.cut = runCut(e.volume, p.pickStartMm, p.pickEndMm, c, log, Progress::none());
    OuterFrontParams fp;
    fp.holeDiameterMm = c.holeDiameterMm;
    e.front = runOuterFront(e.volume, e.cut, fp, FrontEngine::Sparse, log, Progress::none());
    HoleFillingParams hp;
    hp.boneThreshold = rho0;
    hp.holeDiameterMm = c.holeDiameterMm;
    hp.flushPatches = flushPatches;
    hp.trim = trim;
    e.surface = runOuterSurface(e.volume, e.cut, e.front, hp, smooth, log, Progress::none());
    return e;
}

PhantomParams bone(double spacing = 0.7, int n = 80) {
    return testing_support::presetParams("long-bone", n, n, n * 6 / 5, Vec3d(spacing));
}

using testing_support::WallStats;

WallStats wallStats(const Extracted& e) { return testing_support::wallStats(e.surface.surface.mesh, *e.phantom, e.h); }

void expectCloseToTheOuterWall(const Extracted& e) {
    ASSERT_FALSE(e.surface.surface.mesh.triangles.empty());
    const WallStats s = wallStats(e);
    EXPECT_LE(s.mean, 0.25) << "area-weighted mean distance to the true outer wall, voxels";
    EXPECT_LE(s.p99, 0.6) << "99th percentile distance to the true outer wall, voxels";
}

/// Fraction of the true outer wall between the planes (3 mm margins) within one voxel of R.
double coverage(const Extracted& e) {
    return testing_support::wallCoverage(e.surface.surface.mesh, *e.phantom, e.volume.ct->transform(), e.h,
                                         e.params.suggestedHoleDiameterMm);
}

void expectOuterSurfaceOnly(const Extracted& e) {
    const testing_support::StrayVertices s = testing_support::strayVertices(e.surface.surface.mesh, *e.phantom, e.h);
    EXPECT_EQ(s.onCanal, 0u) << "R has vertices on the canal wall";
    EXPECT_EQ(s.onOtherBone, 0u) << "R has vertices on the second bone";
}

void expectOneTube(const Extracted& e) {
    const MeshQuality& q = e.surface.quality;
    EXPECT_EQ(q.components, 1u);
    EXPECT_EQ(q.boundaryLoops, 2u) << "the two cut ends";
    EXPECT_EQ(q.nonManifoldEdges, 0u);
    EXPECT_EQ(q.nonManifoldVertices, 0u);
    EXPECT_EQ(q.misorientedEdges, 0u);
    EXPECT_EQ(q.eulerCharacteristic, 0) << "a tube (annulus) has χ = 0: every foramen is sealed";
}

/// R's boundary as measured here: its vertices' largest distance to the nearer cutting plane (mm)
/// and to the true outer wall (voxels), and the loops' length (mm).
struct BoundaryFit {
    double offPlaneMm = 0.0, offWallVoxels = 0.0, lengthMm = 0.0;
    std::size_t vertices = 0;
};
BoundaryFit boundaryFit(const Extracted& e) {
    BoundaryFit b;
    const Mesh& m = e.surface.surface.mesh;
    const auto& xform = e.volume.ct->transform();
    for (std::uint32_t v : boundaryVertices(m)) {
        const Vec3d x(m.points[v]);
        const Vec3d i = xform.worldToIndex(x);  // planes are in index space
        const double d = std::min(std::abs(e.cut.planeStart.plane.signedDistance(i)),
                                  std::abs(e.cut.planeEnd.plane.signedDistance(i))) * e.h;
        b.offPlaneMm = std::max(b.offPlaneMm, d);
        b.offWallVoxels = std::max(b.offWallVoxels, std::abs(e.phantom->outerWallDistance(x)) / e.h);
        ++b.vertices;
    }
    std::map<std::pair<std::uint32_t, std::uint32_t>, int> uses;
    for (const auto& t : m.triangles)
        for (int k = 0; k < 3; ++k) ++uses[{std::min(t[k], t[(k + 1) % 3]), std::max(t[k], t[(k + 1) % 3])}];
    for (const auto& [edge, n] : uses)
        if (n == 1) b.lengthMm += (Vec3d(m.points[edge.first]) - Vec3d(m.points[edge.second])).length();
    return b;
}

void expectCutByThePlanes(const Extracted& e) {
    const BoundaryFit b = boundaryFit(e);
    ASSERT_GT(b.vertices, 0u);
    EXPECT_LE(b.offPlaneMm, 0.01) << "R's boundary must lie on the cutting planes";
    EXPECT_NEAR(e.surface.boundaryOffPlaneMm, b.offPlaneMm, 1e-9) << "the report's number";
    EXPECT_LE(b.offWallVoxels, 0.5) << "R's boundary must lie on the true outer wall";
}

TEST(OuterSurface, IsOneTubeOnTheOuterWallWithForaminaSealed) {
    const Extracted e = extract(bone());
    expectOuterSurfaceOnly(e);
    expectOneTube(e);
    expectCloseToTheOuterWall(e);
    EXPECT_GE(coverage(e), 0.99);
    EXPECT_GT(e.surface.holes.holePatch->activeVoxelCount(), 0u) << "the foramina should be patched";
}

TEST(OuterSurface, SameFromAnAnisotropicDicomSeries) {
    PhantomParams p = testing_support::presetParams("long-bone", 80, 80, 48, Vec3d(0.7, 0.7, 1.4));
    const Extracted e = extract(p, "series");
    EXPECT_NEAR(e.h, 0.7, 1e-6);
    expectOuterSurfaceOnly(e);
    expectOneTube(e);
    expectCloseToTheOuterWall(e);
    EXPECT_GE(coverage(e), 0.99);
}

TEST(OuterSurface, EndsExactlyOnTheCuttingPlanesAtEveryVoxelSize) {
    // The same bone in millimetres (56 mm across) at three voxel sizes.
    for (double spacing : {0.5, 0.7, 1.0}) {
        SCOPED_TRACE("voxel " + std::to_string(spacing) + " mm");
        const int n = int(std::lround(55.3 / spacing)) + 1;
        const Extracted e = extract(bone(spacing, n));
        expectOuterSurfaceOnly(e);
        expectOneTube(e);
        expectCloseToTheOuterWall(e);
        expectCutByThePlanes(e);
        EXPECT_GE(coverage(e), 0.99);
    }
}

TEST(OuterSurface, EndsExactlyOnTheCuttingPlanesOfAnObliqueAnisotropicDicomSeries) {
    PhantomParams p = testing_support::presetParams("long-bone", 80, 80, 48, Vec3d(0.7, 0.7, 1.4));
    p.obliqueDeg = 20.0;
    const Extracted e = extract(p, "series");
    expectOuterSurfaceOnly(e);
    expectOneTube(e);
    expectCloseToTheOuterWall(e);
    expectCutByThePlanes(e);
}

TEST(OuterSurface, CapTrimmingIsThePapersStaircaseAroundThePlanes) {
    const Extracted planes = extract(bone());
    const Extracted caps = extract(bone(), "", {}, true, HoleFillingParams::Trim::Caps);
    expectOneTube(caps);
    EXPECT_TRUE(std::isnan(caps.surface.boundaryOffPlaneMm)) << "no plane distance is claimed for the caps' edge";
    const BoundaryFit p = boundaryFit(planes), c = boundaryFit(caps);
    EXPECT_GE(c.offPlaneMm, 0.3 * caps.h) << "the caps' edge is a voxel staircase";
    EXPECT_LT(p.lengthMm * 1.05, c.lengthMm) << "a clean cut is shorter than the staircase";
    // Away from the planes both are the same surface: the plane cut only adds what lies in the
    // last voxels before each plane.
    EXPECT_GT(planes.surface.quality.area, caps.surface.quality.area);
    EXPECT_LT(planes.surface.quality.area, 1.05 * caps.surface.quality.area);
}

TEST(OuterSurface, BoundedSmoothingNeverMovesAVertexFartherThanTheBound) {
    SmoothingParams sp;
    sp.maxDisplacementVoxels = 0.25;
    const Extracted plain = extract(bone());
    const Extracted smooth = extract(bone(), "", sp);
    ASSERT_EQ(plain.surface.surface.mesh.points.size(), smooth.surface.surface.mesh.points.size());
    double worst = 0;
    for (std::size_t i = 0; i < plain.surface.surface.mesh.points.size(); ++i)
        worst = std::max(worst, (Vec3d(plain.surface.surface.mesh.points[i]) -
                                 Vec3d(smooth.surface.surface.mesh.points[i])).length());
    EXPECT_LE(worst, 0.25 * plain.h + 1e-4);
    EXPECT_GT(worst, 0.0) << "smoothing should move something";
    ASSERT_TRUE(smooth.surface.smoothing.has_value());
    EXPECT_NEAR(smooth.surface.smoothing->maxDisplacementMm, worst, 1e-4);
    expectOneTube(smooth);  // smoothing keeps the topology
}

TEST(OuterSurface, FlushPatchesLieCloserToTheWallThanThePapersPatches) {
    const PhantomParams p = testing_support::presetParams("long-bone", 80, 80, 48, Vec3d(0.7, 0.7, 1.4));
    const Extracted paper = extract(p, "", {}, false);
    const Extracted flush = extract(p, "", {}, true);
    // The paper's reading alone already seals the foramina and stays off the inner wall.
    expectOuterSurfaceOnly(paper);
    expectOneTube(paper);
    EXPECT_FALSE(paper.surface.holes.patchRemoved);
    ASSERT_TRUE(flush.surface.holes.patchRemoved && flush.surface.holes.patchAdded);
    EXPECT_GT(flush.surface.holes.patchRemoved->activeVoxelCount() + flush.surface.holes.patchAdded->activeVoxelCount(), 0u);
    const WallStats a = wallStats(paper), b = wallStats(flush);
    EXPECT_LT(b.p99, a.p99);
    EXPECT_LE(b.mean, a.mean);
    // Removed: only voxels standing above the true wall (partial-volume voxels whose centre
    // lies up to half a voxel inside it are not bone in the CT); added: only voxels within it.
    const auto& xf = flush.volume.ct->transform();
    for (auto it = flush.surface.holes.patchRemoved->cbeginValueOn(); it; ++it)
        EXPECT_GT(flush.phantom->outerWallDistance(xf.indexToWorld(it.getCoord())), -0.5 * flush.h);
    for (auto it = flush.surface.holes.patchAdded->cbeginValueOn(); it; ++it)
        EXPECT_LT(flush.phantom->outerWallDistance(xf.indexToWorld(it.getCoord())), 0.5 * flush.h);
}

TEST(HoleFilling, OnlyAddsBoneAndKeepsEveryBoneVoxel) {
    const Extracted e = extract(bone());
    auto filled = e.surface.holes.ctFilled->getConstAccessor();
    const float rho0 = testing_support::suggestedThreshold(e.params);
    // ct_filled holds the CT around R (3 voxels beyond the surface layer's box): every bone
    // voxel there is still bone, and it covers the whole layer.
    CoordBBox around = e.surface.holes.surfaceLayer->evalActiveVoxelBoundingBox();
    around.expand(3);
    std::size_t chiAround = 0;
    for (auto it = e.volume.chi->cbeginValueOn(); it; ++it) {
        if (!around.isInside(it.getCoord())) continue;
        ++chiAround;
        ASSERT_GE(filled.getValue(it.getCoord()), rho0);
    }
    for (auto it = e.surface.holes.surfaceLayer->cbeginValueOn(); it; ++it)
        ASSERT_TRUE(filled.isValueOn(it.getCoord())) << it.getCoord();
    // The canal between the caps is solid now: no inner surface left to mesh.
    EXPECT_GT(e.surface.chiFilled->activeVoxelCount(), chiAround);
    HoleFillingParams bad;
    bad.boneThreshold = rho0;
    bad.fillValue = rho0 - 1.0f;
    StageLog log;
    EXPECT_THROW(runOuterSurface(e.volume, e.cut, e.front, bad, {}, log, Progress::none()), InvalidInput);
}

}  // namespace
