// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/core/mesh.h"

#include <cstddef>
#include <cstdint>
#include <vector>

namespace engine {

/// Topology and geometry facts about a triangle mesh (for tests and reports), as every reader
/// of the written file sees it: STL has no vertex indices, so readers (3D Slicer, MeshLab,
/// slicers, admesh) join vertices at equal positions. The analysis does the same first.
struct MeshQuality {
    std::size_t vertices = 0;    ///< distinct positions referenced by at least one triangle
    std::size_t coincidentVertices = 0;  ///< referenced vertices at a position another one already has
    std::size_t triangles = 0;
    std::size_t edges = 0;
    std::size_t boundaryEdges = 0;      ///< in exactly one triangle
    std::size_t nonManifoldEdges = 0;   ///< in more than two triangles
    std::size_t misorientedEdges = 0;   ///< two triangles using the edge in the same direction
    std::size_t nonManifoldVertices = 0;  ///< whose triangles do not form one fan
    std::size_t degenerateTriangles = 0;  ///< repeated vertex or zero area
    std::size_t components = 0;           ///< connected through shared edges
    std::size_t boundaryLoops = 0;
    long long eulerCharacteristic = 0;    ///< V − E + F
    double area = 0.0;                    ///< mm²
    double signedVolume = 0.0;            ///< mm³, > 0 for an outward-oriented closed surface

    bool isClosed() const { return boundaryEdges == 0; }
    bool isManifold() const { return nonManifoldEdges == 0 && nonManifoldVertices == 0; }
    bool isConsistentlyOriented() const { return misorientedEdges == 0; }
    /// Genus of a closed, connected, orientable surface: (2 − χ)/2.
    long long genus() const { return (2 * (long long)components - eulerCharacteristic) / 2; }
};

/// @brief The facts of `mesh` after joining its vertices with equal (single-precision)
/// coordinates, as written: a mesh with coincident vertices is judged by the triangles they
/// make together.
MeshQuality analyzeMesh(const Mesh& mesh);

/// The mesh with vertices at equal positions joined (the first index of each position kept,
/// unreferenced points dropped, triangles in their order); `coincident` receives how many
/// referenced vertices were joined into another.
Mesh weldedByPosition(const Mesh& mesh, std::size_t* coincident = nullptr);

/// Per triangle, 1 if it belongs to the largest piece of `mesh` connected through shared
/// vertex indices (by triangle count; of pieces as large, the one with the smallest vertex).
std::vector<char> largestVertexConnectedPiece(const Mesh& mesh);

/// The vertices of `mesh` on an edge that only one triangle uses (by vertex index), ascending.
std::vector<std::uint32_t> boundaryVertices(const Mesh& mesh);

}  // namespace engine
