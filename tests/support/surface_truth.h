// SPDX-License-Identifier: Apache-2.0
// R measured against a phantom's analytic geometry: distances to the true outer wall, coverage
// of the wall, vertices on the canal or on another bone. Numbers, not assertions, so that the
// unit tests and the level-set sweep judge R the same way.
#pragma once

#include "engine/core/mesh.h"
#include "engine/io/ct_volume.h"
#include "engine/phantom/phantom.h"

#include <cstddef>

namespace testing_support {

/// Area-weighted distance from R's triangle centroids to the true outer wall of bone 0, in voxels.
struct WallStats {
    double mean = 0.0, p99 = 0.0;
};
WallStats wallStats(const engine::Mesh& r, const engine::Phantom& phantom, double voxelMm);

/// Fraction of the true outer wall of bone 0 between the picks (δ + 3 mm in from each) within
/// one voxel of R (vertices and triangle centroids), sampled every half voxel; points within two
/// voxels of another bone are left out.
double wallCoverage(const engine::Mesh& r, const engine::Phantom& phantom, const openvdb::math::Transform& xform,
                    double voxelMm, double deltaMm);

/// R's vertices on the inner surface of bone 0 (within one voxel of the canal wall and nearer it
/// than the outer wall), and within two voxels of another bone's surface.
struct StrayVertices {
    std::size_t onCanal = 0, onOtherBone = 0;
    double deepestInCanalMm = 0.0;  ///< how far R's deepest vertex lies inside the canal (0: none does)
};
StrayVertices strayVertices(const engine::Mesh& r, const engine::Phantom& phantom, double voxelMm);

}  // namespace testing_support
