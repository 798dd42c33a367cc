// SPDX-License-Identifier: Apache-2.0
#include "tools/common/job_options.h"

#include "engine/core/mask_ops.h"
#include "engine/fixture/plate.h"
#include "engine/io/library_setup.h"
#include "engine/io/markups.h"
#include "tools/common/cli_helpers.h"
#include "tools/common/exit_codes.h"

#include <cmath>
#include <sstream>

#include <tbb/global_control.h>

namespace tools {

void CtOptions::add(CLI::App& sub) {
    sub.add_option("--ct", ct, "CT: DICOM folder, .nii/.nii.gz, .nrrd/.nhdr, .mha/.mhd or .vdb")->required();
    sub.add_option("--threshold", threshold, "Bone threshold ρ0 in HU")->required();
    sub.add_option("--voxel-size", voxelSize, "Cubic voxel size in mm (default: finest spacing)");
    sub.add_option("--series", series, "DICOM SeriesInstanceUID (default: the CT series with the most slices)");
}

engine::VolumeJob CtOptions::job() const {
    engine::VolumeJob j;
    j.ctPath = ct;
    j.threshold.boneThreshold = float(threshold);
    if (voxelSize != 0.0) j.load.voxelSize = voxelSize;  // ≤ 0 or NaN: refused by the loader, naming it
    j.load.seriesUid = series;
    return j;
}

void PickOptions::add(CLI::App& sub) {
    sub.add_option("--start", start, "Start pick X,Y,Z in LPS mm (RAS with --ras)")->delimiter(',')->expected(3);
    sub.add_option("--end", end, "End pick X,Y,Z in LPS mm (RAS with --ras)")->delimiter(',')->expected(3);
    sub.add_flag("--ras", ras, "--start/--end are RAS (as 3D Slicer shows them), not LPS");
    sub.add_option("--picks", picksFile, "3D Slicer markups (.mrk.json, or .fcsv): the first two placed control points");
    sub.add_option("--start-triangle", startTriangle, "Start pick as a triangle index of the `ctfix mesh` output");
    sub.add_option("--end-triangle", endTriangle, "End pick as a triangle index of the `ctfix mesh` output");
}

void PickOptions::check() const {
    const int forms = int(!start.empty() || !end.empty()) + int(!picksFile.empty()) +
                      int(startTriangle >= 0 || endTriangle >= 0);
    if (forms != 1)
        throw UsageError("give the picks one way: --start and --end, or --picks FILE.mrk.json, or "
                         "--start-triangle and --end-triangle");
    if ((!start.empty() || !end.empty()) && (start.size() != 3 || end.size() != 3))
        throw UsageError("--start and --end both need X,Y,Z");
    if ((startTriangle >= 0 || endTriangle >= 0) && (startTriangle < 0 || endTriangle < 0))
        throw UsageError("--start-triangle and --end-triangle go together");
    if (ras && start.empty()) throw UsageError("--ras applies to --start/--end only");
}

std::pair<engine::Vec3d, engine::Vec3d> PickOptions::resolve(const engine::VolumeStages& volume,
                                                            float threshold) const {
    if (!picksFile.empty()) {
        const auto points = engine::readSlicerMarkups(picksFile, 2);
        return {points[0].lps, points[1].lps};
    }
    if (startTriangle >= 0)
        return {engine::pointOfTriangle(volume, threshold, startTriangle, "--start-triangle"),
                engine::pointOfTriangle(volume, threshold, endTriangle, "--end-triangle")};
    engine::Vec3d s = toVec3(start, "--start"), e = toVec3(end, "--end");
    if (ras) {
        s = engine::Vec3d(-s[0], -s[1], s[2]);
        e = engine::Vec3d(-e[0], -e[1], e[2]);
    }
    return {s, e};
}

nlohmann::json PickOptions::describe() const {
    nlohmann::json j;
    if (!picksFile.empty()) j["picks_file"] = picksFile;
    if (startTriangle >= 0) j["triangles"] = {startTriangle, endTriangle};
    if (!start.empty()) {
        j["start"] = start;
        j["end"] = end;
        j["system"] = ras ? "RAS" : "LPS";
    }
    return j;
}

void CutOptions::add(CLI::App& sub) {
    sub.add_option("--hole-diameter", holeDiameter, "δ: diameter of the holes to bridge, mm")->required();
    sub.add_option("--plane-search", planeSearch, "paper (the 30° samples, as the paper) or refined (then the least-squares fixed point, to 0.125°)")
        ->capture_default_str();
    sub.add_option("--search-radius", searchRadius, "Half-size of the box N(π) is searched in, mm")
        ->capture_default_str();
}

engine::CuttingParams CutOptions::params() const {
    engine::CuttingParams p;
    p.holeDiameterMm = holeDiameter;
    if (planeSearch == "paper")
        p.search = engine::PlaneSearch::Paper;
    else if (planeSearch == "refined")
        p.search = engine::PlaneSearch::Refined;
    else
        throw UsageError("--plane-search must be 'paper' or 'refined', got '" + planeSearch + "'");
    p.searchRadiusMm = searchRadius;
    return p;
}

nlohmann::json toJson(const engine::CutResult& cut, const engine::CuttingParams& params,
                      const openvdb::math::Transform& xf) {
    const auto pick = [&](const engine::Pick& p) {
        return nlohmann::json{{"given_lps_mm", toJson(p.lps)},
                              {"snapped_voxel", {p.voxel.x(), p.voxel.y(), p.voxel.z()}},
                              {"snapped_lps_mm", toJson(xf.indexToWorld(p.voxel))},
                              {"snap_distance_mm", p.snapDistanceMm}};
    };
    const auto plane = [&](const engine::CuttingPlane& c, const engine::PlaneNeighbourhood& n) {
        return nlohmann::json{{"point_lps_mm", toJson(xf.indexToWorld(c.plane.point))},
                              {"normal_lps", toJson(engine::normalToWorld(xf, c.plane.normal))},
                              {"objective", c.objective},
                              {"neighbourhood_size", c.neighbourhoodSize},
                              {"front_size", n.front.size()},
                              {"back_size", n.back.size()},
                              {"candidates_evaluated", c.evaluations}};
    };
    return {{"hole_diameter_mm", params.holeDiameterMm},
            {"plane_search", params.search == engine::PlaneSearch::Paper ? "paper" : "refined"},
            {"search_radius_mm", params.searchRadiusMm},
            {"picks", {{"start", pick(cut.start)}, {"end", pick(cut.end)}}},
            {"planes", {{"start", plane(cut.planeStart, cut.neighbourhoodStart)},
                        {"end", plane(cut.planeEnd, cut.neighbourhoodEnd)}}},
            {"counts", {{"region", engine::countVoxels(*cut.region)},
                        {"cap_start", engine::countVoxels(*cut.capStart)},
                        {"cap_end", engine::countVoxels(*cut.capEnd)}}}};
}

void FrontOptions::add(CLI::App& sub) {
    sub.add_option("--normal-alignment", normalAlignment, "α: bone points support each other if n·n > α")
        ->capture_default_str();
    sub.add_option("--speed", speed, "γ: front speed in mm per step (default Δg; at most Δg, Eq. 4.2)");
    sub.add_option("--tau-max", tauMax, "τ_max: waiting time in steps (default ⌈δ/γ⌉, Eq. 4.3)");
    sub.add_option("--support-threshold", supportThreshold, "λ needed to hold (§4.3: 1/4)")->capture_default_str();
    sub.add_option("--normal-radius", normalRadius,
                   "Radius of the ball over which each front point's normal is taken from the front's inside, mm "
                   "(default 0.75 δ, at least 2 and at most 4 voxels; 2 … 8 voxels may be given)");
    sub.add_option("--max-iterations", maxIterations, "Iteration cap (default 2r/γ + 20(τ_max+1) + 100)");
    sub.add_option("--snapshot-every", snapshotEvery, "Also keep phi_NNNN and tau_NNNN every N steps");
    sub.add_option("--engine", engine, "sparse (default) or dense (the reference implementation)")
        ->capture_default_str();
}

engine::OuterFrontParams FrontOptions::params(double holeDiameterMm) const {
    engine::OuterFrontParams p;
    p.holeDiameterMm = holeDiameterMm;
    p.normalAlignment = normalAlignment;
    if (speed != 0.0) p.speedMm = speed;
    if (tauMax != -1) p.tauMax = tauMax;
    p.supportThreshold = supportThreshold;
    if (normalRadius != 0.0) p.normalRadiusMm = normalRadius;
    if (maxIterations != 0) p.maxIterations = maxIterations;
    p.snapshotEvery = snapshotEvery;
    return p;
}

engine::FrontEngine FrontOptions::which() const {
    if (engine == "sparse") return engine::FrontEngine::Sparse;
    if (engine == "dense") return engine::FrontEngine::DenseReference;
    throw UsageError("--engine must be 'sparse' or 'dense', got '" + engine + "'");
}

nlohmann::json toJson(const engine::OuterFrontResult& f) {
    const auto& p = f.params;
    nlohmann::json history = nlohmann::json::array();
    for (const auto& h : f.history)
        history.push_back({h.front, h.boneFront, h.flipped, h.waiting, h.supportComputed});
    nlohmann::json phases = nlohmann::json::object();
    for (const auto& [name, seconds] : f.phaseSeconds) phases[name] = seconds;
    return {{"parameters",
             {{"hole_diameter_mm", p.holeDiameterMm},
              {"box_half_width_voxels", p.boxHalfWidth},
              {"normal_alignment", p.normalAlignment},
              {"normal_radius_voxels", p.normalRadiusVoxels},
              {"speed_mm_per_step", p.speedMm},
              {"tau_max_steps", p.tauMax},
              {"support_threshold", p.supportThreshold},
              {"max_iterations", p.maxIterations},
              {"voxel_size_mm", p.voxelSizeMm}}},
            {"sphere", {{"centre_index", toJson(f.sphere.centre)}, {"radius_mm", f.sphere.radiusVoxels * p.voxelSizeMm}}},
            {"iterations", f.iterations},
            {"converged", f.converged},
            {"front_size", f.history.empty() ? 0u : f.history.back().front},
            {"history_columns", {"front", "bone_front", "flipped", "waiting", "support_computed"}},
            {"history", history},
            {"phase_seconds", phases}};
}

nlohmann::json frontLeakWarning(const engine::FrontLeak& leak, double holeDiameterMm, double boneWidthMm) {
    std::ostringstream msg;
    msg.precision(4);
    const auto at = [&](const engine::Vec3d& p) {
        std::ostringstream s;
        s.precision(4);
        s << "(" << p[0] << ", " << p[1] << ", " << p[2] << ") LPS mm";
        return s.str();
    };
    msg << "the front reached an inner surface of the bone (" << leak.areaMm2 << " mm² around " << at(leak.positionLps)
        << ", a chamber about " << leak.chamberDiameterMm << " mm wide); R includes that inner wall. ";
    if (!leak.openingFound)
        msg << "The passage it came through was not found near it; look at `front` and `chi` in stages.vdb there "
               "(written unless --no-stages)";
    else if (leak.bridgeable)
        msg << "It came through an opening of about " << leak.openingDiameterMm << " mm at " << at(leak.openingLps)
            << ", wider than --hole-diameter " << holeDiameterMm << "; --hole-diameter " << leak.bridgingHoleDiameterMm
            << " would bridge it";
    else if (leak.bridgingHoleDiameterMm > 0.0)
        msg << "It came through an opening of about " << leak.openingDiameterMm << " mm at " << at(leak.openingLps)
            << ", wider than --hole-diameter " << holeDiameterMm << "; bridging it would take --hole-diameter "
            << leak.bridgingHoleDiameterMm << " or more, too large for a bone about " << boneWidthMm
            << " mm wide (the level set would cut into the bone): keep the opening out of the region between the "
               "picks, or use R knowing that it follows the inner wall there";
    else
        msg << "It came through an opening of about " << leak.openingDiameterMm << " mm at " << at(leak.openingLps)
            << ", no wider than --hole-diameter " << holeDiameterMm
            << ", so the bone around the opening gave way (its support stayed below --support-threshold for "
               "--tau-max steps); a larger --hole-diameter is not the remedy: check that --threshold keeps the "
               "cortex there (`chi` in stages.vdb, written unless --no-stages)";
    nlohmann::json w = {{"code", "front_leak"},
                        {"message", msg.str()},
                        {"inner_surface_centre_lps_mm", toJson(leak.positionLps)},
                        {"points", leak.points},
                        {"area_mm2", leak.areaMm2},
                        {"chamber_diameter_mm", leak.chamberDiameterMm},
                        {"opening_found", leak.openingFound},
                        {"bridgeable", leak.bridgeable}};
    if (leak.openingFound) {
        w["position_lps_mm"] = toJson(leak.openingLps);
        w["opening_diameter_mm"] = leak.openingDiameterMm;
    }
    if (leak.bridgingHoleDiameterMm > 0.0) w["bridging_hole_diameter_mm"] = leak.bridgingHoleDiameterMm;
    return w;
}

nlohmann::json boneErodedWarning(const engine::BoneErosion& erosion, const engine::ResolvedFrontParams& p,
                                 bool leaked) {
    std::ostringstream msg;
    msg.precision(3);
    msg << "the level set cut into the bone between the planes: " << 100.0 * erosion.fraction()
        << " % of the bone's surface points there (M) ended outside the front, so R covers only part of the bone "
           "(or none of its outer wall). ";
    const double advised = engine::largestUsefulHoleDiameterMm(erosion.boneWidthMm, p.voxelSizeMm);
    if (leaked)
        msg << "The front entered the bone (see front_leak), and the cortex, exposed on both faces, gave way; "
               "the remedy is that of the leak";
    else if (advised < p.holeDiameterMm)
        msg << "--hole-diameter " << p.holeDiameterMm << " mm is large for a bone about " << erosion.boneWidthMm
            << " mm wide here (the support box spans its curvature): lower it to " << advised
            << " mm or less (a third of the bone's width)";
    else
        msg << "--hole-diameter " << p.holeDiameterMm << " mm is already small for a bone about " << erosion.boneWidthMm
            << " mm wide; look at `front` and `chi` in stages.vdb (written unless --no-stages): a cortex too faint at "
               "--threshold gives way";
    nlohmann::json w = {{"code", "bone_eroded"},
                        {"message", msg.str()},
                        {"eroded_fraction", erosion.fraction()},
                        {"bone_width_mm", erosion.boneWidthMm}};
    if (!leaked && advised < p.holeDiameterMm) w["advised_hole_diameter_mm"] = advised;
    return w;
}

nlohmann::json thinWallWarning(const engine::WallThickness& wall, double voxelMm) {
    const double advised = engine::advisedVoxelSizeForWall(wall.governingMm(), voxelMm);
    const bool stretch = !(wall.medianVoxels < engine::kThinWallVoxels);  // thin only over part of R
    std::ostringstream msg;
    msg.precision(3);
    if (stretch)
        msg << "the bone under R is about " << wall.thinnestMm << " mm thick, " << wall.thinnestVoxels << " voxels of "
            << voxelMm << " mm, over a stretch near " << engine::lpsText(wall.thinnestAtLps) << " (median of "
            << wall.thinnestSamples << " surface points there; " << wall.medianMm << " mm over all of R)";
    else
        msg << "the bone under R is about " << wall.medianMm << " mm thick, " << wall.medianVoxels << " voxels of "
            << voxelMm << " mm (median over " << wall.samples << " of its surface points)";
    msg << ": on a wall under 2 voxels, partial volume makes a foramen narrower than --hole-diameter look as wide "
           "at --threshold, and R can dip into it or the front reach the canal through it; ";
    if (wall.resolved())
        msg << "--voxel-size " << advised << " resamples the CT finer (trilinear; about "
            << std::lround(std::pow(voxelMm / advised, 3.0)) << "× the voxels, and time and memory to match) and keeps "
            << "such openings bridged";
    else
        msg << "a wall thinner than a voxel was not resolved by the scan and resampling cannot restore it: check R "
               "there against the CT, place the plate away from it, or use a scan with finer voxels";
    nlohmann::json w = {{"code", "thin_wall"},
                        {"message", msg.str()},
                        {"wall_thickness_mm", wall.medianMm},
                        {"wall_thickness_voxels", wall.medianVoxels},
                        {"thinnest_stretch_mm", wall.thinnestMm},
                        {"thinnest_stretch_voxels", wall.thinnestVoxels},
                        {"thinnest_stretch_lps_mm", toJson(wall.thinnestAtLps)}};
    if (wall.resolved()) w["advised_voxel_size_mm"] = advised;
    return w;
}

void putTimings(nlohmann::json& report, const engine::StageLog& log) {
    nlohmann::json stages = nlohmann::json::array();
    for (const auto& s : log.records())
        stages.push_back({{"stage", s.name}, {"seconds", s.seconds}, {"peak_rss_bytes", s.peakRssBytes}});
    report["stages"] = std::move(stages);
    report["runtime"] = {{"threads", tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism)},
                         {"allocator", engine::allocatorSetup()},
                         {"glibc_tunables", engine::allocatorTunables()}};
}

}  // namespace tools
