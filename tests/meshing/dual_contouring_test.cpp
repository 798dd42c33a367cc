// SPDX-License-Identifier: Apache-2.0
#include "engine/core/volume_info.h"
#include "engine/meshing/dual_contouring.h"
#include "engine/meshing/mesh_quality.h"
#include "engine/meshing/self_intersections.h"
#include "engine/volume/bone_mask.h"
#include "tests/support/mesh_checks.h"
#include "tests/support/test_support.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <functional>
#include <set>

using namespace engine;

namespace {

struct Meshed {
    PhantomParams params;
    CtGrid::Ptr ct;
    ChiGrid::Ptr chi;
    SurfaceMesh surface;
    float iso = 0.0f;
};

Meshed meshPhantom(PhantomParams p, const MaskGrid* restrictTo = nullptr) {
    Meshed m;
    m.params = p;
    Phantom phantom(p);
    m.iso = testing_support::suggestedThreshold(p);
    CtLoadParams load;
    load.boneBandThreshold = m.iso;
    m.ct = testing_support::loadPhantom(phantom, load);
    ThresholdParams t;
    t.boneThreshold = m.iso;
    m.chi = threshold(*m.ct, t);
    DualContouringParams dc;
    dc.isoValue = m.iso;
    m.surface = dualContour(*m.ct, *m.chi, dc, restrictTo);
    return m;
}

PhantomParams smoothSphere(double spacing = 0.5) {
    PhantomParams p = testing_support::presetParams("sphere", 40, 40, 40, Vec3d(spacing));
    p.noiseHu = 0.0;
    p.hasBead = false;
    return p;
}

TEST(DualContouring, SphereIsAClosedOrientedManifoldWithEulerCharacteristicTwo) {
    const Meshed m = meshPhantom(smoothSphere());
    testing_support::expectClosedOrientedManifold(m.surface.mesh);
    const MeshQuality q = analyzeMesh(m.surface.mesh);
    EXPECT_EQ(q.components, 1u);
    EXPECT_EQ(q.eulerCharacteristic, 2);
    const double r = m.params.spheres[0].radiusMm;
    EXPECT_NEAR(q.signedVolume / (4.0 / 3.0 * M_PI * r * r * r), 1.0, 0.01);
}

TEST(DualContouring, HollowSphereHasTwoSpheres) {
    PhantomParams p = testing_support::presetParams("hollow-sphere", 40, 40, 40, Vec3d(0.5));
    p.hasBead = false;
    const Meshed m = meshPhantom(p);
    testing_support::expectClosedOrientedManifold(m.surface.mesh);
    const MeshQuality q = analyzeMesh(m.surface.mesh);
    EXPECT_EQ(q.components, 2u);
    EXPECT_EQ(q.eulerCharacteristic, 4);
}

TEST(DualContouring, VerticesLieOnTheAnalyticIsoSurface) {
    const Meshed m = meshPhantom(smoothSphere(0.5));
    const Vec3d c = m.params.spheres[0].centreMm;
    const double r = m.params.spheres[0].radiusMm, h = 0.5;
    double worst = 0.0;
    for (const auto& x : m.surface.mesh.points) worst = std::max(worst, std::abs((Vec3d(x) - c).length() - r));
    EXPECT_LT(worst / h, 0.1) << "worst distance " << worst << " mm";
}

TEST(DualContouring, GridTriangleRelationIsExact) {
    PhantomParams p = testing_support::presetParams("long-bone", 48, 44, 40, Vec3d(0.8));
    const Meshed m = meshPhantom(p);
    const auto& rel = m.surface.relation;
    ASSERT_EQ(rel.numTriangles(), m.surface.mesh.triangles.size());
    auto chi = m.chi->getConstAccessor();
    const MaskGrid::Ptr b = boundaryPoints(*m.chi);
    auto bAcc = b->getConstAccessor();
    for (std::size_t t = 0; t < rel.numTriangles(); ++t) {
        const Coord pi = rel.insideVoxel(t);
        const auto& d = kFaceNeighbours[std::size_t(rel.direction(t))];
        const Coord pj = pi.offsetBy(d[0], d[1], d[2]);
        ASSERT_TRUE(bAcc.isValueOn(pi)) << "g(t) is not a boundary point";
        ASSERT_FALSE(chi.isValueOn(pj)) << "the partner across the edge is bone";
        // The triangle's first vertex is the crossing on the segment p_i p_j.
        const Vec3d x = m.ct->transform().worldToIndex(Vec3d(m.surface.mesh.points[m.surface.mesh.triangles[t][0]]));
        const Vec3d along = x - pi.asVec3d();
        const Vec3d dir(d[0], d[1], d[2]);
        EXPECT_NEAR((along - dir * along.dot(dir)).length(), 0.0, 1e-4);  // float points
        EXPECT_GE(along.dot(dir), -1e-4);
        EXPECT_LE(along.dot(dir), 1.0 + 1e-4);
    }
    // g⁻¹: each boundary voxel owns 4 triangles per outside neighbour, found by trianglesOf.
    for (auto it = b->cbeginValueOn(); it; ++it) {
        int outside = 0;
        for (const auto& d : kFaceNeighbours) outside += !chi.isValueOn(it.getCoord().offsetBy(d[0], d[1], d[2]));
        const auto tris = rel.trianglesOf(it.getCoord());
        ASSERT_EQ(int(tris.size()), 4 * outside);
        for (auto t : tris) ASSERT_EQ(rel.insideVoxel(t), it.getCoord());
    }
}

TEST(DualContouring, NoisyLongBoneIsClosedAndManifold) {
    PhantomParams p = testing_support::presetParams("long-bone", 64, 60, 56, Vec3d(0.7));
    p.noiseHu = 60.0;
    const Meshed m = meshPhantom(p);
    testing_support::expectClosedOrientedManifold(m.surface.mesh);
}

TEST(DualContouring, ClosedWhereBoneLeavesTheVolume) {
    PhantomParams p = smoothSphere();
    p.spheres[0].centreMm = Vec3d(8.0, 0.0, 9.0);  // sticks out of two faces
    const Meshed m = meshPhantom(p);
    testing_support::expectClosedOrientedManifold(m.surface.mesh);
    EXPECT_EQ(analyzeMesh(m.surface.mesh).eulerCharacteristic, 2);
}

TEST(DualContouring, LeftHandedTransformStaysOutward) {
    PhantomParams p = smoothSphere(0.8);
    Phantom phantom(p);
    CtGrid::Ptr ct = testing_support::loadPhantom(phantom);
    openvdb::Mat4d m = openvdb::Mat4d::identity();
    m(0, 0) = -0.8;
    m(1, 1) = 0.8;
    m(2, 2) = 0.8;
    ct->setTransform(openvdb::math::Transform::createLinearTransform(m));
    ASSERT_TRUE(isLeftHanded(ct->transform()));
    ThresholdParams t;
    t.boneThreshold = 775.0f;
    const ChiGrid::Ptr chi = threshold(*ct, t);
    DualContouringParams dc;
    dc.isoValue = 775.0f;
    const SurfaceMesh s = dualContour(*ct, *chi, dc);
    testing_support::expectClosedOrientedManifold(s.mesh);
}

TEST(DualContouring, RestrictedMeshIsASubsetOfTheFullMesh) {
    PhantomParams p = testing_support::presetParams("long-bone", 48, 44, 40, Vec3d(0.8));
    const Meshed full = meshPhantom(p);
    auto half = MaskGrid::create(false);
    for (auto it = full.chi->cbeginValueOn(); it; ++it)
        if (it.getCoord().z() < 20) half->tree().setValueOn(it.getCoord(), true);
    const Meshed part = meshPhantom(p, half.get());
    const auto key = [](const Mesh& mesh, std::size_t t) {
        std::array<std::array<double, 3>, 3> k;
        for (int v = 0; v < 3; ++v)
            for (int c = 0; c < 3; ++c) k[v][c] = mesh.points[mesh.triangles[t][v]][c];
        return k;
    };
    std::set<std::array<std::array<double, 3>, 3>> all;
    for (std::size_t t = 0; t < full.surface.mesh.triangles.size(); ++t) all.insert(key(full.surface.mesh, t));
    ASSERT_GT(part.surface.mesh.triangles.size(), 0u);
    ASSERT_LT(part.surface.mesh.triangles.size(), full.surface.mesh.triangles.size());
    for (std::size_t t = 0; t < part.surface.mesh.triangles.size(); ++t) {
        ASSERT_TRUE(all.count(key(part.surface.mesh, t)));
        ASSERT_LT(part.surface.relation.insideVoxel(t).z(), 20);
    }
    // No vertex without a triangle.
    EXPECT_EQ(analyzeMesh(part.surface.mesh).vertices, part.surface.mesh.points.size());
}

TEST(DualContouring, SameMeshWithOneAndTwoThreads) {
    PhantomParams p = testing_support::presetParams("long-bone", 56, 52, 48, Vec3d(0.7));
    Meshed one, two;
    {
        testing_support::ThreadLimit limit(1);
        one = meshPhantom(p);
    }
    {
        testing_support::ThreadLimit limit(2);
        two = meshPhantom(p);
    }
    ASSERT_EQ(one.surface.mesh.points.size(), two.surface.mesh.points.size());
    ASSERT_EQ(one.surface.mesh.triangles.size(), two.surface.mesh.triangles.size());
    for (std::size_t i = 0; i < one.surface.mesh.points.size(); ++i)
        ASSERT_EQ(one.surface.mesh.points[i], two.surface.mesh.points[i]);
    for (std::size_t i = 0; i < one.surface.mesh.triangles.size(); ++i)
        ASSERT_EQ(one.surface.mesh.triangles[i], two.surface.mesh.triangles[i]);
}

}  // namespace

