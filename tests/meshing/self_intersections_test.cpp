// SPDX-License-Identifier: Apache-2.0
// countMeshSelfIntersections against hand-made cases and against CGAL's own test on a family of
// crumpled spheres.
#include "engine/meshing/self_intersections.h"

#include "engine/fixture/geometry.h"

#include "tests/support/test_support.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

using namespace engine;
using openvdb::Vec3d;
using openvdb::Vec3f;

namespace {
/// A UV sphere (closed, outward) with `rings` × `segments` quads split into triangles.
Mesh uvSphere(double r, const Vec3d& c, int rings, int segments) {
    Mesh m;
    m.points.emplace_back(Vec3f(c + Vec3d(0, 0, r)));
    for (int i = 1; i < rings; ++i)
        for (int j = 0; j < segments; ++j) {
            const double th = M_PI * i / rings, ph = 2.0 * M_PI * j / segments;
            m.points.emplace_back(Vec3f(
                c +
                Vec3d(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)) * r));
        }
    m.points.emplace_back(Vec3f(c + Vec3d(0, 0, -r)));
    const auto at = [&](int i, int j) { return unsigned(1 + (i - 1) * segments + (j % segments)); };
    const unsigned south = unsigned(m.points.size() - 1);
    for (int j = 0; j < segments; ++j) m.triangles.emplace_back(0u, at(1, j), at(1, j + 1));
    for (int i = 1; i + 1 < rings; ++i)
        for (int j = 0; j < segments; ++j) {
            m.triangles.emplace_back(at(i, j), at(i + 1, j), at(i + 1, j + 1));
            m.triangles.emplace_back(at(i, j), at(i + 1, j + 1), at(i, j + 1));
        }
    for (int j = 0; j < segments; ++j)
        m.triangles.emplace_back(south, at(rings - 1, j + 1), at(rings - 1, j));
    return m;
}

Mesh twoTriangles(const Vec3d& a, const Vec3d& b, const Vec3d& c, const Vec3d& d, const Vec3d& e,
                  const Vec3d& f) {
    Mesh m;
    for (const Vec3d& p : {a, b, c, d, e, f}) m.points.emplace_back(Vec3f(p));
    m.triangles.emplace_back(0u, 1u, 2u);
    m.triangles.emplace_back(3u, 4u, 5u);
    return m;
}
}  // namespace

TEST(SelfIntersections, HandMadePairs) {
    // Apart, crossing, touching at a point.
    EXPECT_EQ(countMeshSelfIntersections(
                  twoTriangles({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 1}, {0, 1, 1})),
              0u);
    EXPECT_EQ(countMeshSelfIntersections(twoTriangles(
                  {0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0.2, 0.2, -1}, {0.3, 0.2, 1}, {0.2, 0.3, 1})),
              1u);
    // A shared edge: a hinge is fine, a fold onto the other triangle is not.
    Mesh hinge;
    for (const Vec3d& p : {Vec3d(0, 0, 0), Vec3d(1, 0, 0), Vec3d(0, 1, 0), Vec3d(0.5, -1, 0.3)})
        hinge.points.emplace_back(Vec3f(p));
    hinge.triangles = {{0, 1, 2}, {1, 0, 3}};
    EXPECT_EQ(countMeshSelfIntersections(hinge), 0u);
    hinge.points[3] = Vec3f(0.3f, 0.5f, 0.0f);  // folded flat onto the first
    EXPECT_EQ(countMeshSelfIntersections(hinge), 1u);
    // A shared vertex: a fan is fine, a triangle piercing the other is not.
    Mesh fan;
    for (const Vec3d& p :
         {Vec3d(0, 0, 0), Vec3d(1, 0, 0), Vec3d(0, 1, 0), Vec3d(-1, 0, 0.2), Vec3d(0, -1, 0.2)})
        fan.points.emplace_back(Vec3f(p));
    fan.triangles = {{0, 1, 2}, {0, 3, 4}};
    EXPECT_EQ(countMeshSelfIntersections(fan), 0u);
    fan.points[3] = Vec3f(0.4f, 0.4f, -0.5f);
    fan.points[4] = Vec3f(0.4f, 0.4f, 0.5f);
    EXPECT_EQ(countMeshSelfIntersections(fan), 1u);
}

TEST(SelfIntersections, AgreesWithCgalOnCrumpledSpheres) {
    // Spheres with their vertices pushed along random directions: from clean to badly folded.
    std::mt19937 rng(11);
    std::normal_distribution<double> gauss;
    for (int c = 0; c < 16; ++c) {
        Mesh m = uvSphere(5.0, Vec3d(1.0, 2.0, 3.0), 16, 24);
        const double amount = 0.15 * c;
        for (auto& p : m.points)
            p += Vec3f(float(gauss(rng) * amount), float(gauss(rng) * amount),
                       float(gauss(rng) * amount));
        const std::size_t ours = countMeshSelfIntersections(m);
        EXPECT_EQ(ours, countSelfIntersections(m, 0))
            << "case " << c << ", noise " << amount << " mm";
        if (c == 0) {
            EXPECT_EQ(ours, 0u);
        }
        if (c == 15) {
            EXPECT_GT(ours, 100u) << "noise of half a triangle folds the sphere";
        }
    }
    // Two spheres through each other: their triangles cross along a circle.
    Mesh a = uvSphere(5.0, Vec3d(0.0), 16, 24), b = uvSphere(5.0, Vec3d(3.0, 0.0, 0.0), 16, 24);
    const unsigned offset = unsigned(a.points.size());
    for (const auto& p : b.points) a.points.push_back(p);
    for (auto t : b.triangles)
        a.triangles.emplace_back(t[0] + offset, t[1] + offset, t[2] + offset);
    EXPECT_GT(countMeshSelfIntersections(a), 0u);
    EXPECT_EQ(countMeshSelfIntersections(a), countSelfIntersections(a, 0));
}
