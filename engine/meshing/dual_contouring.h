// SPDX-License-Identifier: Apache-2.0
// The iso-surface T at ρ0 by dual contouring, with the exact grid–triangle relation g (§2).
#pragma once

#include "engine/core/grid_types.h"
#include "engine/core/mesh.h"
#include "engine/core/progress.h"

#include <array>
#include <cstdint>
#include <vector>

namespace engine {

/// The six 6-neighbour offsets, in the order the relation's `direction` refers to:
/// +x, −x, +y, −y, +z, −z (index space).
inline constexpr std::array<std::array<int, 3>, 6> kFaceNeighbours = {
    {{{1, 0, 0}}, {{-1, 0, 0}}, {{0, 1, 0}}, {{0, -1, 0}}, {{0, 0, 1}}, {{0, 0, -1}}}};

/// @brief g: every triangle is one of the four dual to a grid edge (p_i ∈ χ, p_j ∉ χ), p_j a
/// 6-neighbour of p_i; g(t) = p_i (Fig. 3). Grid edge e owns triangles 4e … 4e+3, and a voxel's
/// edges (hence its triangles) are consecutive.
struct GridTriangleRelation {
    static constexpr std::size_t kTrianglesPerEdge = 4;
    BulkVector<Coord> edgeVoxel;              ///< p_i of grid edge e
    BulkVector<std::uint8_t> edgeDirection;   ///< p_j = p_i + kFaceNeighbours[edgeDirection[e]]
    /// g⁻¹: on each voxel that owns triangles, the index of its first triangle.
    IndexGrid::Ptr firstTriangle;

    /// g(t) = p_i, the inside voxel of triangle t.
    const Coord& insideVoxel(std::size_t t) const { return edgeVoxel[t / kTrianglesPerEdge]; }
    /// The direction from g(t) to its partner p_j across the edge.
    int direction(std::size_t t) const { return edgeDirection[t / kTrianglesPerEdge]; }
    std::size_t numTriangles() const { return edgeVoxel.size() * kTrianglesPerEdge; }
    /// Triangles of voxel p (empty if p owns none), via g⁻¹.
    std::vector<std::uint32_t> trianglesOf(const Coord& p) const;
};

struct SurfaceMesh {
    Mesh mesh;  ///< LPS mm, outward oriented (normals point from bone to air)
    GridTriangleRelation relation;
    /// For a mesh cut from a dual-contoured one (R trimmed by the planes): per triangle, the
    /// triangle of `relation` it is part of. Empty: triangle t is the relation's triangle t.
    std::vector<std::uint32_t> sourceTriangle;

    /// g(t), the inside voxel of triangle t (of the triangle it was cut from).
    const Coord& insideVoxel(std::size_t t) const {
        return relation.insideVoxel(sourceTriangle.empty() ? t : sourceTriangle[t]);
    }
};

struct DualContouringParams {
    float isoValue = 226.0f;  ///< ρ0 [HU]; must be the threshold that produced χ
};

/// @brief The largest connected component of a mesh (by triangles), with its relation: whole
/// edges are kept or dropped (an edge's four triangles share its crossing vertex). A cut mesh
/// (non-empty `sourceTriangle`) is kept triangle by triangle and its relation left whole.
/// @param dropped if given, receives the number of triangles dropped.
SurfaceMesh keepLargestComponent(const SurfaceMesh& surface, std::size_t* dropped = nullptr);

/// @brief Dual contouring of χ with vertices placed on ρ = ρ0: each sign-changing grid edge
/// gets a vertex at its linearly interpolated crossing (kept at least 1/64 of the edge from
/// either voxel, so that no two vertices share a position where ρ = ρ0 exactly) and four
/// triangles fanned to the vertices of the four cells around it (Fig. 3); each cell gets one
/// vertex per surface patch (a cycle of crossed edges, with bone corners kept apart on
/// ambiguous faces, i.e. χ is 6-connected), the mass point of the patch's crossings
/// (docs/design.md).
/// The surface is closed where bone meets the edge of the volume (outside counts as air).
/// @param restrictTo if given, only grid edges whose inside voxel p_i lies in this mask are
///   meshed (e.g. R = the triangles with g⁻¹ in Ẑ, §5), with the same vertices as the full mesh.
/// @throw InvalidInput on non-cubic voxels; Cancelled on a stop.
SurfaceMesh dualContour(const CtGrid& ct, const ChiGrid& chi, const DualContouringParams& params,
                        const MaskGrid* restrictTo = nullptr, Progress& progress = Progress::none());

}  // namespace engine
