// SPDX-License-Identifier: Apache-2.0
#include "tools/common/job_options.h"

#include "engine/core/mask_ops.h"
#include "engine/io/library_setup.h"
#include "engine/io/markups.h"
#include "tools/common/cli_helpers.h"
#include "tools/common/exit_codes.h"

#include <sstream>

#include <tbb/global_control.h>

namespace tools {

void CtOptions::add(CLI::App& sub) {
    sub.add_option("--ct", ct, "CT: DICOM folder, .nii/.nii.gz, .nrrd/.nhdr, .mha/.mhd or .vdb")->required();
    sub.add_option("--threshold", threshold, "Bone threshold ρ0 in HU")->required();
    sub.add_option("--voxel-size", voxelSize, "Cubic voxel size in mm (default: finest spacing)");
    sub.add_option("--series", series, "DICOM SeriesInstanceUID (default: largest CT series)");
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
    sub.add_option("--picks", picksFile, "3D Slicer markups (.mrk.json): the first two control points");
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
    sub.add_option("--plane-search", planeSearch, "paper (30° samples, as the paper) or refined (≤ 0.5°)")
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

nlohmann::json frontLeakWarning(const engine::FrontLeak& leak) {
    std::ostringstream msg;
    msg.precision(4);
    msg << "the front passed an opening of about " << leak.openingDiameterMm << " mm at ("
        << leak.openingLps[0] << ", " << leak.openingLps[1] << ", " << leak.openingLps[2]
        << ") LPS mm and reached an inner surface of the bone (" << leak.points << " points around ("
        << leak.positionLps[0] << ", " << leak.positionLps[1] << ", " << leak.positionLps[2]
        << ")); --hole-diameter " << leak.bridgingHoleDiameterMm << " would have bridged it";
    return {{"code", "front_leak"},
            {"message", msg.str()},
            {"position_lps_mm", toJson(leak.openingLps)},
            {"inner_surface_centre_lps_mm", toJson(leak.positionLps)},
            {"points", leak.points},
            {"opening_diameter_mm", leak.openingDiameterMm},
            {"bridging_hole_diameter_mm", leak.bridgingHoleDiameterMm}};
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
