// SPDX-License-Identifier: Apache-2.0
// The only code that knows the order of the stages.
#pragma once

#include "engine/cutting/cutting_plane.h"
#include "engine/cutting/region.h"
#include "engine/evolution/outer_front.h"
#include "engine/holes/hole_filling.h"
#include "engine/io/ct_volume.h"
#include "engine/meshing/dual_contouring.h"
#include "engine/meshing/mesh_quality.h"
#include "engine/pipeline/stage_log.h"
#include "engine/volume/bone_mask.h"

#include <limits>
#include <optional>
#include <string>

namespace engine {

/// Load → χ → B: the volume stages every command starts with.
struct VolumeJob {
    std::string ctPath;
    CtLoadParams load;            ///< boneBandThreshold is set from `threshold`
    ThresholdParams threshold;
};

struct VolumeStages {
    CtHeader header;
    CtGrid::Ptr ct;
    ChiGrid::Ptr chi;
    MaskGrid::Ptr boundary;
};

/// @throw InvalidInput if no voxel reaches the threshold (naming the CT's maximum).
VolumeStages runVolumeStages(const VolumeJob& job, StageLog& log, Progress& progress);

/// Volume stages + the iso-surface T with its relation g.
struct MeshResult {
    VolumeStages volume;
    SurfaceMesh surface;
    MeshQuality quality;
    std::size_t selfIntersections = 0;  ///< countMeshSelfIntersections
};
MeshResult runMesh(const VolumeJob& job, StageLog& log, Progress& progress);

/// The LPS point of triangle t of the mesh `ctfix mesh` writes for these volume stages:
/// the centre of g(t), the paper's way of picking (p = g(t), §3).
/// @throw InvalidInput if t is not a triangle of that mesh.
Vec3d pointOfTriangle(const VolumeStages& volume, float threshold, long long t, const std::string& name);

/// Two picks (LPS mm) → snapped picks, optimal cutting planes, N(π_s), N(π_e), M, C_s, C_e.
struct CutResult {
    Pick start, end;
    CuttingPlane planeStart, planeEnd;
    PlaneNeighbourhood neighbourhoodStart, neighbourhoodEnd;
    MaskGrid::Ptr planeStartNeighbourhood, planeEndNeighbourhood;  ///< N(π), both sides, as grids
    MaskGrid::Ptr region, capStart, capEnd;
    NormalGrid::Ptr normals;  ///< n on the boundary points near the picks
    std::vector<std::string> warnings;
};
CutResult runCut(const VolumeStages& volume, const Vec3d& startLps, const Vec3d& endLps,
                 const CuttingParams& params, StageLog& log, Progress& progress);

/// Which implementation of §4 to run.
enum class FrontEngine { Sparse, DenseReference };

/// How much of M (the bone's boundary points between the planes) the level set cut away: a δ
/// too large for the bone makes the front erode it (its support box spans the bone's curvature)
/// and R then covers only part of the bone, or none of its outer wall.
struct BoneErosion {
    std::size_t regionPoints = 0;  ///< |M|
    std::size_t eroded = 0;        ///< points of M outside the final front (φ ≥ 0)
    double boneWidthMm = 0.0;      ///< the bone's width at the planes (twice the mean largest distance of N(π) from its centre)
    double fraction() const { return regionPoints ? double(eroded) / double(regionPoints) : 0.0; }
};

/// The largest δ the level set can use on a bone this wide without cutting into it: a third of
/// its width rounded down to 0.1 mm, at least 2 voxels (rounded up to 0.1 mm). Measured on the sweep's tubes: δ up to
/// about 0.3 of the width bridges an opening of δ − Δg; above about 0.4 the bone erodes.
double largestUsefulHoleDiameterMm(double boneWidthMm, double voxelSizeMm);

/// More than this fraction of M eroded is reported (`bone_eroded`).
inline constexpr double kErodedRegionWarning = 0.05;

/// The level set of §4 between the caps of `cut`, and its leak check.
struct FrontStageResult {
    OuterFrontResult front;
    FrontInputs inputs;       ///< what the level set read (grids owned by the volume stages and cut)
    MaskGrid::Ptr watch;      ///< where termination is judged (M dilated by ⌈δ/Δg⌉ + 1, δ inside the planes)
    std::vector<FrontLeak> leaks;  ///< the front reached an inner surface (front_leak warnings)
    BoneErosion erosion;
};
FrontStageResult runOuterFront(const VolumeStages& volume, const CutResult& cut, const OuterFrontParams& params,
                               FrontEngine engine, StageLog& log, Progress& progress);

/// §5: Ẑ, K, H, the edited CT, and R — the triangles of its iso-surface whose inside voxel is in Ẑ.
struct OuterSurfaceResult {
    HoleFillingResult holes;
    ChiGrid::Ptr chiFilled;      ///< χ of the edited CT
    SurfaceMesh surface;         ///< R with its relation g (its largest connected piece)
    std::size_t droppedTriangles = 0;  ///< in smaller pieces (dust: single air voxels the front left)
    MeshQuality quality;
    std::optional<SmoothingReport> smoothing;
    /// Trimming by the planes: the largest distance of a boundary vertex of R to the nearer
    /// plane, mm (single-precision rounding; NaN when trimmed by the caps).
    double boundaryOffPlaneMm = std::numeric_limits<double>::quiet_NaN();
    /// Trimming by the planes: small holes the cut left in a plane, closed in it.
    std::size_t planeHolesClosed = 0;
    std::size_t selfIntersections = 0;  ///< of R (countMeshSelfIntersections)
};
/// R's cut: vertices nearer than this (in voxels) to a plane are moved onto it first.
inline constexpr double kPlaneSnapVoxels = 1e-3;
/// The largest distance of a boundary vertex of `mesh` (LPS mm) to the nearer of two
/// index-space planes, mm; 0 for a closed mesh.
double boundaryDistanceToPlanes(const Mesh& mesh, const openvdb::math::Transform& xform, const Plane& start,
                                const Plane& end);
OuterSurfaceResult runOuterSurface(const VolumeStages& volume, const CutResult& cut, const FrontStageResult& front,
                                   const HoleFillingParams& params, const std::optional<SmoothingParams>& smoothing,
                                   StageLog& log, Progress& progress);

}  // namespace engine
