// SPDX-License-Identifier: Apache-2.0
// clipToHalfSpaces over a family of closed surfaces and planes: the cut is exact (areas add up,
// boundary on the planes), as connected as the input, and never degenerate.
#include "engine/meshing/plane_clip.h"
#include "tests/support/mesh_checks.h"

#include "engine/core/errors.h"
#include "engine/meshing/mesh_quality.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <random>

using namespace engine;
using openvdb::Vec3d;
using openvdb::Vec3f;

namespace {

/// A closed, outward-oriented icosphere of radius r around c (4^levels × 20 triangles).
Mesh icosphere(double r, const Vec3d& c, int levels) {
    const double t = (1.0 + std::sqrt(5.0)) / 2.0;
    std::vector<Vec3d> p = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                            {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                            {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
    std::vector<openvdb::Vec3I> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                     {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                     {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                     {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
    for (auto& q : p) q.normalize();
    for (int l = 0; l < levels; ++l) {
        std::map<std::pair<unsigned, unsigned>, unsigned> mid;
        const auto middle = [&](unsigned a, unsigned b) {
            const auto key = std::make_pair(std::min(a, b), std::max(a, b));
            auto it = mid.find(key);
            if (it != mid.end()) return it->second;
            Vec3d m = p[a] + p[b];
            m.normalize();
            p.push_back(m);
            return mid[key] = unsigned(p.size() - 1);
        };
        std::vector<openvdb::Vec3I> g;
        for (const auto& tri : f) {
            const unsigned a = middle(tri[0], tri[1]), b = middle(tri[1], tri[2]),
                           c2 = middle(tri[2], tri[0]);
            g.emplace_back(tri[0], a, c2);
            g.emplace_back(tri[1], b, a);
            g.emplace_back(tri[2], c2, b);
            g.emplace_back(a, b, c2);
        }
        f = g;
    }
    Mesh m;
    for (const auto& q : p) m.points.push_back(Vec3f(c + q * r));
    for (const auto& tri : f) m.triangles.push_back(tri);
    return m;
}

HalfSpace halfSpace(const Vec3d& point, Vec3d normal) {
    normal.normalize();
    return HalfSpace{point, normal};
}

Vec3d triangleNormal(const Mesh& m, std::size_t t) {
    const Vec3d a(m.points[m.triangles[t][0]]), b(m.points[m.triangles[t][1]]),
        c(m.points[m.triangles[t][2]]);
    return (b - a).cross(c - a);
}

double area(const Mesh& m) {
    return analyzeMesh(m).area;
}

/// The properties every cut must have.
void expectCleanCut(const Mesh& in, const ClippedMesh& out, const std::vector<HalfSpace>& hs,
                    double snap, const std::string& what) {
    SCOPED_TRACE(what);
    const MeshQuality q = analyzeMesh(out.mesh);
    EXPECT_EQ(q.coincidentVertices, 0u);
    testing_support::expectManifoldAsWritten(q);
    ASSERT_EQ(out.sourceTriangle.size(), out.mesh.triangles.size());
    for (const auto& p : out.mesh.points)
        for (const HalfSpace& h : hs)
            ASSERT_GE(h.signedDistance(Vec3d(p)), -snap) << "a vertex outside a half-space";
    for (std::uint32_t v : boundaryVertices(out.mesh)) {
        double nearest = 1e300;
        for (const HalfSpace& h : hs)
            nearest = std::min(nearest, std::abs(h.signedDistance(Vec3d(out.mesh.points[v]))));
        ASSERT_LE(nearest, 1e-4) << "a boundary vertex off the planes (the input is closed)";
    }
    // Each piece lies in the triangle it was cut from, with its winding.
    for (std::size_t t = 0; t < out.mesh.triangles.size(); ++t) {
        const std::size_t s = out.sourceTriangle[t];
        ASSERT_LT(s, in.triangles.size());
        ASSERT_GT(triangleNormal(out.mesh, t).dot(triangleNormal(in, s)), 0.0);
        Vec3d n = triangleNormal(in, s);
        n.normalize();
        const Vec3d a(in.points[in.triangles[s][0]]);
        for (int k = 0; k < 3; ++k)
            ASSERT_LE(std::abs((Vec3d(out.mesh.points[out.mesh.triangles[t][k]]) - a).dot(n)),
                      2.0 * snap);
    }
}

}  // namespace

TEST(PlaneClip, CutsAreExactAndCleanForAFamilyOfPlanes) {
    const Mesh sphere = icosphere(10.0, Vec3d(3.0, -2.0, 5.0), 4);
    const double whole = area(sphere);
    const double snap = 1e-4;
    std::mt19937 rng(7);
    std::normal_distribution<double> gauss;
    std::uniform_real_distribution<double> offset(-9.0, 9.0);
    for (int c = 0; c < 60; ++c) {
        Vec3d n(gauss(rng), gauss(rng), gauss(rng));
        n.normalize();
        Vec3d point = Vec3d(3.0, -2.0, 5.0) + n * offset(rng);
        // Every third plane goes through a vertex, or passes within a third of the snapping
        // distance of one.
        if (c % 3 == 1) point = Vec3d(sphere.points[std::size_t(c * 37) % sphere.points.size()]);
        if (c % 3 == 2)
            point =
                Vec3d(sphere.points[std::size_t(c * 53) % sphere.points.size()]) + n * (snap / 3.0);
        const std::string what = "case " + std::to_string(c);
        const HalfSpace in = halfSpace(point, n), out = halfSpace(point, -n);
        const ClippedMesh a = clipToHalfSpaces(sphere, {in}, snap),
                          b = clipToHalfSpaces(sphere, {out}, snap);
        expectCleanCut(sphere, a, {in}, snap, what + " (+)");
        expectCleanCut(sphere, b, {out}, snap, what + " (-)");
        // Nothing lost, nothing counted twice: the two sides' areas make the whole.
        EXPECT_NEAR(area(a.mesh) + area(b.mesh), whole, 1e-4 * whole) << what;
        EXPECT_EQ(analyzeMesh(a.mesh).boundaryLoops, 1u)
            << what << ": a sphere cut by a plane through it";
        EXPECT_EQ(analyzeMesh(a.mesh).components, 1u) << what;
    }
}

TEST(PlaneClip, ASlabOfASphereIsABandWithALoopOnEachPlane) {
    const Mesh sphere = icosphere(10.0, Vec3d(0.0), 5);
    for (double tilt : {0.0, 0.3, 0.9}) {
        const Vec3d axis(std::sin(tilt), 0.0, std::cos(tilt));
        const std::vector<HalfSpace> hs = {halfSpace(axis * -4.0, axis),
                                           halfSpace(axis * 6.0, -axis)};
        const ClippedMesh c = clipToHalfSpaces(sphere, hs, 1e-4);
        expectCleanCut(sphere, c, hs, 1e-4, "tilt " + std::to_string(tilt));
        const MeshQuality q = analyzeMesh(c.mesh);
        EXPECT_EQ(q.components, 1u);
        EXPECT_EQ(q.boundaryLoops, 2u);
        EXPECT_EQ(q.eulerCharacteristic, 0) << "an annulus";
        // A spherical zone's area is 2πrH; the polyhedron's is a little less.
        EXPECT_NEAR(q.area, 2.0 * M_PI * 10.0 * 10.0, 0.01 * 2.0 * M_PI * 100.0);
    }
}

TEST(PlaneClip, AMeshInsideIsUnchangedAndOneOutsideIsEmpty) {
    const Mesh sphere = icosphere(2.0, Vec3d(0.0), 2);
    const ClippedMesh inside =
        clipToHalfSpaces(sphere, {halfSpace(Vec3d(0, 0, -5), Vec3d(0, 0, 1))}, 1e-4);
    EXPECT_EQ(inside.mesh.triangles.size(), sphere.triangles.size());
    EXPECT_EQ(inside.mesh.points.size(), sphere.points.size());
    for (std::size_t t = 0; t < inside.sourceTriangle.size(); ++t)
        EXPECT_EQ(inside.sourceTriangle[t], t);
    const ClippedMesh outside =
        clipToHalfSpaces(sphere, {halfSpace(Vec3d(0, 0, 5), Vec3d(0, 0, 1))}, 1e-4);
    EXPECT_TRUE(outside.mesh.triangles.empty());
    EXPECT_TRUE(outside.mesh.points.empty());
}

TEST(PlaneClip, RefusesABadNormalOrSnappingDistance) {
    const Mesh sphere = icosphere(2.0, Vec3d(0.0), 1);
    EXPECT_THROW(clipToHalfSpaces(sphere, {HalfSpace{Vec3d(0.0), Vec3d(0, 0, 2)}}, 1e-4),
                 InvalidInput);
    EXPECT_THROW(clipToHalfSpaces(sphere, {halfSpace(Vec3d(0.0), Vec3d(0, 0, 1))}, 0.0),
                 InvalidInput);
}

namespace {
/// A 20 × 20 mm sheet of unit squares in z = 0 (normal +z), without the cells in `holes`.
Mesh sheetWithHoles(const std::vector<std::pair<int, int>>& holes) {
    Mesh m;
    for (int y = 0; y <= 20; ++y)
        for (int x = 0; x <= 20; ++x) m.points.emplace_back(float(x), float(y), 0.0f);
    const auto at = [](int x, int y) { return unsigned(y * 21 + x); };
    for (int y = 0; y < 20; ++y)
        for (int x = 0; x < 20; ++x) {
            if (std::find(holes.begin(), holes.end(), std::make_pair(x, y)) != holes.end())
                continue;
            m.triangles.emplace_back(at(x, y), at(x + 1, y), at(x + 1, y + 1));
            m.triangles.emplace_back(at(x, y), at(x + 1, y + 1), at(x, y + 1));
        }
    return m;
}
}  // namespace

TEST(PlaneClip, SmallHolesInAPlaneAreClosedAndLargerOnesKept) {
    std::vector<std::pair<int, int>> holes = {
        {5, 5}, {12, 5}, {13, 5}, {12, 6}};  // a square and an L
    for (int x = 10; x < 14; ++x)
        for (int y = 10; y < 14; ++y) holes.emplace_back(x, y);  // 4 × 4, wider than δ
    const Mesh sheet = sheetWithHoles(holes);
    ClippedMesh c;
    c.mesh = sheet;
    for (std::uint32_t t = 0; t < sheet.triangles.size(); ++t) c.sourceTriangle.push_back(t);
    const std::vector<HalfSpace> planes = {halfSpace(Vec3d(0.0), Vec3d(0, 0, 1))};
    ASSERT_EQ(analyzeMesh(c.mesh).boundaryLoops, 4u);
    EXPECT_EQ(closeSmallPlanarHoles(c, planes, 3.0, 1e-6), 2u);
    const MeshQuality q = analyzeMesh(c.mesh);
    EXPECT_EQ(q.boundaryLoops, 2u) << "the sheet's edge and the wide hole stay";
    testing_support::expectManifoldAsWritten(q);  // the new triangles follow the winding around them
    EXPECT_NEAR(q.area, 400.0 - 16.0, 1e-9) << "the closed holes' area exactly";
    ASSERT_EQ(c.sourceTriangle.size(), c.mesh.triangles.size());
    for (std::uint32_t s : c.sourceTriangle) EXPECT_LT(s, sheet.triangles.size());
    // Off the plane, nothing is closed.
    ClippedMesh lifted;
    lifted.mesh = sheet;
    lifted.sourceTriangle.assign(sheet.triangles.size(), 0);
    EXPECT_EQ(closeSmallPlanarHoles(lifted, {halfSpace(Vec3d(0, 0, 1), Vec3d(0, 0, 1))}, 3.0, 1e-6),
              0u);
}
