// SPDX-License-Identifier: Apache-2.0
// Hole filling and the outer bone surface R (paper §5).
#pragma once

#include "engine/core/grid_types.h"
#include "engine/core/mesh.h"
#include "engine/core/plane.h"
#include "engine/core/progress.h"

#include <optional>

namespace engine {

struct HoleFillingParams {
    float boneThreshold = 226.0f;       ///< ρ0 [HU]
    std::optional<float> fillValue;     ///< ρ1 [HU] ≥ ρ0; default ρ0 + kDefaultFillMarginHu
    double holeDiameterMm = 2.5;        ///< δ [mm]: the slabs that bound Ẑ, as for M (§3)
    /// Beyond the paper: make the patches over the holes flush with the wall around them
    /// (docs/algorithm.md, "flush patches"). Off: H exactly as §5 defines it.
    bool flushPatches = true;
    /// How R ends at the cutting planes.
    enum class Trim {
        Planes,  ///< cut exactly by π_s and π_e (beyond the paper; docs/algorithm.md, "trimming")
        Caps,    ///< where Ẑ ends next to the caps: §5's R, a voxel staircase around each plane
    };
    Trim trim = Trim::Planes;
};
inline constexpr float kDefaultFillMarginHu = 100.0f;

/// ρ1 as the stage will use it. @throw InvalidInput if it is not finite or below ρ0.
float resolveFillValue(const HoleFillingParams& params);

/// What the stage reads: the CT, and the results of cutting and of the level set.
struct HoleFillingInputs {
    const CtGrid* ct = nullptr;
    const MaskGrid* region = nullptr;    ///< M
    const MaskGrid* capStart = nullptr;  ///< C_s
    const MaskGrid* capEnd = nullptr;    ///< C_e
    const Plane* planeStart = nullptr;   ///< π_s (oriented towards p_e)
    const Plane* planeEnd = nullptr;     ///< π_e
    const MaskGrid* front = nullptr;     ///< Z, the final front
    const MaskGrid* inside = nullptr;    ///< {φ < 0}
    Coord pickStart;                     ///< p_s (seeds Ẑ's propagation, as N+(π_s) seeds M's)
};

/// How thick the bone under R is: from points of K along the CT's gradient (into the bone),
/// the distance between the ρ0 crossings of the trilinear CT on either side, at most
/// kWallThicknessCapVoxels; over points of K taken evenly in its order (as many as the larger
/// of `maxSamples` and kSamplesPerStretch per cube below), the median of all, and the median in
/// each cube of `stretchVoxels` voxels that holds at least kMinStretchSamples of them (a
/// stretch of R). On a wall thinner than about two voxels a
/// foramen narrower than δ can look as wide as δ at ρ0 (partial volume), so the front may
/// enter it and R dip into it (`thin_wall` warning): the median over all of R misses a thin
/// stretch of an eccentric canal, the thinnest stretch does not.
struct WallThickness {
    double medianVoxels = 0.0;
    double medianMm = 0.0;
    std::size_t samples = 0;  ///< points of K measured (0: K empty or no gradient anywhere)
    /// The stretch whose median is least (equal to the overall median when no cube holds
    /// enough samples): its median, how many samples it holds, and their mean position (LPS).
    double thinnestVoxels = 0.0;
    double thinnestMm = 0.0;
    std::size_t thinnestSamples = 0;
    Vec3d thinnestAtLps{0.0};
    bool thin() const;        ///< measured, and under kThinWallVoxels: `thin_wall`
    /// The wall the `thin_wall` advice is for: the thinner of the overall and the stretch median.
    double governingMm() const { return std::min(medianMm, thinnestMm); }
    /// At least kUnresolvedWallVoxels thick everywhere measured: a finer voxel size helps.
    bool resolved() const;
};
inline constexpr double kWallThicknessCapVoxels = 8.0;
/// Below this median (voxels) `ctfix extract` warns `thin_wall`: the sweep's R and front fail
/// only on walls of 1.5–1.76 voxels and hold from 2 (docs/level-set-sweep.md).
inline constexpr double kThinWallVoxels = 1.9;
/// Below this median of a stretch (voxels) `thin_wall` too: a stretch's median is noisier than
/// the median over all of R, so its limit sits lower (docs/level-set-sweep.md, eccentric canals).
inline constexpr double kThinStretchVoxels = 1.7;
inline constexpr std::size_t kMinStretchSamples = 12;
/// Points measured per cube that K passes through (a cube on R's boundary holds fewer).
inline constexpr std::size_t kSamplesPerStretch = 30;
/// Under one voxel the scan did not resolve the wall: resampling cannot bring it back (on
/// eccentric canals with a wall of 0.85–0.9 voxels, R still dips into the canal at the advised
/// voxel size), so `thin_wall` then advises no voxel size.
inline constexpr double kUnresolvedWallVoxels = 1.0;
inline bool WallThickness::resolved() const {
    return std::min(medianVoxels, thinnestVoxels) >= kUnresolvedWallVoxels;
}
inline bool WallThickness::thin() const {
    return samples > 0 && (medianVoxels < kThinWallVoxels || thinnestVoxels < kThinStretchVoxels);
}
WallThickness wallThicknessUnder(const CtGrid& ct, const MaskGrid& frontOnBone, float rho0, int stretchVoxels,
                                 std::size_t maxSamples = 10000);
/// The voxel size the `thin_wall` warning advises: half the current one, and at most a third
/// of the wall, rounded down to 0.01 mm (on the sweep's 1.5 mm cortices at 0.85–1.0 mm voxels,
/// resampled so, the front and R pass every check).
double advisedVoxelSizeForWall(double wallMm, double voxelMm);

struct HoleFillingResult {
    MaskGrid::Ptr frontBetweenCaps;  ///< Ẑ
    MaskGrid::Ptr frontOnBone;       ///< K = Ẑ ∩ M
    MaskGrid::Ptr holePatch;         ///< H = Ẑ \ K
    /// The voxels the edit gave the value of the nearest point of K: H, or with flush patches
    /// (H \ patchRemoved) ∪ patchAdded.
    MaskGrid::Ptr patch;
    MaskGrid::Ptr patchRemoved;      ///< flush patches: front voxels standing above the wall
    MaskGrid::Ptr patchAdded;        ///< flush patches: the dimples of the front over holes
    /// The outermost layer of the final solid between the caps: Ẑ, corrected by the flush
    /// patches; when trimming by the planes, with the bone voxels within 2 voxels of a plane
    /// (either side) that face the exterior air, near the rest of the layer. R is the part of
    /// the iso-surface whose inside voxel lies in this layer (then cut by the planes).
    MaskGrid::Ptr surfaceLayer;
    /// Trimming by the planes: the air voxels behind the planes (within 4 voxels)
    /// reached from the exterior air, which the edit gave back their CT values (a cap holds
    /// every point of its box, bone and air, and the front stops around it).
    MaskGrid::Ptr airRestored;
    CtGrid::Ptr ctFilled;            ///< the edited CT, "ct_filled"
    float fillValue = 0.0f;          ///< ρ1 used
    WallThickness wall;              ///< how thick the bone under R is (wallThicknessUnder(K))
};

/// @brief Ẑ by the propagation of §3 over Z (seeds: Z within δ in front of π_s near p_s;
/// barrier: Z within δ behind π_s, within δ in front of π_e, and in the caps; 26-connected;
/// within ⌈δ/Δg⌉ + 1 voxels of M, so a neighbouring bone the front also wraps is not reached),
/// K = Ẑ ∩ M, H = Ẑ \ K, then the CT edit: ρ(p) := ρ(nearest point of K) for p ∈ H, and ρ := ρ1
/// wherever ρ < ρ0 and φ < 0 (slip 11). With `flushPatches`, before the edit: front voxels
/// outside M that a closing of M by a ball of diameter δ does not reach, and that connect to
/// the air within ⌈δ/2Δg⌉ steps, leave the solid; voxels of that closing next to H join it.
/// With `Trim::Planes`, after the edit: the air just behind each plane connected to the
/// exterior air (6-neighbours, not from farther behind) gets its CT values back, and the
/// surface layer gains the band across each plane that R's cut needs.
/// @throw InvalidInput if ρ1 < ρ0 or Ẑ comes out empty; Cancelled on a stop.
HoleFillingResult fillHoles(const HoleFillingInputs& inputs, const HoleFillingParams& params,
                            Progress& progress = Progress::none());

/// Bounded smoothing of R (the authors name its rough edges as a weakness).
struct SmoothingParams {
    double maxDisplacementVoxels = 0.25;  ///< no vertex moves farther than this from where it was
    int iterations = 10;                  ///< Taubin λ/μ pairs
};
struct SmoothingReport {
    double maxDisplacementMm = 0.0;
    double meanDisplacementMm = 0.0;
};
/// @brief Taubin smoothing (λ = 0.5, μ = −0.53) of interior vertices; boundary vertices stay.
/// Each vertex's total displacement is clamped to the bound.
SmoothingReport smoothBounded(Mesh& mesh, double voxelSizeMm, const SmoothingParams& params);

}  // namespace engine
