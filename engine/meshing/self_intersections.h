// SPDX-License-Identifier: Apache-2.0
// Self-intersections of a triangle mesh, counted in parallel with exact predicates.
#pragma once

#include "engine/core/mesh.h"

#include <cstddef>

namespace engine {

/// @brief The pairs of triangles of `mesh` that meet other than in what they share: two
/// triangles with no common vertex that touch at all; with one common vertex, that meet
/// anywhere else; with a common edge, that fold onto each other (coplanar, on one side of it).
/// Triangles are bucketed in a uniform grid as large as the largest triangle's box, so every
/// pair whose boxes overlap is tested once; the tests are CGAL's exact predicates (filtered
/// floating point), run in parallel. Degenerate triangles (repeated or collinear vertices)
/// are skipped: they are counted elsewhere (MeshQuality::degenerateTriangles).
std::size_t countMeshSelfIntersections(const Mesh& mesh);

}  // namespace engine