namespace {
/// Heavy noise makes ambiguous (checkerboard) faces common: the mesh must stay manifold.
class NoisyManifold : public ::testing::TestWithParam<int> {};
TEST_P(NoisyManifold, AmbiguousFacesKeepTheMeshManifold) {
    PhantomParams p = testing_support::presetParams("long-bone", 40, 40, 32, Vec3d(0.8));
    p.noiseHu = 350.0;
    p.seed = std::uint64_t(GetParam());
    const Meshed m = meshPhantom(p);
    testing_support::expectClosedOrientedManifold(m.surface.mesh);
}
INSTANTIATE_TEST_SUITE_P(Seeds, NoisyManifold, ::testing::Values(1, 2, 3, 4));
}  // namespace

namespace {

/// A CT grid of 0.5 mm voxels (origin 100 mm away, so single precision matters) whose voxel
/// (i, j, k) in [0, n)³ holds value(i, j, k); soft tissue elsewhere.
template <typename Value>
CtGrid::Ptr hostileVolume(int n, const Value& value) {
    auto ct = CtGrid::create(-1000.0f);
    ct->setTransform(openvdb::math::Transform::createLinearTransform(0.5));
    ct->transform().postTranslate(Vec3d(100.0, -80.0, 120.0));
    ct->setName("ct");
    setVolumeIndexBox(*ct, CoordBBox(Coord(0), Coord(n - 1)));
    auto acc = ct->getAccessor();
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j)
            for (int k = 0; k < n; ++k) acc.setValue(Coord(i, j, k), value(i, j, k));
    return ct;
}

