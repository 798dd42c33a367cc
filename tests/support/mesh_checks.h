// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/meshing/mesh_quality.h"

#include <gtest/gtest.h>

namespace testing_support {

/// Closed (every edge in two triangles), manifold, consistently and outward oriented.
inline void expectClosedOrientedManifold(const engine::Mesh& mesh) {
    const engine::MeshQuality q = engine::analyzeMesh(mesh);
    EXPECT_GT(q.triangles, 0u);
    EXPECT_EQ(q.boundaryEdges, 0u) << "open edges";
    EXPECT_EQ(q.nonManifoldEdges, 0u);
    EXPECT_EQ(q.nonManifoldVertices, 0u);
    EXPECT_EQ(q.misorientedEdges, 0u);
    EXPECT_EQ(q.degenerateTriangles, 0u);
    EXPECT_GT(q.signedVolume, 0.0) << "normals point inwards";
}

/// A 2-manifold as written: every edge in one or two triangles, every vertex a single fan,
/// consistently oriented, no zero-area triangle.
inline void expectManifoldAsWritten(const engine::MeshQuality& q) {
    EXPECT_EQ(q.nonManifoldEdges, 0u);
    EXPECT_EQ(q.nonManifoldVertices, 0u);
    EXPECT_EQ(q.misorientedEdges, 0u);
    EXPECT_EQ(q.degenerateTriangles, 0u) << "zero-area triangles";
}

}  // namespace testing_support
