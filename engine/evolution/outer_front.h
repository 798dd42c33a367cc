// SPDX-License-Identifier: Apache-2.0
// Inner-surface removal: the paper's shrinking level set (§4) on a sparse, parallel narrow band.
#pragma once

#include "engine/core/grid_types.h"
#include "engine/core/progress.h"

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace engine {

/// The grids the level set reads (all with the CT's transform and volume box).
struct FrontInputs {
    const ChiGrid* chi = nullptr;        ///< χ
    const MaskGrid* region = nullptr;    ///< M: the initial sphere is built around its box (§4.2)
    const MaskGrid* capStart = nullptr;  ///< C_s
    const MaskGrid* capEnd = nullptr;    ///< C_e
    /// If given, "the front stopped moving" (§4.3, note 8) is judged on these voxels only: the
    /// part of the front that becomes R (around M). Elsewhere — the bone's ends where the sphere
    /// cuts it, a neighbouring bone — low-support bone can erode slowly for long after. The
    /// quiet steps are counted from the first step whose front reaches the watched voxels (the
    /// sphere starts beyond them).
    const MaskGrid* watch = nullptr;
};

struct OuterFrontParams {
    double holeDiameterMm = 2.5;  ///< δ [mm]: the W box half-width is ⌈δ/Δg⌉ voxels (§4.1)
    double normalAlignment = 0.5; ///< α: q supports p if n(q)·n(p) > α (§4.1)
    std::optional<double> speedMm;  ///< γ [mm/step]; default Δg; must be ≤ Δg (CFL, Eq. 4.2)
    std::optional<int> tauMax;      ///< τ_max [steps]; default ⌈δ/γ⌉ (Eq. 4.3)
    double supportThreshold = 0.25; ///< λ ≥ this counts as enough support (§4.3: 1/4)
    /// Radius of the ball over which a front point's normal is taken from the inside set [mm];
    /// default δ/2 (at least √3 voxels, at most 8).
    std::optional<double> normalRadiusMm;
    std::optional<int> maxIterations;  ///< default: 2r/γ + 20(τ_max+1) + 100
    int snapshotEvery = 0;          ///< keep φ and τ every N steps (0: none)
    bool keepInitialPhi = true;     ///< make φ(0)'s grid (an output only: the evolution never reads it)
};

/// The parameters after defaults, in the units the stage uses.
struct ResolvedFrontParams {
    double voxelSizeMm = 1.0;   ///< Δg
    double holeDiameterMm = 0.0;
    int boxHalfWidth = 1;       ///< ⌈δ/Δg⌉
    double normalAlignment = 0.5;
    double speedMm = 1.0;       ///< γ
    int tauMax = 0;
    double supportThreshold = 0.25;
    double normalRadiusVoxels = 1.7320508075688772;  ///< the normal's ball, in [√3, 8] voxels
    int maxIterations = 0;
};

/// @brief The checks of resolve() that do not need the voxel size, so that tools can refuse a
/// bad parameter before loading the CT. @throw InvalidInput naming the option.
void validateVoxelIndependent(const OuterFrontParams& params);

/// @throw InvalidInput naming the parameter (γ > Δg, α outside [−1, 1), τ_max < 0 …).
ResolvedFrontParams resolve(const OuterFrontParams& params, double voxelSizeMm, double sphereRadiusMm);

/// The sphere of §4.2 (index space): centre of M's box, radius half its diagonal.
struct InitialSphere {
    Vec3d centre{0.0};
    double radiusVoxels = 0.0;
};
InitialSphere initialSphere(const MaskGrid& region);

/// A snapshot of the evolution for inspection.
struct FrontSnapshot {
    int step = 0;
    PhiGrid::Ptr phi;
    TauGrid::Ptr tau;
};

/// Per-step statistics (for the report and benchmarks).
struct FrontStep {
    std::uint32_t front = 0;     ///< |Z(t)|
    std::uint32_t boneFront = 0; ///< |Z(t) ∩ χ|
    std::uint32_t flipped = 0;   ///< points that left the inside
    std::uint32_t flippedWatched = 0;  ///< of those, in the watched region
    std::uint32_t frontWatched = 0;    ///< |Z(t) ∩ watched region|
    std::uint32_t waiting = 0;   ///< front points whose τ grew
    std::uint32_t supportComputed = 0;  ///< points whose W box held bone (λ computed in full)
};

struct OuterFrontResult {
    ResolvedFrontParams params;
    InitialSphere sphere;
    PhiGrid::Ptr phiInitial;  ///< φ(0): narrow-band level set of the sphere (null unless keepInitialPhi)
    PhiGrid::Ptr phi;         ///< φ at the end: exact on the front, narrow band, GRID_LEVEL_SET
    MaskGrid::Ptr inside;     ///< {p : φ < 0}
    MaskGrid::Ptr front;      ///< Z
    TauGrid::Ptr tau;         ///< τ on Z
    int iterations = 0;
    bool converged = false;   ///< false: stopped at the iteration cap
    std::vector<FrontStep> history;
    std::vector<FrontSnapshot> snapshots;
    /// Wall time of the engine's phases summed over the steps [s] (for benchmarks and the
    /// report; the dense reference leaves it empty).
    std::vector<std::pair<std::string, double>> phaseSeconds;
};

/// @brief Evolve φ from the sphere around M until the front stops (§4): each step decides
/// F for every front point from state t only (double-buffered), then applies φ += F. Only the
/// front is stored and visited; the interior's φ follows in closed form (docs/algorithm.md).
/// @throw InvalidInput on bad parameters or inputs; Cancelled on a stop.
OuterFrontResult evolveOuterFront(const FrontInputs& inputs, const OuterFrontParams& params,
                                  Progress& progress = Progress::none());

/// The front went through an opening wider than δ and settled on an inner surface.
struct FrontLeak {
    Vec3d positionLps{0.0};        ///< centre of the inner-surface points the front reached
    std::size_t points = 0;        ///< how many front points lie on that inner surface
    Vec3d openingLps{0.0};         ///< the narrowest point of the passage it came through
    double openingDiameterMm = 0.0;    ///< width of that passage
    double bridgingHoleDiameterMm = 0.0;  ///< a --hole-diameter that would have bridged it
};

/// @brief Find where the final front lies on an inner surface of the bone between the planes:
/// bone front points of M from which almost no direction of the outward hemisphere reaches open
/// space (the caps count as closed). Each cluster of them is a leak; its opening is the widest
/// passage through the outside region from the cluster to the exterior (a bottleneck search on
/// the distance to bone).
std::vector<FrontLeak> detectFrontLeaks(const FrontInputs& inputs, const OuterFrontResult& result);

/// @brief The same evolution on dense arrays, serial, line by line after the paper's
/// pseudo-code: the test oracle and the performance baseline. Returns the same grids.
OuterFrontResult evolveOuterFrontDense(const FrontInputs& inputs, const OuterFrontParams& params,
                                       Progress& progress = Progress::none());

}  // namespace engine
