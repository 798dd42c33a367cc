// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <openvdb/Types.h>

#include <cstdint>
#include <vector>

namespace engine {

/// @brief An indexed triangle mesh in world units (LPS mm). Triangles are oriented
/// counter-clockwise seen from outside (right-hand normal points out of the solid).
struct Mesh {
    std::vector<openvdb::Vec3d> points;
    std::vector<openvdb::Vec3I> triangles;

    std::size_t numTriangles() const { return triangles.size(); }
    bool empty() const { return triangles.empty(); }
};

}  // namespace engine
