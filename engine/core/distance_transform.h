// SPDX-License-Identifier: Apache-2.0
// Exact squared Euclidean distance transform on a dense index box (Felzenszwalb–Huttenlocher
// lower envelopes, one separable pass per axis), for local morphology with round balls.
#pragma once

#include "engine/core/grid_types.h"

#include <functional>
#include <vector>

namespace engine {

/// A dense scalar field over an index box, laid out like DenseMask (x slowest, z fastest).
struct DenseField {
    CoordBBox box;
    std::vector<float> values;
    std::size_t index(const Coord& c) const {
        const Coord d = box.dim();
        return (std::size_t(c.x() - box.min().x()) * std::size_t(d.y()) + std::size_t(c.y() - box.min().y())) *
                   std::size_t(d.z()) +
               std::size_t(c.z() - box.min().z());
    }
    float at(const Coord& c) const { return values[index(c)]; }
};

/// @brief Squared distance, in voxels², from every voxel of `box` to the nearest voxel of the
/// box where `inSet` holds (voxels outside the box are not considered); +inf if there is none.
/// `inSet` is called once per voxel: on the calling thread for a box under 2^18 voxels (so
/// that many small boxes can run in parallel, each on one thread), else from several threads.
DenseField squaredDistanceToSet(const CoordBBox& box, const std::function<bool(const Coord&)>& inSet);

}  // namespace engine
