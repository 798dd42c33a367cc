// SPDX-License-Identifier: Apache-2.0
#include "engine/pipeline/pipeline.h"

#include "engine/core/errors.h"
#include "engine/core/mask_ops.h"
#include "engine/core/volume_info.h"
#include "engine/meshing/plane_clip.h"
#include "engine/meshing/self_intersections.h"

#include <tbb/parallel_invoke.h>
#include <openvdb/tools/Count.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>

#include <algorithm>
#include <sstream>

namespace engine {

VolumeStages runVolumeStages(const VolumeJob& job, StageLog& log, Progress& progress) {
    validate(job.threshold);
    VolumeStages v;
    CtLoadParams load = job.load;
    load.boneBandThreshold = job.threshold.boneThreshold;
    auto source = openCtSource(job.ctPath, load);
    v.header = source->header();
    {
        const auto& d = v.header.geometry.dims;
        if (d[0] < 2 || d[1] < 2 || d[2] < 2) {
            std::ostringstream msg;
            msg << job.ctPath << ": " << d[0] << " x " << d[1] << " x " << d[2]
                << " voxels is not a 3-D volume (a single slice or line); a CT series of at least two "
                   "slices is needed";
            throw InvalidInput(msg.str());
        }
    }
    v.ct = log.run("load", [&] { return buildCtGrid(*source, load, progress); });
    source.reset();
    v.chi = log.run("threshold", [&] { return threshold(*v.ct, job.threshold, progress); });
    if (v.chi->empty()) {
        const auto lo = v.ct->metaValue<float>("ct_min_hu"), hi = v.ct->metaValue<float>("ct_max_hu");
        std::ostringstream msg;
        msg << "--threshold " << job.threshold.boneThreshold << " HU: no voxel of " << job.ctPath
            << " reaches it (CT values range from " << lo << " to " << hi
            << " HU); choose a lower bone threshold";
        throw InvalidInput(msg.str());
    }
    v.boundary = log.run("boundary", [&] { return boundaryPoints(*v.chi, progress); });
    return v;
}

MeshResult runMesh(const VolumeJob& job, StageLog& log, Progress& progress) {
    MeshResult r;
    r.volume = runVolumeStages(job, log, progress);
    DualContouringParams dc;
    dc.isoValue = job.threshold.boneThreshold;
    r.surface = log.run("mesh", [&] { return dualContour(*r.volume.ct, *r.volume.chi, dc, nullptr, progress); });
    r.quality = analyzeMesh(r.surface.mesh);
    r.selfIntersections = log.run("self-intersections", [&] { return countMeshSelfIntersections(r.surface.mesh); });
    return r;
}

Vec3d pointOfTriangle(const VolumeStages& volume, float threshold, long long t, const std::string& name) {
    DualContouringParams dc;
    dc.isoValue = threshold;
    const SurfaceMesh mesh = dualContour(*volume.ct, *volume.chi, dc);
    if (t < 0 || std::uint64_t(t) >= mesh.mesh.triangles.size()) {
        std::ostringstream msg;
        msg << name << " " << t << " does not exist: the mesh of this CT at --threshold "
            << threshold << " has " << mesh.mesh.triangles.size()
            << " triangles (indices refer to the mesh `ctfix mesh` writes with the same --ct, "
               "--threshold and --voxel-size)";
        throw InvalidInput(msg.str());
    }
    return volume.ct->transform().indexToWorld(mesh.relation.insideVoxel(std::size_t(t)));
}

namespace {
MaskGrid::Ptr maskOf(const openvdb::GridBase& like, const PlaneNeighbourhood& n, const std::string& name,
                     const Plane& plane, const openvdb::math::Transform& xform) {
    auto grid = emptyMaskLike(like, name);
    auto acc = grid->getAccessor();
    for (const Coord& c : n.front) acc.setValueOn(c, true);
    for (const Coord& c : n.back) acc.setValueOn(c, true);
    grid->insertMeta("plane_point_lps_mm", openvdb::Vec3DMetadata(xform.indexToWorld(plane.point)));
    grid->insertMeta("plane_normal_lps", openvdb::Vec3DMetadata(normalToWorld(xform, plane.normal)));
    return grid;
}
}  // namespace

CutResult runCut(const VolumeStages& volume, const Vec3d& startLps, const Vec3d& endLps,
                 const CuttingParams& params, StageLog& log, Progress& progress) {
    const double h = uniformVoxelSize(*volume.ct, "cut");
    validate(params, h);
    CutResult r;
    log.run("picks", [&] {
        r.start = snapPick(*volume.boundary, startLps, params, "start");
        r.end = snapPick(*volume.boundary, endLps, params, "end");
        checkPickPair(*volume.chi, r.start, r.end, params);
    });
    r.normals = log.run("normals", [&] {
        // n only where the plane search looks: B in the search boxes around the picks.
        const int half = int(std::ceil(params.searchRadiusMm / h));
        auto where = emptyMaskLike(*volume.boundary, "near_picks");
        for (const Pick* p : {&r.start, &r.end}) {
            const auto part = clippedCopy(*volume.boundary, CoordBBox(p->voxel - Coord(half), p->voxel + Coord(half)));
            where->tree().topologyUnion(part->tree());
        }
        return boundaryNormals(*volume.ct, *where, NormalParams{}, progress);
    });
    log.run("cutting planes", [&] {
        // The two picks' searches are independent: side by side, so that each one's serial
        // part (the refinement's fixed-point iteration) overlaps the other's work.
        tbb::parallel_invoke(
            [&] { r.planeStart = optimalCuttingPlane(*volume.chi, *volume.boundary, *r.normals, r.start.voxel, params, progress); },
            [&] { r.planeEnd = optimalCuttingPlane(*volume.chi, *volume.boundary, *r.normals, r.end.voxel, params, progress); });
        orientPlanes(r.planeStart, r.planeEnd);
        // N± by the oriented planes, from the N(π) each search found (flipping a normal
        // changes no |dis|, so the set is the same), not from a second load and flood.
        r.neighbourhoodStart = splitBySide(r.planeStart.plane, r.planeStart.neighbourhood);
        r.neighbourhoodEnd = splitBySide(r.planeEnd.plane, r.planeEnd.neighbourhood);
        std::vector<Coord>().swap(r.planeStart.neighbourhood);  // kept once, split
        std::vector<Coord>().swap(r.planeEnd.neighbourhood);
    });
    const auto& xf = volume.ct->transform();
    r.planeStartNeighbourhood = maskOf(*volume.boundary, r.neighbourhoodStart, "plane_start_neighborhood", r.planeStart.plane, xf);
    r.planeEndNeighbourhood = maskOf(*volume.boundary, r.neighbourhoodEnd, "plane_end_neighborhood", r.planeEnd.plane, xf);
    for (const auto* p : {&r.planeStart, &r.planeEnd}) {
        const std::string which = p == &r.planeStart ? "start" : "end";
        if (p->reachedSearchBox)
            r.warnings.push_back("the bone at the " + which + " pick is wider than the search box; N(π) was cut off at its edge");
        if (p->refinementFellBack)
            r.warnings.push_back("the refined plane search at the " + which +
                                 " pick did not converge near the best of the paper's 30° samples, so the plane is that "
                                 "sample: the plane the paper's method gives (the same as with --plane-search paper)");
    }
    // The barrier must separate the two sides: the planes' slabs may not overlap on the bone.
    if (r.planeStart.plane.signedDistance(r.end.voxel) < params.holeDiameterMm / h ||
        r.planeEnd.plane.signedDistance(r.start.voxel) > -params.holeDiameterMm / h)
        r.warnings.push_back("the cutting planes come within δ of each other's pick; the region "
                             "between them may be thin or empty");
    log.run("region", [&] {
        const RegionResult region = extractRegion(*volume.boundary, r.neighbourhoodStart, r.neighbourhoodEnd,
                                                  r.start, r.end, params);
        r.region = region.region;
        if (region.reachedWorkBox)
            r.warnings.push_back("the region M reached the edge of the working box around the picks "
                                 "(the bone there is wider than the search radius)");
    });
    log.run("caps", [&] {
        const double delta = params.holeDiameterMm / h;
        r.capStart = endCap(*volume.boundary, r.neighbourhoodStart.back, r.planeStart.plane, delta, true, "cap_start");
        r.capEnd = endCap(*volume.boundary, r.neighbourhoodEnd.front, r.planeEnd.plane, delta, false, "cap_end");
    });
    if (r.region->empty()) throw InvalidInput("cut: the region between the cutting planes is empty");
    return r;
}

double largestUsefulHoleDiameterMm(double boneWidthMm, double voxelSizeMm) {
    // Rounded down to 0.1 mm, but never below the 2 voxels cutting needs (rounded up).
    const double third = std::floor(boneWidthMm / 3.0 * 10.0 + 1e-9) / 10.0;
    return std::max(third, std::ceil(2.0 * voxelSizeMm * 10.0 - 1e-9) / 10.0);
}

FrontStageResult runOuterFront(const VolumeStages& volume, const CutResult& cut, const OuterFrontParams& params,
                               FrontEngine engine, StageLog& log, Progress& progress) {
    FrontStageResult r;
    FrontInputs in;
    in.chi = volume.chi.get();
    in.region = cut.region.get();
    in.capStart = cut.capStart.get();
    in.capEnd = cut.capEnd.get();
    // Termination watches the part of the front that can become R, away from the caps: within
    // ⌈δ/Δg⌉ + 1 voxels of M (the domain of Ẑ, §5) and at least δ inside both planes. The caps
    // hold every point of their box, bone and air, so next to them (a W box reaches δ) a bone
    // point's support is lowered by the caps' frozen air; such points give way one at a time,
    // every τ_max + 1 steps, for as long as the bone beyond the caps erodes, which does not
    // change R. Where the planes are closer than 2δ, the watch is everything between them.
    auto watch = cut.region->deepCopy();
    const double h = volume.chi->voxelSize()[0];
    openvdb::tools::dilateActiveValues(watch->tree(), int(std::ceil(params.holeDiameterMm / h)) + 1,
                                       openvdb::tools::NN_FACE_EDGE_VERTEX, openvdb::tools::IGNORE_TILES);
    const auto clipped = [&](const MaskGrid& grid, double margin) {
        const Plane& ps = cut.planeStart.plane;
        const Plane& pe = cut.planeEnd.plane;
        auto out = grid.deepCopy();
        openvdb::tree::LeafManager<MaskTree> leaves(out->tree());
        leaves.foreach([&](MaskTree::LeafNodeType& leaf, std::size_t) {
            for (auto it = leaf.beginValueOn(); it; ++it) {
                const Coord c = it.getCoord();
                if (!(ps.signedDistance(c) >= margin && pe.signedDistance(c) < -margin)) it.setValueOff();
            }
        });
        openvdb::tools::pruneInactive(out->tree());
        return out;
    };
    {
        auto inner = clipped(*watch, params.holeDiameterMm / h);
        watch = inner->empty() ? clipped(*watch, 0.0) : inner;
    }
    in.watch = watch.get();
    r.watch = watch;
    r.front = log.run("level set", [&] {
        return engine == FrontEngine::Sparse ? evolveOuterFront(in, params, progress)
                                             : evolveOuterFrontDense(in, params, progress);
    });
    r.inputs = in;
    r.leaks = log.run("leak check", [&] {
        // The eroded part of M, and the bone's width at the planes (for the advice).
        std::size_t points = 0, eroded = 0;
        auto insideAcc = r.front.inside->getConstAccessor();
        for (auto it = cut.region->cbeginValueOn(); it; ++it, ++points) eroded += !insideAcc.isValueOn(it.getCoord());
        r.erosion.regionPoints = points;
        r.erosion.eroded = eroded;
        double radii = 0.0;
        int planes = 0;
        const std::pair<const PlaneNeighbourhood*, const Plane*> cuts[] = {{&cut.neighbourhoodStart, &cut.planeStart.plane},
                                                                            {&cut.neighbourhoodEnd, &cut.planeEnd.plane}};
        for (const auto& [n, plane] : cuts) {
            Vec3d centre(0.0);
            std::size_t count = 0;
            for (const auto* side : {&n->front, &n->back})
                for (const Coord& c : *side) centre += c.asVec3d(), ++count;
            if (count == 0) continue;
            centre /= double(count);
            double far = 0.0;  // in the plane: N(π) is a slab 2δ thick
            for (const auto* side : {&n->front, &n->back})
                for (const Coord& c : *side) {
                    const Vec3d d = c.asVec3d() - centre;
                    far = std::max(far, (d - plane->normal * d.dot(plane->normal)).length());
                }
            radii += far;
            ++planes;
        }
        r.erosion.boneWidthMm = planes ? 2.0 * radii / planes * h : 0.0;
        auto leaks = detectFrontLeaks(in, r.front);
        for (FrontLeak& leak : leaks)
            leak.bridgeable = leak.bridgingHoleDiameterMm > 0.0 &&
                              (r.erosion.boneWidthMm <= 0.0 ||
                               leak.bridgingHoleDiameterMm <= largestUsefulHoleDiameterMm(r.erosion.boneWidthMm, h));
        return leaks;
    });
    return r;
}

namespace {
/// The half-space in front of an index-space plane (behind it with sign −1), in LPS mm.
HalfSpace worldHalfSpace(const openvdb::math::Transform& xform, const Plane& p, double sign = 1.0) {
    return HalfSpace{xform.indexToWorld(p.point), normalToWorld(xform, p.normal) * sign};
}
}  // namespace

double boundaryDistanceToPlanes(const Mesh& mesh, const openvdb::math::Transform& xform, const Plane& start,
                                const Plane& end) {
    const HalfSpace s = worldHalfSpace(xform, start), e = worldHalfSpace(xform, end);
    double worst = 0.0;
    for (std::uint32_t v : boundaryVertices(mesh)) {
        const Vec3d x(mesh.points[v]);
        worst = std::max(worst, std::min(std::abs(s.signedDistance(x)), std::abs(e.signedDistance(x))));
    }
    return worst;
}

OuterSurfaceResult runOuterSurface(const VolumeStages& volume, const CutResult& cut, const FrontStageResult& front,
                                   const HoleFillingParams& params, const std::optional<SmoothingParams>& smoothing,
                                   StageLog& log, Progress& progress) {
    OuterSurfaceResult r;
    const double h = uniformVoxelSize(*volume.ct, "outer surface");
    HoleFillingInputs in;
    in.ct = volume.ct.get();
    in.region = cut.region.get();
    in.capStart = cut.capStart.get();
    in.capEnd = cut.capEnd.get();
    in.planeStart = &cut.planeStart.plane;
    in.planeEnd = &cut.planeEnd.plane;
    in.front = front.front.front.get();
    in.inside = front.front.inside.get();
    in.pickStart = cut.start.voxel;
    r.holes = log.run("hole filling", [&] { return fillHoles(in, params, progress); });
    r.surface = log.run("outer surface", [&] {
        ThresholdParams t;
        t.boneThreshold = params.boneThreshold;
        r.chiFilled = threshold(*r.holes.ctFilled, t, progress);
        r.chiFilled->setName("chi_filled");
        DualContouringParams dc;
        dc.isoValue = params.boneThreshold;
        SurfaceMesh layer = dualContour(*r.holes.ctFilled, *r.chiFilled, dc, r.holes.surfaceLayer.get(), progress);
        if (params.trim == HoleFillingParams::Trim::Planes) {
            const auto& xform = volume.ct->transform();
            // π_s's normal points into the section, π_e's out of it.
            const std::vector<HalfSpace> section = {worldHalfSpace(xform, *in.planeStart),
                                                    worldHalfSpace(xform, *in.planeEnd, -1.0)};
            ClippedMesh clipped = clipToHalfSpaces(layer.mesh, section, kPlaneSnapVoxels * h);
            // A wall that folds across a plane within a voxel or two leaves a small hole on it;
            // holes up to δ wide are what the level set bridges too.
            r.planeHolesClosed = closeSmallPlanarHoles(clipped, section, params.holeDiameterMm, kPlaneSnapVoxels * h);
            layer.mesh = std::move(clipped.mesh);
            layer.sourceTriangle = std::move(clipped.sourceTriangle);
        }
        // R is one surface: smaller pieces are islands of a voxel or two that the front left
        // in the air next to the bone, edited into bone by step 1 of §5.
        return keepLargestComponent(layer, &r.droppedTriangles);
    });
    if (params.trim == HoleFillingParams::Trim::Planes)
        r.boundaryOffPlaneMm = boundaryDistanceToPlanes(r.surface.mesh, volume.ct->transform(), *in.planeStart, *in.planeEnd);
    if (smoothing)
        r.smoothing = log.run("smoothing", [&] {
            return smoothBounded(r.surface.mesh, h, *smoothing);
        });
    r.quality = analyzeMesh(r.surface.mesh);
    r.selfIntersections = log.run("self-intersections", [&] { return countMeshSelfIntersections(r.surface.mesh); });
    return r;
}

}  // namespace engine
