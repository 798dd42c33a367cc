// SPDX-License-Identifier: Apache-2.0
#include "tools/common/extract_job.h"

#include "engine/io/ct_writer.h"
#include "engine/io/markups.h"
#include "engine/io/segmentation_io.h"
#include "tools/common/fixture_job.h"

#include "engine/core/errors.h"
#include "engine/core/mask_ops.h"
#include "engine/core/volume_info.h"
#include "engine/volume/bone_mask.h"
#include "engine/io/markups.h"
#include "engine/io/mesh_io.h"
#include "engine/cutting/bone_sections.h"
#include "engine/io/vdb_io.h"
#include "engine/preview/render.h"
#include "tools/common/cli_helpers.h"
#include "tools/common/exit_codes.h"
#include "tools/common/previews.h"

#include <tbb/task_group.h>

#include <filesystem>
#include <map>
#include <optional>
#include <iostream>

namespace tools {

void ExtractJobOptions::add(CLI::App& sub) {
    ct.add(sub);
    picks.add(sub);
    cut.add(sub);
    front.add(sub);
    sub.add_option("--fill-value", fillValue, "ρ1: CT value written into sealed and filled points, HU (default ρ0 + 100)");
    sub.add_option("--patches", patches,
                   "Patches over the holes: 'flush' with the wall around them (default), or 'paper' (H exactly as §5)")
        ->check(CLI::IsMember({"flush", "paper"}));
    sub.add_option("--separate-bones", separateBones,
                   "on (default): a bone that touches the picked one between the planes (multiple_bones) is cut off "
                   "at the contact before M, beyond the picked bone's own radius; off: the paper's M, both bones")
        ->check(CLI::IsMember({"on", "off"}));
    sub.add_option("--trim", trim,
                   "Where R ends: cut exactly by the two cutting planes ('planes', default), or where the caps begin "
                   "('caps': §5's R, a voxel staircase around each plane)")
        ->check(CLI::IsMember({"planes", "caps"}));
    sub.add_option("--smooth", smooth,
                   "Smooth R, moving no vertex farther than this many voxels, in (0, 1]; 0.25 when given without "
                   "a value; off when not given")
        ->expected(0, 1)
        ->default_str("0.25");
    sub.add_flag("--no-stages", noStages,
                 "Do not write stages.vdb (every stage's grids, for vdb_view); for batch runs that need R only");
    sub.add_flag("--no-preview", noPreview, "Do not render the preview/ pictures");
}

void ExtractJobOptions::protectInputs(OutputSet& outputs) const {
    outputs.protectInput(ct.ct);
    if (!picks.picksFile.empty()) outputs.protectInput(picks.picksFile);
}

ExtractJobResult runExtractJob(const ExtractJobOptions& o, engine::Progress& progress) {
    o.picks.check();
    const engine::CuttingParams cutParams = o.cut.params();
    engine::OuterFrontParams frontParams = o.front.params(o.cut.holeDiameter);
    if (o.noStages && frontParams.snapshotEvery > 0)
        throw UsageError("--snapshot-every keeps φ and τ in stages.vdb, which --no-stages switches off: give one of them");
    frontParams.keepInitialPhi = !o.noStages;
    engine::validateVoxelIndependent(frontParams);  // before hours of work, like ρ1 below
    const engine::FrontEngine which = o.front.which();
    engine::HoleFillingParams holeParams;
    holeParams.boneThreshold = float(o.ct.threshold);
    holeParams.holeDiameterMm = o.cut.holeDiameter;
    if (std::isfinite(o.fillValue)) holeParams.fillValue = float(o.fillValue);
    holeParams.flushPatches = o.patches == "flush";
    holeParams.trim = o.trim == "caps" ? engine::HoleFillingParams::Trim::Caps : engine::HoleFillingParams::Trim::Planes;
    engine::resolveFillValue(holeParams);  // refuse a bad ρ1 before hours of work
    std::optional<engine::SmoothingParams> smoothing;
    if (!std::isnan(o.smooth)) {
        if (!(o.smooth > 0.0 && o.smooth <= 1.0))
            throw engine::InvalidInput("--smooth must be a displacement bound in (0, 1] voxels, got " + engine::formatNumber(o.smooth));
        smoothing.emplace();
        smoothing->maxDisplacementVoxels = o.smooth;
    }

    ExtractJobResult r;
    r.volume = engine::runVolumeStages(o.ct.job(), r.log, progress);
    const auto [startLps, endLps] = o.picks.resolve(r.volume, float(o.ct.threshold));
    r.cut = engine::runCut(r.volume, startLps, endLps, cutParams, r.log, progress);
    // One bone between the planes, and a shaft: χ's sections ⊥ the bone axis, the pieces M
    // reaches. Known before the level set, so that a later stage that fails on two bones says why.
    engine::SectionShape shape;
    engine::BoneProfile profile;  // the picked bone section by section, for the separation
    const double voxel = engine::uniformVoxelSize(*r.volume.ct, "sections");
    const double sectionStep = 0.5 / voxel, bridge = o.cut.holeDiameter / voxel;  // voxels
    r.log.run("bone sections", [&] {
        shape = engine::examineBoneSections(*r.volume.chi, *r.cut.region, r.cut.planeStart.plane,
                                            r.cut.planeEnd.plane, r.volume.ct->transform(), sectionStep, bridge,
                                            r.cut.start.voxel, r.cut.end.voxel, &profile);
    });
    nlohmann::json separation = {{"enabled", o.separateBones == "on"}, {"performed", false}};
    std::vector<nlohmann::json> separationWarnings;
    if (shape.multipleBones() && o.separateBones == "on") {
        // Departure from §3: the touching bone is cut off at the contact and taken out of the CT
        // (below ρ0) within the slab, then χ, B and the cut are made again.
        r.log.run("separation", [&] {
            r.separated = engine::separateTouchingBone(*r.volume.chi, *r.cut.region, r.cut.planeStart.plane,
                                                       r.cut.planeEnd.plane, profile,
                                                       bridge + 2.0);
        });
        const std::size_t removed = r.separated->activeVoxelCount();
        if (removed > 0) {
            const auto values = engine::cutOffValues(*r.volume.ct, *r.volume.chi, *r.separated, profile,
                                                     float(o.ct.threshold));
            auto ct = r.volume.ct->getAccessor();
            for (const auto& [c, v] : values) ct.setValue(c, std::min(ct.getValue(c), v));
            engine::ThresholdParams tp;
            tp.boneThreshold = float(o.ct.threshold);
            r.volume.chi = r.log.run("threshold", [&] { return engine::threshold(*r.volume.ct, tp, progress); });
            r.volume.boundary = r.log.run("boundary", [&] { return engine::boundaryPoints(*r.volume.chi, progress); });
            try {
                r.cut = engine::runCut(r.volume, startLps, endLps, cutParams, r.log, progress);
            } catch (const engine::InvalidInput& e) {
                // The picks no longer reach one bone: the cut-off took what joined them.
                throw engine::InvalidInput(
                    std::string(e.what()) + "\nthis came after cutting off a bone that touches the picked one (" +
                    std::to_string(removed) + " voxels beyond the picked bone's own radius, --separate-bones on): "
                    "the picks may lie on two bones that touch, or the bone there is not a shaft; pick both points "
                    "on one bone's shaft, away from where it touches another, or give --separate-bones off");
            }
            const engine::SectionShape before = shape;
            r.log.run("bone sections", [&] {
                shape = engine::examineBoneSections(*r.volume.chi, *r.cut.region, r.cut.planeStart.plane,
                                                    r.cut.planeEnd.plane, r.volume.ct->transform(), sectionStep,
                                                    bridge, r.cut.start.voxel, r.cut.end.voxel);
            });
            separation["performed"] = true;
            separation["voxels"] = removed;
            separation["sections_before"] = sectionShapeJson(before);
            separationWarnings.push_back(
                {{"code", "bones_separated"},
                 {"message", "a bone touching the picked one between the planes was cut off at the contact (" +
                                 std::to_string(removed) + " voxels taken out of the CT, grid 'separated' in "
                                 "stages.vdb): R covers the picked bone only, with a cut face where they touched; "
                                 "check it, or give --separate-bones off for the paper's M"}});
        }
    }
    const std::vector<nlohmann::json> shapeWarnings = sectionShapeWarnings(shape);
    try {
        r.front = engine::runOuterFront(r.volume, r.cut, frontParams, which, r.log, progress);
        r.surface = engine::runOuterSurface(r.volume, r.cut, r.front, holeParams, smoothing, r.log, progress);
    } catch (const engine::InvalidInput& e) {
        if (shapeWarnings.empty()) throw;
        throw engine::InvalidInput(std::string(e.what()) + "\nthe likely cause (" +
                                   shapeWarnings.front()["code"].get<std::string>() + "): " +
                                   shapeWarnings.front()["message"].get<std::string>());
    }

    nlohmann::json warnings = nlohmann::json::array();
    for (const auto& w : r.cut.warnings) warnings.push_back({{"code", "cutting"}, {"message", w}});
    const auto& f = r.front.front;
    if (!f.converged)
        warnings.push_back({{"code", "iteration_cap"},
                            {"message", "the level set hit the iteration cap (" + std::to_string(f.params.maxIterations) +
                                            " steps) before it stopped moving; R may be incomplete"}});
    const engine::BoneErosion& erosion = r.front.erosion;
    for (const auto& leak : r.front.leaks)
        warnings.push_back(frontLeakWarning(leak, f.params.holeDiameterMm, erosion.boneWidthMm));
    if (erosion.fraction() > engine::kErodedRegionWarning)
        warnings.push_back(boneErodedWarning(erosion, f.params, !r.front.leaks.empty()));
    const engine::WallThickness& wall = r.surface.holes.wall;
    if (wall.thin())
        warnings.push_back(thinWallWarning(wall, engine::uniformVoxelSize(*r.volume.ct, "report")));
    const auto& q = r.surface.quality;
    const std::size_t crossings = r.surface.selfIntersections;
    if (q.components != 1 || q.boundaryLoops != 2 || !q.isManifold() || q.degenerateTriangles > 0 || crossings > 0)
        warnings.push_back({{"code", "surface_topology"},
                            {"message", "R is not one manifold tube with two boundary loops (" + std::to_string(q.components) +
                                            " components, " + std::to_string(q.boundaryLoops) + " loops, " +
                                            std::to_string(q.nonManifoldEdges) + " non-manifold edges, " +
                                            std::to_string(q.nonManifoldVertices) + " non-manifold vertices, " +
                                            std::to_string(q.degenerateTriangles) + " zero-area triangles, " +
                                            std::to_string(crossings) + " self-intersecting triangle pairs, as written)"}});

    nlohmann::json& rep = r.report;
    rep["command"] = "extract";
    rep["command_line"] = commandLine();
    rep["inputs"] = {{"ct", o.ct.ct},
                     {"format", engine::toString(r.volume.header.format)},
                     {"threshold_hu", o.ct.threshold},
                     {"voxel_size_mm", engine::uniformVoxelSize(*r.volume.ct, "report")},
                     {"picks", o.picks.describe()}};
    // What the reader noticed and did (other series, a UID fallback, a resampled stack, …).
    if (!r.volume.header.notes.empty()) rep["inputs"]["notes"] = r.volume.header.notes;
    rep["cut"] = toJson(r.cut, cutParams, r.volume.ct->transform());
    rep["level_set"] = toJson(f);
    rep["level_set"]["engine"] = o.front.engine;
    rep["level_set"]["eroded_region_fraction"] = erosion.fraction();
    rep["level_set"]["bone_width_mm"] = erosion.boneWidthMm;
    rep["hole_filling"] = {{"fill_value_hu", r.surface.holes.fillValue}, {"patches", o.patches}, {"trim", o.trim}};
    rep["hole_filling"]["wall_under_r"] = {
        {"median_mm", wall.medianMm},
        {"median_voxels", wall.medianVoxels},
        {"samples", wall.samples},
        {"thinnest_stretch", {{"median_mm", wall.thinnestMm},
                              {"median_voxels", wall.thinnestVoxels},
                              {"samples", wall.thinnestSamples},
                              {"centre_lps_mm", toJson(wall.thinnestAtLps)}}}};
    rep["counts"] = {{"boundary", engine::countVoxels(*r.volume.boundary)},
                     {"region", engine::countVoxels(*r.cut.region)},
                     {"front_between_caps", engine::countVoxels(*r.surface.holes.frontBetweenCaps)},
                     {"front_on_bone", engine::countVoxels(*r.surface.holes.frontOnBone)},
                     {"hole_patch", engine::countVoxels(*r.surface.holes.holePatch)},
                     {"patch", engine::countVoxels(*r.surface.holes.patch)},
                     {"patch_removed", r.surface.holes.patchRemoved ? engine::countVoxels(*r.surface.holes.patchRemoved) : 0},
                     {"patch_added", r.surface.holes.patchAdded ? engine::countVoxels(*r.surface.holes.patchAdded) : 0},
                     {"iterations", f.iterations}};
    rep["outer_surface"] = {{"triangles", q.triangles},
                            {"vertices", q.vertices},
                            {"components", q.components},
                            {"boundary_loops", q.boundaryLoops},
                            {"non_manifold_edges", q.nonManifoldEdges},
                            {"non_manifold_vertices", q.nonManifoldVertices},
                            {"coincident_vertices", q.coincidentVertices},
                            {"degenerate_triangles", q.degenerateTriangles},
                            {"self_intersections", r.surface.selfIntersections},
                            {"misoriented_edges", q.misorientedEdges},
                            {"dropped_island_triangles", r.surface.droppedTriangles},
                            {"area_mm2", q.area}};
    if (o.trim == "planes") {
        rep["outer_surface"]["boundary_off_plane_mm"] = r.surface.boundaryOffPlaneMm;
        rep["outer_surface"]["plane_holes_closed"] = r.surface.planeHolesClosed;
    }
    if (r.surface.smoothing)
        rep["outer_surface"]["smoothing"] = {{"max_displacement_bound_voxels", o.smooth},
                                             {"max_displacement_mm", r.surface.smoothing->maxDisplacementMm},
                                             {"mean_displacement_mm", r.surface.smoothing->meanDisplacementMm}};
    {
        const auto& planes = rep["cut"]["planes"];
        const auto v3 = [](const nlohmann::json& a) { return engine::Vec3d(a[0].get<double>(), a[1].get<double>(), a[2].get<double>()); };
        const engine::Vec3d axis = v3(planes["start"]["normal_lps"]) + v3(planes["end"]["normal_lps"]);
        if (axis.length() > 0.0) rep["outer_surface"]["size"] = surfaceSizeJson(r.surface.surface.mesh, axis.unit());
    }
    rep["bone_sections"] = sectionShapeJson(shape);
    rep["bone_sections"]["separation"] = separation;
    for (const auto& w : separationWarnings) warnings.push_back(w);
    for (const auto& w : shapeWarnings) warnings.push_back(w);
    rep["outputs"] = {{"stages_vdb", !o.noStages}, {"preview", !o.noPreview}};
    rep["warnings"] = warnings;
    return r;
}

void printOuterSurfaceSummary(const ExtractJobResult& r) {
    const auto& q = r.surface.quality;
    std::cout << "outer surface R: " << q.triangles << " triangles, " << q.components << " component(s), "
              << q.boundaryLoops << " boundary loop(s), "
              << (q.isManifold() && q.degenerateTriangles == 0 ? "manifold" : "NOT manifold")
              << (r.surface.selfIntersections ? ", " + std::to_string(r.surface.selfIntersections) + " self-intersecting triangle pairs"
                                              : "")
              << ", area " << q.area << " mm²\n";
    if (r.report["outer_surface"].contains("size")) {
        const auto& z = r.report["outer_surface"]["size"];
        std::cout << "R spans " << engine::formatNumber(z["length_along_axis_mm"].get<double>())
                  << " mm along the bone axis, section diameter " << engine::formatNumber(z["min_diameter_mm"].get<double>())
                  << "–" << engine::formatNumber(z["max_diameter_mm"].get<double>()) << " mm\n";
    }
    std::cout
              << "level set: " << r.front.front.iterations << " steps"
              << (r.front.front.converged ? "" : " (iteration cap)") << "\n";
}

std::string extractOutputList(const ExtractJobOptions& o) {
    std::string list = "outer_surface.stl, outer_surface.ply, picks.mrk.json, plane_start.mrk.json, plane_end.mrk.json";
    if (!o.noStages) list += ", stages.vdb, stages.seg.nrrd, ct_filled.nrrd";
    list += ", report.json, report.html";
    if (!o.noPreview) list += ", preview/";
    return list;
}

namespace {
/// τ as written to stages.vdb: a float grid of the same whole numbers of steps (exact in
/// float up to 2²⁴), so that every OpenVDB reader opens it; Debian's python3-openvdb has no
/// int32 grids, and its readAll() fails on a file holding one.
openvdb::FloatGrid::Ptr tauForFile(const engine::TauGrid& tau) {
    auto out = openvdb::FloatGrid::create(float(tau.background()));
    out->setTransform(tau.transform().copy());
    for (auto it = tau.beginMeta(); it != tau.endMeta(); ++it) out->insertMeta(it->first, *it->second);
    out->setName(tau.getName());
    out->setGridClass(openvdb::GRID_UNKNOWN);
    auto acc = out->getAccessor();
    for (auto it = tau.cbeginValueOn(); it; ++it) acc.setValue(it.getCoord(), float(*it));
    out->insertMeta("units", openvdb::StringMetadata("steps (waiting time τ, whole numbers)"));
    return out;
}

/// Every stage's grids for stages.vdb, each with the parameters as metadata.
openvdb::GridCPtrVec stageGrids(const ExtractJobOptions& o, const ExtractJobResult& r) {
    const auto& f = r.front.front;
    const auto& holes = r.surface.holes;
    const openvdb::FloatGrid::Ptr tau = tauForFile(*f.tau);
    openvdb::GridCPtrVec grids{r.volume.ct,      r.volume.chi,          r.volume.boundary,     r.cut.region,
                               r.cut.capStart,   r.cut.capEnd,          f.phiInitial,          f.phi,
                               f.front,          tau,                   holes.frontBetweenCaps, holes.holePatch,
                               holes.patch,      holes.surfaceLayer,    holes.ctFilled};
    if (holes.patchRemoved) grids.push_back(holes.patchRemoved);
    if (holes.patchAdded) grids.push_back(holes.patchAdded);
    if (holes.airRestored) grids.push_back(holes.airRestored);
    if (r.separated && !r.separated->empty()) grids.push_back(r.separated);
    for (const auto& s : f.snapshots) {
        grids.push_back(s.phi);
        grids.push_back(tauForFile(*s.tau));
    }
    // What each grid is, for whoever opens the file (docs/cli.md; docs/algorithm.md for the symbols).
    static const std::map<std::string, std::pair<const char*, const char*>> kDescribed = {
        {"ct", {"the CT, HU, on the cubic grid (LPS mm)", "HU"}},
        {"chi", {"χ: bone, ρ ≥ ρ0", ""}},
        {"boundary", {"B: bone voxels with a 6-neighbour outside the bone", ""}},
        {"region", {"M: the boundary points between the cutting planes connected to the picks", ""}},
        {"cap_start", {"C_s: the end cap behind π_s", ""}},
        {"cap_end", {"C_e: the end cap beyond π_e", ""}},
        {"phi_initial", {"φ(0): the initial sphere's level set, narrow band", "mm"}},
        {"phi", {"φ: the final level set (< 0 inside)", "mm"}},
        {"front", {"Z: the final front", ""}},
        {"tau", {"τ: each front point's waiting time", "steps"}},
        {"front_between_caps", {"Ẑ: the final front between the caps", ""}},
        {"hole_patch", {"H = Ẑ \\ M: the front over holes", ""}},
        {"patch", {"the voxels given the CT value of their nearest point of K", ""}},
        {"surface_layer", {"the voxels whose triangles form R", ""}},
        {"ct_filled", {"the edited CT around R (holes patched, inside filled)", "HU"}},
        {"patch_removed", {"flush patches: front voxels standing above the wall, removed", ""}},
        {"patch_added", {"flush patches: the dimples over holes, added", ""}},
        {"air_restored", {"trimming by the planes: air behind the planes given back its CT values", ""}},
        {"separated", {"the bone touching the picked one, cut off at the contact and taken below ρ0 in the CT", ""}},
    };
    for (const auto& g : grids) {
        auto* m = const_cast<openvdb::GridBase*>(g.get());
        m->insertMeta("ctfix_hole_diameter_mm", openvdb::DoubleMetadata(f.params.holeDiameterMm));
        m->insertMeta("ctfix_threshold_hu", openvdb::DoubleMetadata(o.ct.threshold));
        const std::string name = m->getName();
        const auto d = kDescribed.find(name.rfind("phi_", 0) == 0 && name != "phi_initial" ? "phi"
                                       : name.rfind("tau_", 0) == 0                         ? "tau"
                                                                                             : name);
        if (d != kDescribed.end()) {
            m->insertMeta("description", openvdb::StringMetadata(d->second.first));
            if (*d->second.second && !(*m)["units"]) m->insertMeta("units", openvdb::StringMetadata(d->second.second));
        }
    }
    for (openvdb::GridBase* g : std::initializer_list<openvdb::GridBase*>{f.phi.get(), tau.get(), f.front.get()}) {
        g->insertMeta("normal_alignment", openvdb::DoubleMetadata(f.params.normalAlignment));
        g->insertMeta("speed_mm_per_step", openvdb::DoubleMetadata(f.params.speedMm));
        g->insertMeta("tau_max_steps", openvdb::Int32Metadata(f.params.tauMax));
        g->insertMeta("support_threshold", openvdb::DoubleMetadata(f.params.supportThreshold));
    }
    return grids;
}

/// The box of the level set's initial sphere: "around" R, not the whole scan (meshing a
/// full-body skeleton for a picture would cost seconds and hundreds of MB).
engine::CoordBBox sphereBox(const ExtractJobResult& r) {
    const auto& f = r.front.front;
    const double reach = f.sphere.radiusVoxels + 2.0;
    return engine::CoordBBox(engine::Coord::floor(f.sphere.centre - engine::Vec3d(reach)),
                             engine::Coord::ceil(f.sphere.centre + engine::Vec3d(reach)));
}

/// The renders into the folder `preview` (made already), side by side; returns when all are
/// written, with the pictures and the display meshes for report.html.
PageContent writePreviews(const std::string& preview, const ExtractJobOptions& o, ExtractJobResult& r) {
    const auto& f = r.front.front;
    const auto& holes = r.surface.holes;
    const engine::Mesh& surfaceR = r.surface.surface.mesh;
    const engine::CoordBBox around = sphereBox(r);
    // Slices (of the sphere's box `around`): caps (green), φ's zero set (yellow outline), Ẑ (red), the patch (blue), R (orange).
    const std::vector<engine::MaskOverlay> overlays{
        {r.cut.capStart.get(), {0.1f, 0.8f, 0.2f}, 0.35f, false, "caps C_s, C_e"},
        {r.cut.capEnd.get(), {0.1f, 0.8f, 0.2f}, 0.35f, false, "caps C_s, C_e"},
        {f.inside.get(), {1.0f, 0.85f, 0.0f}, 1.0f, true, "level set φ < 0 (outline)"},
        {holes.frontBetweenCaps.get(), {1.0f, 0.2f, 0.1f}, 0.9f, false, "front between the caps Ẑ"},
        {holes.patch.get(), {0.2f, 0.5f, 1.0f}, 1.0f, false, "hole patch"}};
    const std::vector<engine::MeshSliceOverlay> curves{{&surfaceR, {1.0f, 0.55f, 0.0f}, "outer surface R"}};
    // Through a hole: the patch voxel nearest the middle of the patch.
    std::optional<engine::Coord> throughHole;
    if (!holes.patch->empty()) {
        engine::Vec3d mean(0.0);
        std::size_t n = 0;
        for (auto it = holes.patch->cbeginValueOn(); it; ++it, ++n) mean += it.getCoord().asVec3d();
        mean /= double(n);
        double bestD = std::numeric_limits<double>::max();
        for (auto it = holes.patch->cbeginValueOn(); it; ++it) {
            const double d = (it.getCoord().asVec3d() - mean).lengthSqr();
            if (d < bestD) {
                bestD = d;
                throughHole = it.getCoord();
            }
        }
    }
    // Slices through the middle of R: the voxel of R's area-weighted centroid.
    engine::Vec3d centroid(0.0);
    double area = 0.0;
    for (const auto& t : surfaceR.triangles) {
        const engine::Vec3d p0(surfaceR.points[t[0]]), p1(surfaceR.points[t[1]]), p2(surfaceR.points[t[2]]);
        const double ta = 0.5 * (p1 - p0).cross(p2 - p0).length();
        centroid += (p0 + p1 + p2) * (ta / 3.0);
        area += ta;
    }
    const engine::Coord middle =
        area > 0.0 ? engine::Coord::round(r.volume.ct->transform().worldToIndex(centroid / area))
                   : engine::Coord::round(f.sphere.centre);
    const double h = engine::uniformVoxelSize(*r.volume.ct, "preview");
    const engine::Vec3f colourR{0.94f, 0.55f, 0.08f}, colourBone{0.78f, 0.78f, 0.76f};
    const engine::RenderParams facing = engine::viewFacing(surfaceR);
    PageContent page;
    page.view = facing;  // the page opens as the pictures look at R
    page.meshes.resize(2);
    std::vector<PagePicture> meshPictures(2), stages, patch;
    // Every task reads only the results and the locals above, which outlive the group (its
    // destructor waits, also when an exception unwinds).
    tbb::task_group tasks;
    tasks.run([&] {
        meshPictures[0] = writeMeshPreview(preview, "outer-surface.png", "The outer surface R",
                                           {{&surfaceR, colourR, 0.0, 1.0f, "outer surface R"}}, facing,
                                           "R alone, seen from the side it faces");
        page.meshes[0] = pageMesh("R", "outer surface R", surfaceR, 150000, h, colourR);
        page.meshes[0].onTop = true;
        page.meshes[0].framed = true;
    });
    tasks.run([&] {
        // R on the bone around it (translucent: R shows also where other bone hides it).
        const engine::Mesh& all = boneAroundR(o, r);
        engine::RenderParams view = facing;
        view.frameLayers = {1};
        view.marginFraction = 0.18;
        // The picture and the page's copy side by side (the group's wait covers this task too).
        tasks.run([&] { page.meshes[1] = pageMesh("bone", "bone at the threshold", all, 100000, h, colourBone, 0.3f); });
        meshPictures[1] = writeMeshPreview(preview, "outer-surface-on-bone.png", "R on the bone around it",
                                           {{&all, colourBone, 0.0, 0.45f, "bone at the threshold (translucent)"},
                                            {&surfaceR, colourR, h, 1.0f, "outer surface R"}},
                                           view, "R on the iso-surface of the bone around it, which is drawn translucent");
    });
    tasks.run([&] {
        stages = writeSlicePreviews(preview, "stages", *r.volume.ct, middle, overlays, curves, around,
                                    "the stages through the middle of R");
    });
    if (throughHole)
        tasks.run([&] {
            patch = writeSlicePreviews(preview, "patch", *r.volume.ct, *throughHole, overlays, curves, around,
                                       "the stages through the middle of the hole patch");
        });
    tasks.wait();
    for (auto* list : {&meshPictures, &stages, &patch})
        for (auto& p : *list) page.pictures.push_back(std::move(p));
    return page;
}

engine::Vec3d jsonVec3(const nlohmann::json& a) {
    return engine::Vec3d(a[0].get<double>(), a[1].get<double>(), a[2].get<double>());
}

/// The side of the square a cutting plane is shown as: 1.6 × R's largest section diameter.
double planeDisplaySize(const nlohmann::json& report) {
    if (report.contains("outer_surface") && report["outer_surface"].contains("size"))
        return std::max(10.0, 1.6 * report["outer_surface"]["size"].value("max_diameter_mm", 25.0));
    return 40.0;
}

/// The cutting planes and the picks (given and snapped) from the report, for the 3D view.
void addCut(PageContent& page, const nlohmann::json& report, double voxelMm) {
    if (!report.contains("cut")) return;
    const auto& cut = report["cut"];
    const double size = planeDisplaySize(report);
    for (const char* end : {"start", "end"}) {
        if (cut.contains("planes") && cut["planes"].contains(end)) {
            const auto& p = cut["planes"][end];
            page.planes.push_back({std::string(end) + " plane", jsonVec3(p["point_lps_mm"]), jsonVec3(p["normal_lps"]), size});
        }
        if (cut.contains("picks") && cut["picks"].contains(end)) {
            const auto& k = cut["picks"][end];
            const double radius = std::max(0.6, 1.5 * voxelMm);
            if (k.contains("given_lps_mm"))
                page.markers.push_back({std::string(end) + " pick as given", jsonVec3(k["given_lps_mm"]), {0.75f, 0.1f, 0.75f}, radius});
            if (k.contains("snapped_lps_mm"))
                page.markers.push_back({std::string(end) + " pick snapped onto B", jsonVec3(k["snapped_lps_mm"]), {0.85f, 0.1f, 0.1f}, radius});
        }
    }
}
}  // namespace

const engine::Mesh& boneAroundR(const ExtractJobOptions& o, ExtractJobResult& r) {
    if (!r.boneAround) {
        engine::DualContouringParams dc;
        dc.isoValue = float(o.ct.threshold);
        r.boneAround = std::make_shared<const engine::Mesh>(
            engine::dualContour(*r.volume.ct, *engine::leavesOverlapping(*r.volume.chi, sphereBox(r)), dc).mesh);
    }
    return *r.boneAround;
}

void writeExtractOutputs(const std::string& dir, const ExtractJobOptions& o, ExtractJobResult& r,
                         PageContent* extra) {
    PageContent page;
    page.viewer = !o.noPreview;
    r.log.run("write", [&] {
        const openvdb::GridCPtrVec grids = o.noStages ? openvdb::GridCPtrVec{} : stageGrids(o, r);
        const std::string preview = dir + "/preview";
        if (!o.noPreview) std::filesystem::create_directory(preview);
        // The files are independent: written side by side (the VDB's Blosc compression is serial,
        // the renders mostly so). Every task only reads the results and `grids`, which outlive
        // the group (its destructor waits, also when an exception unwinds).
        tbb::task_group tasks;
        openvdb::MetaMap fileMeta;
        fileMeta.insertMeta("creator", openvdb::StringMetadata(std::string("ctfix ") + kCtfixVersion));
        fileMeta.insertMeta("ctfix_command", openvdb::StringMetadata("extract"));
        fileMeta.insertMeta("ctfix_input_ct", openvdb::StringMetadata(o.ct.ct));
        fileMeta.insertMeta("ctfix_report", openvdb::StringMetadata("report.json beside this file holds every parameter"));
        if (!o.noStages) tasks.run([&] { engine::writeVdb(dir + "/stages.vdb", grids, false, fileMeta); });
        // The stages as a Slicer segmentation over the CT, in the box around R.
        if (!o.noStages)
            tasks.run([&] {
                const auto& xf = r.volume.ct->transform();
                // R's voxels: those its vertices and triangle centres fall in.
                auto voxelsR = engine::MaskGrid::create(false);
                {
                    auto acc = voxelsR->getAccessor();
                    const auto& m = r.surface.surface.mesh;
                    for (const auto& p : m.points) acc.setValueOn(engine::Coord::round(xf.worldToIndex(engine::Vec3d(p))));
                    for (const auto& t : m.triangles) {
                        const engine::Vec3d c = (engine::Vec3d(m.points[t[0]]) + engine::Vec3d(m.points[t[1]]) +
                                                 engine::Vec3d(m.points[t[2]])) / 3.0;
                        acc.setValueOn(engine::Coord::round(xf.worldToIndex(c)));
                    }
                }
                const auto& holes = r.surface.holes;
                // The box: where the stages that matter are (M, the caps, the front, R), two
                // voxels wider; χ is shown there too, not over the whole scan.
                engine::CoordBBox box;
                for (const engine::MaskGrid* g : {r.cut.region.get(), r.cut.capStart.get(), r.cut.capEnd.get(),
                                                  holes.frontBetweenCaps.get(), voxelsR.get()})
                    if (g && !g->empty()) box.expand(g->evalActiveVoxelBoundingBox());
                if (box.empty()) box = sphereBox(r);
                box.expand(2);
                box.intersect(engine::volumeIndexBox(*r.volume.ct));
                // Names in ASCII: NRRD headers are text that every reader takes as ASCII.
                engine::writeSlicerSegmentation(
                    dir + "/stages.seg.nrrd", xf, box,
                    {{"chi", "bone chi (CT at or above the threshold)", {0.89f, 0.85f, 0.72f}, r.volume.chi.get()},
                     {"region", "region M between the planes", {0.45f, 0.65f, 0.95f}, r.cut.region.get()},
                     {"cap_start", "cap C_s", {0.1f, 0.8f, 0.2f}, r.cut.capStart.get()},
                     {"cap_end", "cap C_e", {0.1f, 0.6f, 0.15f}, r.cut.capEnd.get()},
                     {"front_between_caps", "front Z between the caps", {1.0f, 0.2f, 0.1f}, holes.frontBetweenCaps.get()},
                     {"hole_patch", "hole patch", {0.2f, 0.5f, 1.0f}, holes.patch.get()},
                     {"outer_surface", "outer surface R (its voxels)", {1.0f, 0.55f, 0.0f}, voxelsR.get()}});
            });
        // The edited CT around R as a volume 3D Slicer and ITK-SNAP open (int16 HU, LPS).
        const auto& filled = r.surface.holes.ctFilled;
        if (!o.noStages && filled && !filled->empty())
            tasks.run([&] {
                engine::GridSliceSource src(filled, filled->evalActiveVoxelBoundingBox(), "ct_filled");
                engine::writeCtVolume(dir + "/ct_filled.nrrd", engine::CtFormat::Nrrd, src);
            });
        tasks.run([&] {
            engine::writeMesh(dir + "/outer_surface.stl", r.surface.surface.mesh);
            engine::writeMesh(dir + "/outer_surface.ply", r.surface.surface.mesh);
            // The picks as the cut used them (snapped onto B), for 3D Slicer or `--picks`.
            const auto& xf = r.volume.ct->transform();
            engine::writeSlicerMarkups(dir + "/picks.mrk.json",
                                       {{"start", xf.indexToWorld(r.cut.start.voxel)},
                                        {"end", xf.indexToWorld(r.cut.end.voxel)}});
            // The cutting planes as Slicer plane markups, one per file.
            const auto& planes = r.report["cut"]["planes"];
            const double size = planeDisplaySize(r.report);
            for (const char* end : {"start", "end"})
                engine::writeSlicerPlane(dir + "/plane_" + end + ".mrk.json",
                                         {std::string("cutting plane at the ") + end + " pick",
                                          jsonVec3(planes[end]["point_lps_mm"]), jsonVec3(planes[end]["normal_lps"]), size});
        });
        if (!o.noPreview) tasks.run([&] { page = writePreviews(preview, o, r); });
        tasks.wait();
    });
    putTimings(r.report, r.log);
    // The page shows every stage's timing but its own, which report.json (written after it) has.
    r.log.run("report page", [&] {
        if (page.viewer) {
            addCut(page, r.report, engine::uniformVoxelSize(*r.volume.ct, "report.html"));
            if (extra) {
                for (auto& m : extra->meshes) page.meshes.push_back(std::move(m));
                for (auto& p : extra->pictures) page.pictures.push_back(std::move(p));
                if (extra->view) page.view = extra->view;
            }
        }
        writeReportPage(dir + "/report.html", r.report, page);
    });
    putTimings(r.report, r.log);
    writeJsonFile(dir + "/report.json", r.report);
}

}  // namespace tools
