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
    /// quiet steps are counted from the first step with a sign change in the watched voxels
    /// (the sphere starts beyond them; where it touches them at once, their bone holds).
    const MaskGrid* watch = nullptr;
};

struct OuterFrontParams {
    double holeDiameterMm = 2.5;  ///< δ [mm]: the W box half-width is ⌈δ/Δg⌉ voxels (§4.1)
    double normalAlignment = 0.5; ///< α: q supports p if n(q)·n(p) > α (§4.1)
    std::optional<double> speedMm;  ///< γ [mm/step]; default Δg; must be ≤ Δg (CFL, Eq. 4.2)
    std::optional<int> tauMax;      ///< τ_max [steps]; default ⌈δ/γ⌉ (Eq. 4.3)
    double supportThreshold = 0.25; ///< λ ≥ this counts as enough support (§4.3: 1/4)
    /// Radius of the ball over which a front point's normal is taken from the inside set [mm];
    /// default 0.75 δ (at least 2 voxels, at most 4); a radius given may be 2 … 8 voxels.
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
    double normalRadiusVoxels = 2.0;  ///< the normal's ball, in [2, 8] voxels
    int maxIterations = 0;
};

/// @brief The checks of resolve() that do not need the voxel size, so that tools can refuse a
/// bad parameter before loading the CT. @throw InvalidInput naming the option.
void validateVoxelIndependent(const OuterFrontParams& params);

/// @throw InvalidInput naming the parameter (γ > Δg, α outside [−1, 1), τ_max < 0 …).
ResolvedFrontParams resolve(const OuterFrontParams& params, double voxelSizeMm, double sphereRadiusMm);

/// The sphere of §4.2 (index space): centre of the box of M and the caps, radius half its
/// diagonal. The paper boxes M; the sphere must hold "the whole of the bone part" (§4.2), and a
/// cap that reaches outside it is no cap there: its points outside the sphere are never inside,
/// so the canal beyond the cut would open into the region between the planes.
struct InitialSphere {
    Vec3d centre{0.0};
    double radiusVoxels = 0.0;
};
InitialSphere initialSphere(const FrontInputs& inputs);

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

/// The front went through an opening into a chamber of the bone (the medullary canal) and
/// settled on its inner surface.
struct FrontLeak {
    Vec3d positionLps{0.0};        ///< centre of the inner-surface points the front reached
    std::size_t points = 0;        ///< how many front points lie on that inner surface
    double areaMm2 = 0.0;          ///< the area they cover (points × Δg²)
    double chamberDiameterMm = 0.0;  ///< width of the chamber behind the opening (twice its core's distance to bone)
    bool openingFound = false;     ///< the passage to open space was found within the search box
    Vec3d openingLps{0.0};         ///< the narrowest point of that passage (if found)
    double openingDiameterMm = 0.0;    ///< its width (if found)
    /// A --hole-diameter that would bridge the opening (opening + Δg, rounded up to 0.1 mm) if
    /// the opening is wider than the δ in use; 0 if it is not (the bone around it gave way: a
    /// larger δ is not the remedy) or was not found.
    double bridgingHoleDiameterMm = 0.0;
    /// That δ is small enough for the bone (largestUsefulHoleDiameterMm(); or the bone's width is
    /// unknown): a larger one makes the support box span the bone's curvature and the level set
    /// cut into it. Set by runOuterFront(), which knows the bone's width.
    bool bridgeable = false;
};

/// @brief Find where the final front lies on an inner surface of the bone between the planes:
/// clusters of bone front points of M (at least kMinLeakAreaMm2 of them) from which almost no
/// direction of the outward hemisphere reaches open space (the caps count as closed), facing a
/// cavity that is a chamber behind a neck: wider, by more than max(Δg, δ/4) on each side, than
/// the narrowest point of the widest passage from it to open space (a bottleneck search on the
/// distance to bone). A pit (a foramen the front entered part-way) is as wide as its mouth and
/// is not a leak.
std::vector<FrontLeak> detectFrontLeaks(const FrontInputs& inputs, const OuterFrontResult& result);

/// The smallest inner-surface area reported as a leak [mm²].
inline constexpr double kMinLeakAreaMm2 = 2.0;

/// @brief The same evolution on dense arrays, serial, line by line after the paper's
/// pseudo-code: the test oracle and the performance baseline. Returns the same grids.
OuterFrontResult evolveOuterFrontDense(const FrontInputs& inputs, const OuterFrontParams& params,
                                       Progress& progress = Progress::none());

}  // namespace engine