/// Every crossed (bone, not bone) 6-neighbour pair of χ, for g: four triangles each.
std::size_t crossedEdges(const ChiGrid& chi) {
    std::size_t n = 0;
    auto acc = chi.getConstAccessor();
    for (auto it = chi.cbeginValueOn(); it; ++it)
        for (const auto& d : kFaceNeighbours)
            n += !acc.isValueOn(it.getCoord() + Coord(d[0], d[1], d[2]));
    return n;
}

struct Hostile {
    const char* name;
    int n;
    std::function<float(int, int, int)> value;
};

void PrintTo(const Hostile& h, std::ostream* os) { *os << h.name; }

class HostileVolumes : public ::testing::TestWithParam<Hostile> {};

TEST_P(HostileVolumes, MeshAsWrittenIsAClosedManifoldWithoutCoincidentVerticesOrZeroAreaTriangles) {
    const float rho0 = 300.0f;
    const CtGrid::Ptr ct = hostileVolume(GetParam().n, GetParam().value);
    ThresholdParams t;
    t.boneThreshold = rho0;
    const ChiGrid::Ptr chi = threshold(*ct, t);
    ASSERT_FALSE(chi->empty());
    DualContouringParams dc;
    dc.isoValue = rho0;
    const SurfaceMesh s = dualContour(*ct, *chi, dc);
    // g: four triangles per crossed edge, each owned by its bone voxel.
    EXPECT_EQ(s.relation.numTriangles(), 4 * crossedEdges(*chi));
    EXPECT_EQ(s.mesh.triangles.size(), s.relation.numTriangles());
    auto chiAcc = chi->getConstAccessor();
    for (std::size_t i = 0; i < s.relation.numTriangles(); i += 97) EXPECT_TRUE(chiAcc.isValueOn(s.relation.insideVoxel(i)));
    // As every STL reader sees it: vertices at equal single-precision positions joined.
    const MeshQuality q = analyzeMesh(s.mesh);
    EXPECT_EQ(q.coincidentVertices, 0u) << "vertices at one position";
    testing_support::expectManifoldAsWritten(q);
    EXPECT_EQ(q.boundaryEdges, 0u) << "the volume's edge counts as air: every surface closes";
    EXPECT_EQ(countMeshSelfIntersections(s.mesh), 0u) << "triangles meeting other than in a shared vertex or edge";
    EXPECT_GT(q.signedVolume, 0.0);
}

