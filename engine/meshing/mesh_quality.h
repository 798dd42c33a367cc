// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/core/mesh.h"

#include <cstddef>
#include <cstdint>

namespace engine {

/// Topology and geometry facts about a triangle mesh (for tests and reports).
struct MeshQuality {
    std::size_t vertices = 0;    ///< referenced by at least one triangle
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

MeshQuality analyzeMesh(const Mesh& mesh);

}  // namespace engine
