// SPDX-License-Identifier: Apache-2.0
#include "engine/meshing/display_mesh.h"
#include "engine/meshing/mesh_quality.h"

#include <gtest/gtest.h>

#include <cmath>

using namespace engine;

namespace {

/// A closed, outward-oriented UV sphere of radius `r` with about 2·n·n triangles.
Mesh uvSphere(double r, int n) {
    Mesh m;
    m.points.emplace_back(0.0f, 0.0f, float(r));
    for (int i = 1; i < n; ++i)
        for (int j = 0; j < 2 * n; ++j) {
            const double t = M_PI * i / n, p = M_PI * j / n;
            m.points.emplace_back(float(r * std::sin(t) * std::cos(p)), float(r * std::sin(t) * std::sin(p)), float(r * std::cos(t)));
        }
    m.points.emplace_back(0.0f, 0.0f, float(-r));
    const auto at = [&](int i, int j) { return unsigned(1 + (i - 1) * 2 * n + (j % (2 * n))); };
    const unsigned south = unsigned(m.points.size() - 1);
    for (int j = 0; j < 2 * n; ++j) {
        m.triangles.emplace_back(0u, at(1, j), at(1, j + 1));
        m.triangles.emplace_back(south, at(n - 1, j + 1), at(n - 1, j));
    }
    for (int i = 1; i < n - 1; ++i)
        for (int j = 0; j < 2 * n; ++j) {
            m.triangles.emplace_back(at(i, j), at(i + 1, j), at(i + 1, j + 1));
            m.triangles.emplace_back(at(i, j), at(i + 1, j + 1), at(i, j + 1));
        }
    return m;
}

}  // namespace

// Clustering keeps the shape within a cell's diagonal and its orientation, with far fewer
// triangles; displayMesh meets its budget and leaves a small mesh as it is.
TEST(DisplayMesh, ClusteringKeepsTheShapeAndOrientationWithFewerTriangles) {
    const Mesh sphere = uvSphere(20.0, 120);
    const MeshQuality before = analyzeMesh(sphere);
    ASSERT_GT(before.signedVolume, 0.0);
    for (const double cell : {1.0, 2.5}) {
        const Mesh c = clusterVertices(sphere, cell);
        EXPECT_LT(c.triangles.size(), sphere.triangles.size() / 3) << cell;
        for (const auto& p : c.points) EXPECT_LT(std::abs(openvdb::Vec3d(p).length() - 20.0), std::sqrt(3.0) * cell) << cell;
        const MeshQuality after = analyzeMesh(c);
        EXPECT_NEAR(after.signedVolume, before.signedVolume, 0.08 * before.signedVolume) << cell;
        for (const auto& t : c.triangles) EXPECT_TRUE(t[0] != t[1] && t[1] != t[2] && t[0] != t[2]);
    }
    const DisplayMesh d = displayMesh(sphere, 5000, 0.25);
    EXPECT_LE(d.mesh.triangles.size(), 5000u);
    EXPECT_GT(d.mesh.triangles.size(), 1000u);
    EXPECT_GT(d.cellMm, 0.25);
    EXPECT_EQ(d.sourceTriangles, sphere.triangles.size());
    const DisplayMesh same = displayMesh(sphere, sphere.triangles.size(), 0.25);
    EXPECT_EQ(same.cellMm, 0.0);
    EXPECT_EQ(same.mesh.triangles.size(), sphere.triangles.size());
    EXPECT_THROW(clusterVertices(sphere, 0.0), std::invalid_argument);
}