std::uint64_t hashOf(int i, int j, int k) {
    std::uint64_t x = std::uint64_t(i) * 0x9e3779b97f4a7c15ULL ^ std::uint64_t(j) * 0xbf58476d1ce4e5b9ULL ^
                      std::uint64_t(k) * 0x94d049bb133111ebULL;
    x ^= x >> 31;
    x *= 0xd6e8feb86659fd93ULL;
    return x ^ (x >> 32);
}

INSTANTIATE_TEST_SUITE_P(
    DualContouring, HostileVolumes,
    ::testing::Values(
        // Integer HU around ρ0: a third of the voxels exactly at the threshold.
        Hostile{"integer_values_at_the_threshold", 14, [](int i, int j, int k) { return float(299 + int(hashOf(i, j, k) % 3)); }},
        // A plateau exactly at ρ0 in soft tissue.
        Hostile{"plateau_at_the_threshold", 12,
                [](int i, int j, int k) { return (i > 2 && i < 9 && j > 2 && j < 10 && k > 1 && k < 8) ? 300.0f : 40.0f; }},
        // A checkerboard of ρ0 and below: bone voxels meeting at edges and corners only.
        Hostile{"checkerboard", 10, [](int i, int j, int k) { return (i + j + k) % 2 ? 300.0f : 299.0f; }},
        // Single voxels at ρ0.
        Hostile{"single_voxels", 12,
                [](int i, int j, int k) { return (i % 4 == 1 && j % 4 == 1 && k % 4 == 1) ? 300.0f : 0.0f; }},
        // A plate one voxel thick at ρ0, and a rod.
        Hostile{"thin_plate_and_rod", 12,
                [](int i, int j, int k) { return (k == 5 || (i == 2 && j == 9)) ? 300.0f : -100.0f; }},
        // Random int16 blocks of 2×2×2 voxels.
        Hostile{"random_int16_blocks", 16,
                [](int i, int j, int k) { return float(int(hashOf(i / 2, j / 2, k / 2) % 65536) - 32768) / 64.0f + 300.0f; }}),
    [](const ::testing::TestParamInfo<Hostile>& i) { return std::string(i.param.name); });

TEST(MeshQuality, VerticesAtOnePositionAreJoinedAsAReaderWouldJoinThem) {
    // Two triangles sharing an edge, written with the shared vertices duplicated: as written
    // (STL) one manifold strip with four vertices; and a fan whose centre is written three times.
    Mesh m;
    m.points = {Vec3f(0, 0, 0), Vec3f(1, 0, 0), Vec3f(0, 1, 0), Vec3f(1, 0, 0), Vec3f(1, 1, 0), Vec3f(0, 1, 0)};
    m.triangles = {openvdb::Vec3I(0, 1, 2), openvdb::Vec3I(3, 4, 5)};
    const MeshQuality q = analyzeMesh(m);
    EXPECT_EQ(q.coincidentVertices, 2u);
    EXPECT_EQ(q.vertices, 4u);
    EXPECT_EQ(q.edges, 5u);
    EXPECT_EQ(q.boundaryLoops, 1u);
    EXPECT_EQ(q.nonManifoldEdges, 0u);
    // Six vertices of one point around a crossing (what ρ = ρ0 gave): as written, degenerate.
    Mesh d;
    d.points = {Vec3f(0, 0, 0), Vec3f(0, 0, 0), Vec3f(1, 0, 0)};
    d.triangles = {openvdb::Vec3I(0, 1, 2)};
    const MeshQuality qd = analyzeMesh(d);
    EXPECT_EQ(qd.coincidentVertices, 1u);
    EXPECT_EQ(qd.degenerateTriangles, 1u);
}

}  // namespace
