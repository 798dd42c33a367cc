// SPDX-License-Identifier: Apache-2.0
// A triangle mesh cut exactly by planes: R trimmed by π_s and π_e (beyond the paper's caps).
#pragma once

#include "engine/core/mesh.h"

#include <openvdb/math/Vec3.h>

#include <cstdint>
#include <vector>

namespace engine {

/// A half-space {x : ⟨x − point, normal⟩ ≥ 0} in world units (mm); `normal` is a unit vector.
struct HalfSpace {
    openvdb::Vec3d point{0.0};
    openvdb::Vec3d normal{0.0, 0.0, 1.0};
    double signedDistance(const openvdb::Vec3d& x) const { return (x - point).dot(normal); }
};

/// A mesh cut from another one, with where each of its triangles came from.
struct ClippedMesh {
    Mesh mesh;
    std::vector<std::uint32_t> sourceTriangle;  ///< per triangle: the input triangle it is part of
};

/// @brief The part of `mesh` inside every half-space, cut exactly.
///
/// Half-spaces are applied one after the other. A triangle that crosses a plane is cut along
/// the plane (Sutherland–Hodgman) and the inside polygon fanned into triangles, with the
/// winding kept; a cut edge's new vertex is shared by the triangles on both sides of it, so the
/// result is as connected as the input. Vertices nearer than `snapMm` to a plane are first moved
/// onto it, so a new vertex is never nearer than `snapMm` to an old one: no zero-area triangle
/// and no two vertices at one position in single precision. Triangles lying in a plane (all
/// three vertices on it) are dropped. Boundary vertices the cut makes lie on their plane to
/// within the rounding of single precision.
/// @throw InvalidInput if `snapMm` is not positive or a normal is not of unit length.
ClippedMesh clipToHalfSpaces(const Mesh& mesh, const std::vector<HalfSpace>& halfSpaces,
                             double snapMm);

/// @brief Closes the small holes a cut leaves: boundary loops that lie wholly in one of the
/// planes (every vertex within `onPlaneMm`), are not the largest loop in that plane, and are no
/// wider than `maxDiameterMm`. A noisy wall that folds across the plane within a voxel or two
/// leaves such a loop. Each is triangulated in its plane (ear clipping), oriented with the
/// triangles around it; a new triangle's source is that of the triangle across its loop edge.
/// @return the number of holes closed.
std::size_t closeSmallPlanarHoles(ClippedMesh& mesh, const std::vector<HalfSpace>& planes,
                                  double maxDiameterMm, double onPlaneMm);

}  // namespace engine
