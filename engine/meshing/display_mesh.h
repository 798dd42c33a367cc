// SPDX-License-Identifier: Apache-2.0
// Lighter copies of meshes for display (report pages), never for geometry or printing.
#pragma once

#include "engine/core/mesh.h"

#include <cstddef>

namespace engine {

/// A display copy of a mesh and how it was made.
struct DisplayMesh {
    Mesh mesh;
    std::size_t sourceTriangles = 0;
    double cellMm = 0.0;  ///< 0: the mesh as it is; else the clustering cell's edge
};

/// @brief Vertex clustering (Rossignac and Borrel): the points in each cube of edge `cellMm`
/// of a grid anchored at the origin are merged into their mean; triangles that collapse
/// (two corners in one cube) are dropped. Orientation is kept. The result is for display: its
/// error is up to a cell's diagonal, and it may be non-manifold or hold a triangle twice.
Mesh clusterVertices(const Mesh& mesh, double cellMm);

/// @brief `mesh` itself when it has at most `maxTriangles` triangles; else clustered on cells
/// from an estimate (from its mean edge, at least `startCellMm`), growing by ×1.25 until it has
/// no more than `maxTriangles`.
DisplayMesh displayMesh(const Mesh& mesh, std::size_t maxTriangles, double startCellMm);

}  // namespace engine
