// SPDX-License-Identifier: Apache-2.0
// Picks and optimal cutting planes (paper §3, Eq. 3.1).
#pragma once

#include "engine/core/grid_types.h"
#include "engine/core/plane.h"
#include "engine/core/progress.h"

#include <string>
#include <vector>

namespace engine {


enum class PlaneSearch {
    Paper,   ///< the hemisphere of normals sampled every 30° in θ and φ (§3)
    Refined  ///< from the best sample, the least-squares fixed point of ROSA (the paper's ref. [9])
};

struct CuttingParams {
    double holeDiameterMm = 2.5;  ///< δ [mm]: half-thickness of the slab of N(π) (§3), cap thickness (§4.3)
    PlaneSearch search = PlaneSearch::Refined;
    double paperStepDeg = 30.0;        ///< sampling step of the paper's hemisphere
    double refinedToleranceDeg = 0.25; ///< final step of the refined search
    /// N(π) is looked for within a box of this half-size around the pick [mm]; the report warns
    /// if the neighbourhood reaches the box (a bone wider than the box).
    double searchRadiusMm = 50.0;
    double maxSnapVoxels = 4.0;  ///< a pick farther than this from any boundary point is refused
};
/// @throw InvalidInput naming the parameter if out of range for voxel size Δg.
void validate(const CuttingParams& params, double voxelSizeMm);

/// A user pick snapped to the nearest boundary point of the bone.
struct Pick {
    Vec3d lps{0.0};        ///< as given (LPS mm)
    Coord voxel;           ///< the boundary point p it snapped to
    double snapDistanceMm = 0.0;
};

/// @brief Snap a pick (LPS mm) to the nearest point of B.
/// @throw InvalidInput if it is outside the volume or farther than maxSnapVoxels from B
///   (the message says which pick, `name`, and by how much).
Pick snapPick(const MaskGrid& boundary, const Vec3d& lps, const CuttingParams& params,
              const std::string& name);

/// @brief Check two picks can bound a region: on one connected bone (χ, 26-connected, within
/// the box spanned by the picks and the search radius) and at least 2δ apart.
/// @throw InvalidInput otherwise, with the distances.
void checkPickPair(const ChiGrid& chi, const Pick& start, const Pick& end, const CuttingParams& params);

/// The optimal cutting plane at a pick and how it was found.
struct CuttingPlane {
    Plane plane;                    ///< index space; normal oriented by orientPlanes()
    Coord pick;
    double objective = 0.0;         ///< Σ over N(π) of |⟨v, n⟩| (Eq. 3.1)
    std::size_t neighbourhoodSize = 0;  ///< |N(π)|
    /// N(π) of `plane`, in flood order (the same set for either orientation of the normal).
    /// runCut() empties it once it is split into CutResult::neighbourhoodStart / End.
    std::vector<Coord> neighbourhood;
    int evaluations = 0;            ///< candidate normals evaluated
    bool reachedSearchBox = false;  ///< N(π) touched the search box (the bone may be wider)
    /// Refined search only: it did not settle within its iteration limit, or moved farther from
    /// the best paper sample than the sampling step; the best sample was kept instead.
    bool refinementFellBack = false;
};

/// @brief π(p, v*) by Eq. 3.1: v* minimises Σ_{p_j ∈ N(π(p,v))} |⟨v, n(p_j)⟩| over the candidate
/// normals, N(π) = the boundary points within δ of π in the part of the bone that contains p
/// (χ 26-connected inside the slab, so a second bone crossing the slab does not count).
/// @param normals n on (at least) the boundary points near p.
CuttingPlane optimalCuttingPlane(const ChiGrid& chi, const MaskGrid& boundary, const NormalGrid& normals,
                                 const Coord& pick, const CuttingParams& params,
                                 Progress& progress = Progress::none());

/// Orient v_s towards p_e and v_e away from p_s (algorithm notes, slip 6).
void orientPlanes(CuttingPlane& start, CuttingPlane& end);

/// N(π) split by side: N+ (dis ≥ 0) and N− (dis < 0).
struct PlaneNeighbourhood {
    std::vector<Coord> front, back;
};
PlaneNeighbourhood planeNeighbourhood(const ChiGrid& chi, const MaskGrid& boundary, const Plane& plane,
                                      const Coord& pick, const CuttingParams& params);
/// N+ and N− of a known N(π) (e.g. `CuttingPlane::neighbourhood`), in its order.
PlaneNeighbourhood splitBySide(const Plane& plane, const std::vector<Coord>& neighbourhood);

/// Unit normal of an index-space direction in LPS.
Vec3d normalToWorld(const openvdb::math::Transform& xform, const Vec3d& indexDirection);

}  // namespace engine
