// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/evolution/outer_front.h"

#include <utility>
#include <vector>

namespace engine::detail {

struct FrontPoint {
    float phi = 0.0f;
    int tau = 0;
};

/// The front at some step: its points with φ and τ, in any order.
struct FrontValues {
    std::vector<std::pair<Coord, FrontPoint>> points;
};

struct FrontOutput {
    PhiGrid::Ptr phi;    ///< exact on the front, Δg on its outside neighbours, ∓ tiles elsewhere
    MaskGrid::Ptr front;
    TauGrid::Ptr tau;
};

/// @throw InvalidInput if a grid is missing or M is empty.
void checkInputs(const FrontInputs& inputs);

/// φ(0) as a narrow-band level set (|φ| < 3Δg), clipped to the volume.
PhiGrid::Ptr initialPhiGrid(const openvdb::GridBase& like, const InitialSphere& sphere, double voxelSize,
                            const CoordBBox& volume);

FrontOutput buildFrontOutput(const openvdb::GridBase& like, const MaskGrid& inside, const FrontValues& front,
                             float voxelSize, int step, const char* phiName, const char* tauName);

}  // namespace engine::detail
