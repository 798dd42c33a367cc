// SPDX-License-Identifier: Apache-2.0
#include "tools/common/fixture_job.h"

#include "engine/core/errors.h"
#include "engine/fixture/seat.h"
#include "engine/io/mesh_io.h"
#include "engine/io/transform_io.h"
#include "engine/meshing/mesh_quality.h"
#include "engine/preview/render.h"
#include "tools/common/previews.h"
#include "tools/common/cli_helpers.h"
#include "tools/common/exit_codes.h"

#include <openvdb/math/Mat3.h>
#include <tbb/parallel_invoke.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>

namespace tools {

using engine::InvalidInput;
using engine::Vec3d;

void FixtureJobOptions::add(CLI::App& sub) {
    sub.add_option("--plate", plate,
                   "Preliminary plate model (STL, OBJ, PLY or 3MF, mm) with two flat main faces; "
                   "default: a plate sized from the bone (length from the distance between the cuts, width from the "
                   "bone's width; see report.json fixture.plate)");
    sub.add_option("--pose", pose,
                   "Pose JSON: the plate model's rigid motion into patient space (see docs/cli.md)");
    sub.add_option("--place-at", placeAt,
                   "Place the plate automatically, centred at this LPS point on the bone, along the bone axis")
        ->delimiter(',')
        ->expected(3);
    sub.add_option("--lift", lift,
                   "Automatic placement: lift the plate's bottom this far above its seat on the bone, mm (default 0)");
    sub.add_option("--placement", placement,
                   "Automatic placement: seated (default: the plate rests on the bone's high points under it, its "
                   "normal through the bone's axis) or tangent (§6: tangent to R at one point, along its mean normal)")
        ->check(CLI::IsMember({"seated", "tangent"}));
    sub.add_option("--thickness-mode", mode,
                   "flat-top: keep the plate's flat top, thickness varies (default); "
                   "uniform: a constant thickness along the bone's normal")
        ->check(CLI::IsMember({"flat-top", "uniform"}));
    sub.add_option("--thickness", thickness,
                   "Plate thickness, mm (default: the plate model's; flat-top: the top face sits this far above the "
                   "posed bottom face)")
        ->default_str("the model's");
    sub.add_option("--clearance", clearance, "Gap between fixture and bone, mm, ≥ 0 (default 0)");
    sub.add_option("--min-thickness", minThickness, "Refuse a fixture thinner than this anywhere, mm (default 0.5)");
    sub.add_option("--max-gap", maxGap, "Refuse a plate posed farther than this from the bone, mm (default 10)");
    sub.add_flag("--accept-surface", acceptSurface,
                 "Build the fixture even where the extract found more than one bone between the planes "
                 "(multiple_bones) or no shaft (not_a_tube): the fixture then fits what R covers, not one bone");
}

void FixtureJobOptions::protectInputs(OutputSet& outputs) const {
    if (!plate.empty()) outputs.protectInput(plate);
    if (!pose.empty()) outputs.protectInput(pose);
}

namespace {

double number(const nlohmann::json& j, const std::string& path, const std::string& field) {
    if (!j.is_number()) throw InvalidInput(path + ": '" + field + "' must be a number");
    const double v = j.get<double>();
    if (!std::isfinite(v)) throw InvalidInput(path + ": '" + field + "' must be finite");
    return v;
}

Vec3d vec3(const nlohmann::json& j, const std::string& path, const std::string& field) {
    if (!j.is_array() || j.size() != 3) throw InvalidInput(path + ": '" + field + "' must be an array of three numbers");
    return Vec3d(number(j[0], path, field), number(j[1], path, field), number(j[2], path, field));
}

openvdb::Mat3d mat3(const nlohmann::json& j, const std::string& path, const std::string& field) {
    if (!j.is_array() || j.size() != 3) throw InvalidInput(path + ": '" + field + "' must be 3 rows of 3 numbers");
    openvdb::Mat3d m;
    for (int i = 0; i < 3; ++i) {
        const Vec3d row = vec3(j[std::size_t(i)], path, field);
        for (int k = 0; k < 3; ++k) m(i, k) = row[k];
    }
    return m;
}

nlohmann::json poseJson(const engine::RigidPose& p) {
    nlohmann::json rows = nlohmann::json::array();
    for (int i = 0; i < 3; ++i)
        rows.push_back({p.rotation(i, 0), p.rotation(i, 1), p.rotation(i, 2), p.translation[i]});
    rows.push_back({0.0, 0.0, 0.0, 1.0});
    return {{"coordinate_system", "LPS"}, {"matrix", rows}};
}

}  // namespace

engine::RigidPose readPoseFile(const std::string& path) {
    std::ifstream in(path);
    if (!in) throw engine::IoError(path, "cannot open the pose file");
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(in);
    } catch (const nlohmann::json::exception& e) {
        throw InvalidInput(path + ": not valid JSON (" + std::string(e.what()) + ")");
    }
    if (!j.is_object()) throw InvalidInput(path + ": a pose file holds a JSON object");
    engine::RigidPose pose;
    if (j.contains("matrix") && !j.contains("rotation")) {
        const auto& m = j["matrix"];
        if (!m.is_array() || m.size() != 4)
            throw InvalidInput(path + ": 'matrix' must be 4 rows of 4 numbers (a homogeneous rigid transform)");
        for (int i = 0; i < 4; ++i) {
            const auto& row = m[std::size_t(i)];
            if (!row.is_array() || row.size() != 4) throw InvalidInput(path + ": 'matrix' must be 4 rows of 4 numbers");
            for (int k = 0; k < 4; ++k) {
                const double v = number(row[std::size_t(k)], path, "matrix");
                if (i < 3 && k < 3) pose.rotation(i, k) = v;
                else if (i < 3) pose.translation[i] = v;
                else if (std::abs(v - (k == 3 ? 1.0 : 0.0)) > 1e-9)
                    throw InvalidInput(path + ": the last row of 'matrix' must be 0 0 0 1 (no projection)");
            }
        }
    } else {
        if (!j.contains("translation")) throw InvalidInput(path + ": give 'matrix' (4×4), or 'translation' and 'rotation'");
        pose.translation = vec3(j["translation"], path, "translation");
        if (j.contains("rotation")) {
            const auto& r = j["rotation"];
            if (r.is_object() && r.contains("axis")) {
                const Vec3d axis = vec3(r["axis"], path, "rotation.axis");
                if (!(axis.length() > 0.0)) throw InvalidInput(path + ": 'rotation.axis' must not be zero");
                if (!r.contains("angle_deg")) throw InvalidInput(path + ": 'rotation' with 'axis' needs 'angle_deg'");
                const double a = number(r["angle_deg"], path, "rotation.angle_deg") * M_PI / 180.0;
                // Rodrigues: R = cos a·I + sin a·[k]× + (1 − cos a)·k kᵀ (right-handed, column vectors).
                const Vec3d k = axis.unit();
                const double c = std::cos(a), s = std::sin(a);
                const double cross[3][3] = {{0, -k[2], k[1]}, {k[2], 0, -k[0]}, {-k[1], k[0], 0}};
                for (int i = 0; i < 3; ++i)
                    for (int m = 0; m < 3; ++m)
                        pose.rotation(i, m) = (i == m ? c : 0.0) + s * cross[i][m] + (1.0 - c) * k[i] * k[m];
            } else if (r.is_object() && r.contains("matrix")) {
                pose.rotation = mat3(r["matrix"], path, "rotation.matrix");
            } else if (r.is_object() && r.contains("quaternion")) {
                const auto& q = r["quaternion"];
                if (!q.is_array() || q.size() != 4)
                    throw InvalidInput(path + ": 'rotation.quaternion' must be [w, x, y, z]");
                double w = number(q[0], path, "rotation.quaternion"), x = number(q[1], path, "rotation.quaternion"),
                       y = number(q[2], path, "rotation.quaternion"), z = number(q[3], path, "rotation.quaternion");
                const double n = std::sqrt(w * w + x * x + y * y + z * z);
                if (std::abs(n - 1.0) > 1e-6)
                    throw InvalidInput(path + ": 'rotation.quaternion' must be a unit quaternion (|q| = " + std::to_string(n) + ")");
                pose.rotation = openvdb::Mat3d(1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                                               2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                                               2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y));
            } else {
                throw InvalidInput(path + ": 'rotation' must hold 'axis' + 'angle_deg', 'matrix' (3×3) or 'quaternion'");
            }
        }
    }
    if (j.contains("coordinate_system") && !j["coordinate_system"].is_string())
        throw InvalidInput(path + ": 'coordinate_system' must be \"LPS\" or \"RAS\"");
    const std::string cs = j.value("coordinate_system", std::string("LPS"));
    if (cs == "RAS") {
        // Conjugate by F = diag(−1, −1, 1): the same motion expressed in LPS.
        const double f[3] = {-1.0, -1.0, 1.0};
        for (int i = 0; i < 3; ++i) {
            for (int k = 0; k < 3; ++k) pose.rotation(i, k) *= f[i] * f[k];
            pose.translation[i] *= f[i];
        }
    } else if (cs != "LPS") {
        throw InvalidInput(path + ": 'coordinate_system' must be \"LPS\" or \"RAS\", got \"" + cs + "\"");
    }
    pose.validate(path);
    return pose;
}

PreparedFixture prepareFixture(const FixtureJobOptions& o) {
    PreparedFixture p;
    if (!o.pose.empty() && !o.placeAt.empty()) throw UsageError("give either --pose or --place-at, not both");
    if (o.lift != 0.0 && !o.pose.empty()) throw UsageError("--lift applies to automatic placement, not to --pose");
    p.params.mode = o.mode == "uniform" ? engine::ThicknessMode::Uniform : engine::ThicknessMode::FlatTop;
    if (!std::isnan(o.thickness)) p.params.thicknessMm = o.thickness;
    p.params.clearanceMm = o.clearance;
    p.params.minThicknessMm = o.minThickness;
    p.params.maxGapMm = o.maxGap;
    engine::validate(p.params);
    if (!std::isfinite(o.lift)) throw InvalidInput("--lift must be finite");
    if (o.placement != "seated" && !o.pose.empty()) throw UsageError("--placement applies to automatic placement, not to --pose");
    if (!o.plate.empty()) {
        p.plate = engine::analyzePlate(engine::readMesh(o.plate), o.plate);
        p.plateSource = {{"file", o.plate}};
    } else if (!o.pose.empty()) {
        throw UsageError("--pose needs --plate: a pose places a given plate model (the default plate is sized and "
                         "placed from the bone)");
    }
    if (!o.pose.empty()) p.pose = readPoseFile(o.pose);
    if (!o.placeAt.empty()) p.placeAt = toVec3(o.placeAt, "--place-at");
    p.lift = o.lift;
    p.tangent = o.placement == "tangent";
    p.acceptSurface = o.acceptSurface;
    return p;
}

// ---------------------------------------------------------------------------------------------

SurfaceSource surfaceFromReport(engine::Mesh mesh, const nlohmann::json& rep, const std::string& where) {
    SurfaceSource s;
    s.mesh = std::move(mesh);
    try {
        s.voxelSizeMm = rep.at("inputs").at("voxel_size_mm").get<double>();
        const auto& planes = rep.at("cut").at("planes");
        const auto v3 = [](const nlohmann::json& a) { return Vec3d(a[0].get<double>(), a[1].get<double>(), a[2].get<double>()); };
        const Vec3d ns = v3(planes.at("start").at("normal_lps")), ne = v3(planes.at("end").at("normal_lps"));
        s.boneAxis = (ns + ne).unit();  // v_s points toward p_e, v_e away from p_s: both along start → end
        for (const char* which : {"start", "end"})
            s.planes.push_back({v3(planes.at(which).at("point_lps_mm")), v3(planes.at(which).at("normal_lps"))});
        const auto& picks = rep.at("cut").at("picks");
        s.defaultPlace = (v3(picks.at("start").at("snapped_lps_mm")) + v3(picks.at("end").at("snapped_lps_mm"))) * 0.5;
        if (rep.contains("warnings") && rep["warnings"].is_array())
            for (const auto& w : rep["warnings"])
                if (w.is_object() && w.contains("code") && (w["code"] == "multiple_bones" || w["code"] == "not_a_tube"))
                    s.shapeWarnings.push_back(w);
        if (rep.contains("inputs") && rep["inputs"].contains("ct") && rep["inputs"]["ct"].is_string())
            s.sourceCt = rep["inputs"]["ct"].get<std::string>();
    } catch (const nlohmann::json::exception& e) {
        throw InvalidInput(where + ": not a ctfix extract report (" + std::string(e.what()) + ")");
    }
    return s;
}

SurfaceSource surfaceFromExtract(const std::string& dir) {
    namespace fs = std::filesystem;
    if (!fs::is_directory(dir)) throw engine::IoError(dir, "is not a folder (expected the output folder of ctfix extract)");
    const std::string reportPath = dir + "/report.json";
    std::string meshPath = dir + "/outer_surface.ply";
    if (!fs::exists(meshPath)) meshPath = dir + "/outer_surface.stl";
    if (!fs::exists(meshPath) || !fs::exists(reportPath))
        throw engine::IoError(dir, "holds no outer_surface.ply/.stl and report.json (is it a ctfix extract output?)");
    std::ifstream in(reportPath);
    nlohmann::json rep;
    try {
        rep = nlohmann::json::parse(in);
    } catch (const nlohmann::json::exception& e) {
        throw InvalidInput(reportPath + ": not valid JSON (" + std::string(e.what()) + ")");
    }
    SurfaceSource s = surfaceFromReport(engine::readMesh(meshPath), rep, reportPath);
    s.description = {{"from", dir}, {"mesh", meshPath}, {"voxel_size_mm", s.voxelSizeMm}};
    return s;
}

SurfaceSource surfaceFromFile(const std::string& path, double voxelSizeMm, const std::vector<double>& axis) {
    SurfaceSource s;
    s.mesh = engine::readMesh(path);
    if (voxelSizeMm < 0.0 || std::isnan(voxelSizeMm))
        throw InvalidInput("--voxel-size must be a positive number of mm, got " + engine::formatNumber(voxelSizeMm));
    if (voxelSizeMm > 0.0) {
        s.voxelSizeMm = voxelSizeMm;
    } else {
        std::vector<double> edges;
        for (const auto& t : s.mesh.triangles)
            edges.push_back((Vec3d(s.mesh.points[t[0]]) - Vec3d(s.mesh.points[t[1]])).length());
        std::nth_element(edges.begin(), edges.begin() + std::ptrdiff_t(edges.size() / 2), edges.end());
        s.voxelSizeMm = edges[edges.size() / 2];
        if (!(s.voxelSizeMm > 0.0)) throw InvalidInput(path + ": the surface's triangles have no extent");
    }
    if (!axis.empty()) {
        s.boneAxis = toVec3(axis, "--axis");
        if (!(s.boneAxis->length() > 0.0)) throw UsageError("--axis must not be zero");
        s.boneAxis->normalize();
    } else {
        // The principal axis of R (area-weighted triangle centroids).
        Vec3d mean(0.0);
        double total = 0.0;
        for (const auto& t : s.mesh.triangles) {
            const Vec3d a(s.mesh.points[t[0]]), b(s.mesh.points[t[1]]), c(s.mesh.points[t[2]]);
            const double w = 0.5 * (b - a).cross(c - a).length();
            mean += (a + b + c) * (w / 3.0);
            total += w;
        }
        mean /= total;
        openvdb::Mat3d cov = openvdb::Mat3d::zero();
        for (const auto& t : s.mesh.triangles) {
            const Vec3d a(s.mesh.points[t[0]]), b(s.mesh.points[t[1]]), c(s.mesh.points[t[2]]);
            const double w = 0.5 * (b - a).cross(c - a).length();
            const Vec3d d = (a + b + c) / 3.0 - mean;
            for (int i = 0; i < 3; ++i)
                for (int k = 0; k < 3; ++k) cov(i, k) += w * d[i] * d[k];
        }
        openvdb::Mat3d q;
        Vec3d eig;
        openvdb::math::diagonalizeSymmetricMatrix(cov, q, eig);
        int big = 0;
        for (int k = 1; k < 3; ++k)
            if (eig[k] > eig[big]) big = k;
        s.boneAxis = Vec3d(q(0, big), q(1, big), q(2, big)).unit();
    }
    s.description = {{"mesh", path}, {"voxel_size_mm", s.voxelSizeMm}};
    return s;
}

// ---------------------------------------------------------------------------------------------

namespace {

nlohmann::json plateParamsJson(const engine::PlateParams& gp) {
    return {{"length_mm", gp.lengthMm}, {"width_mm", gp.widthMm}, {"thickness_mm", gp.thicknessMm},
            {"holes", gp.holes}, {"hole_diameter_mm", gp.holeDiameterMm}, {"waist", gp.waist}};
}

/// How much bone there is along the axis, centred on `point`: twice the distance to the nearer
/// cutting plane (or to R's nearer end when the planes are unknown).
double availableLength(const SurfaceSource& surface, const engine::BoneFrame& f, const Vec3d& point) {
    double nearer = std::numeric_limits<double>::max();
    if (surface.planes.size() == 2) {
        for (const auto& pl : surface.planes) {
            const double along = f.axis.dot(pl.normal);
            if (std::abs(along) < 1e-6) continue;
            nearer = std::min(nearer, std::abs((pl.point - point).dot(pl.normal) / along));
        }
    } else {
        double lo = 0.0, hi = 0.0;
        for (const auto& p : surface.mesh.points) {
            const double s = (Vec3d(p) - point).dot(f.axis);
            lo = std::min(lo, s);
            hi = std::max(hi, s);
        }
        nearer = std::min(-lo, hi);
    }
    return 2.0 * nearer;
}

}  // namespace

nlohmann::json sectionShapeJson(const engine::SectionShape& z) {
    return {{"examined", z.sections},
            {"with_several_bones", z.multiLobeSections},
            {"flat", z.flatSections},
            {"open", z.openSections},
            {"most_bones_in_one_section", z.maxLobes},
            {"measured", "sections ⊥ the bone axis every 0.5 mm between the planes (those a plane crosses within a "
                         "voxel of the bone left out); a bone is a piece of at least 3 mm² and a tenth of the "
                         "section's largest, reached by M or nearer to it than δ, or a bone joined to the picked "
                         "one's side (its section 1.2 × the median and its centre off the axis); flat: min/max "
                         "caliper < 0.25"},
            {"joined_to_the_side", z.bulgeSections},
            {"planes_angle_deg", z.planesAngleDeg},
            {"planes_mean_to_picks_deg", z.axisToPicksDeg},
            {"longest_stretch_mm", z.longestLobeRunMm}};
}

std::vector<nlohmann::json> sectionShapeWarnings(const engine::SectionShape& z) {
    std::vector<nlohmann::json> out;
    const auto num = [](double v) { return engine::formatNumber(std::round(v * 10.0) / 10.0); };
    const std::string where = num(z.exampleStationMm) + " mm past the start of the section, around (" +
                              num(z.exampleLps[0]) + ", " + num(z.exampleLps[1]) + ", " + num(z.exampleLps[2]) +
                              ") LPS mm";
    if (z.multipleBones()) {
        std::string areas;
        for (std::size_t i = 0; i < z.exampleAreasMm2.size(); ++i)
            areas += (i ? (i + 1 == z.exampleAreasMm2.size() ? " and " : ", ") : "") + num(z.exampleAreasMm2[i]);
        const std::string example =
            z.exampleJoined ? "one piece of " + num(z.exampleAreasMm2.at(0)) + " mm² with its centre pulled to one side, "
                                  "where the bone's own sections are about " + num(z.exampleAreasMm2.at(1)) + " mm²"
                            : "sections of " + areas + " mm²";
        // The remedy: the picks moved off the stretch where the other bone is, at its nearer end.
        const double from = z.firstLobeStationMm, to = z.lastLobeStationMm, length = z.lengthMm;
        std::string remedy;
        if (length - from < to)  // nearer the end
            remedy = "move the end pick at least " + num(std::ceil(length - from + 2.0)) +
                     " mm along the bone towards the start pick, so that the stretch between the picks ends before "
                     "the other bone";
        else
            remedy = "move the start pick at least " + num(std::ceil(to + 2.0)) +
                     " mm along the bone towards the end pick, so that the stretch between the picks starts after "
                     "the other bone";
        if (from > 0.25 * length && to < 0.75 * length)
            remedy = "the other bone lies in the middle of the stretch between the picks: pick both points on one side "
                     "of it";
        out.push_back({{"code", "multiple_bones"},
                       {"message", "between the cutting planes the bone at the picks is " + std::to_string(z.maxLobes) +
                                       " bones in " + std::to_string(z.multiLobeSections) + " of " +
                                       std::to_string(z.sections) + " sections, from " + num(from) + " to " + num(to) +
                                       " mm past the start of the section (e.g. " + where + ": " + example +
                                       "): another bone touches the picked one at the threshold or lies nearer to it "
                                       "than --hole-diameter, so M and R cover both; " + remedy}});
    }
    if (z.planesDiverge()) {
        out.push_back({{"code", "not_a_tube"},
                       {"message", "the bone between the cutting planes is not a shaft: the planes are " +
                                       num(z.planesAngleDeg) + "° apart, their mean " + num(z.axisToPicksDeg) +
                                       "° off the line between the picks, so the bone turns between the picks, or the picks are not on one shaft (on two "
                                       "bones that touch, or where the bone is not a shaft; see the cutting warnings); the method, and a plate along the bone, need a "
                                       "straight stretch of shaft between the picks: pick two points on the shaft of "
                                       "a long bone, nearer together where it curves"}});
        return out;
    }
    if (z.notATube()) {
        const std::string what =
            z.flatSections >= z.openSections
                ? "a flat band (e.g. " + num(z.exampleMinWidthMm) + " × " + num(z.exampleMaxWidthMm) + " mm at " + where + ")"
                : "missing (e.g. at " + where + ")";
        out.push_back({{"code", "not_a_tube"},
                       {"message", "the bone between the cutting planes is not a shaft: in " +
                                       std::to_string(z.flatSections + z.openSections) + " of " +
                                       std::to_string(z.sections) + " sections it is " + what +
                                       "; the method, and a plate along the bone, need a shaft between the picks: "
                                       "pick two points on the shaft of a long bone"}});
    }
    return out;
}

nlohmann::json surfaceSizeJson(const engine::Mesh& r, const Vec3d& axis) {
    const engine::SectionSize s = engine::measureSection(r, axis);
    return {{"length_along_axis_mm", s.lengthMm},
            {"min_diameter_mm", s.minDiameterMm},
            {"max_diameter_mm", s.maxDiameterMm},
            {"mean_diameter_mm", s.meanDiameterMm},
            {"sections", s.sections},
            {"measured", "calipers of R's 1 mm slices across the bone axis (36 directions), ragged ends left out"}};
}

FixtureJobResult runFixtureJob(const PreparedFixture& p, const SurfaceSource& surface, engine::StageLog& log) {
    FixtureJobResult r;
    engine::FixtureParams params = p.params;
    params.voxelSizeMm = surface.voxelSizeMm;
    if (!surface.shapeWarnings.empty() && !p.acceptSurface) {
        const auto& w = surface.shapeWarnings.front();
        throw InvalidInput("the outer bone surface R is not the shaft of one bone (" + w["code"].get<std::string>() +
                           ": " + w["message"].get<std::string>() +
                           "); a fixture on it would not fit the bone that was picked: extract R again as the "
                           "warning says, or give --accept-surface to build on this R knowingly");
    }
    log.run("fixture", [&] {
        const engine::SurfaceQuery query(surface.mesh);
        engine::RigidPose pose;
        std::string how;
        if (p.pose) {
            r.plate = *p.plate;
            r.report["plate"] = p.plateSource;
            pose = *p.pose;
            how = "pose file";
        } else {
            engine::Placement where;
            if (p.placeAt) {
                where.pointLps = *p.placeAt;
            } else if (surface.defaultPlace) {
                where.pointLps = *surface.defaultPlace;
            } else {
                throw UsageError("give --pose FILE.json or --place-at X,Y,Z (the surface has no picks to place it between)");
            }
            if (!surface.boneAxis) throw UsageError("--place-at needs the bone axis: give --axis X,Y,Z");
            where.boneAxisLps = *surface.boneAxis;
            where.liftMm = p.lift;
            if (p.plate) {
                r.plate = *p.plate;
                r.report["plate"] = p.plateSource;
            } else {
                // A plate that fits: as long as the bone between the cuts allows, half as wide as the bone.
                const engine::BoneFrame f0 = engine::boneFrameAt(surface.mesh, where.pointLps, where.boneAxisLps, 15.0);
                const double available = availableLength(surface, f0, where.pointLps);
                const double reach = 0.5 * std::min(60.0, std::max(4.0, available - 4.0));
                const engine::BoneFrame f = engine::boneFrameAt(surface.mesh, where.pointLps, where.boneAxisLps, reach);
                const engine::PlateSizing sized =
                    engine::sizeDefaultPlate(available, engine::boneWidthAcross(surface.mesh, f, reach));
                r.plate = engine::analyzePlate(engine::generatePlate(sized.params), "default plate");
                r.report["plate"] = {{"generated", plateParamsJson(sized.params)},
                                     {"sized_from", {{"available_length_mm", sized.availableLengthMm},
                                                     {"bone_width_mm", sized.boneWidthMm},
                                                     {"rule", sized.rule}}}};
            }
            const engine::RigidPose tangent = engine::placePlate(query, r.plate, where);
            nlohmann::json placement = {{"point_lps_mm", toJson(where.pointLps)},
                                        {"bone_axis_lps", toJson(where.boneAxisLps)},
                                        {"lift_mm", where.liftMm},
                                        {"method", p.tangent ? "tangent" : "seated"}};
            if (p.tangent) {
                pose = tangent;
            } else {
                engine::SeatRequest req;
                req.pointLps = where.pointLps;
                req.boneAxisLps = where.boneAxisLps;
                req.liftMm = where.liftMm;
                req.clearanceMm = params.clearanceMm;
                const engine::Seat seat = engine::seatPlate(surface.mesh, r.plate, req);
                pose = seat.pose;
                placement["seat"] = {
                    {"axis_point_lps_mm", toJson(seat.frame.axisPoint)},
                    {"local_axis_lps", toJson(seat.frame.axis)},
                    {"radial_lps", toJson(seat.frame.radial)},
                    {"bone_radius_mm", seat.frame.radiusMm},
                    {"pitch_deg", seat.pitchDeg},
                    {"contacts", seat.contacts},
                    {"contact_groups", seat.contactGroups},
                    {"contact_span_mm", seat.contactSpanMm},
                    {"highest_point_lps_mm", toJson(seat.highestLps)},
                    {"vertices_under_plate", seat.verticesUnder},
                    {"rotation_from_tangent_pose_deg", engine::rotationBetweenDeg(tangent, seat.pose)},
                    {"rule", "the plate's bottom plane rests on R's highest points under its outline (no vertex of R "
                             "above it), its normal through the local axis; it may pitch along the bone (least "
                             "potential energy within ±15°), not roll"}};
            }
            how = p.placeAt ? "placed at --place-at" : "placed between the picks";
            r.report["placement"] = placement;
        }
        r.fixture = engine::designFixture(query, r.plate, pose, params);
        r.report["pose_source"] = how;
        if (surface.boneAxis) r.report["surface_size"] = surfaceSizeJson(surface.mesh, *surface.boneAxis);
    });
    const engine::FixtureResult& f = r.fixture;
    r.posedPlate = r.plate.mesh;
    for (auto& pt : r.posedPlate.points) pt = openvdb::Vec3f(f.pose.apply(Vec3d(pt)));
    const engine::MeshQuality& q = f.quality;
    nlohmann::json warnings = nlohmann::json::array();
    for (const auto& w : f.warnings) warnings.push_back({{"code", "fixture"}, {"message", w}});
    nlohmann::json& rep = r.report;
    rep["plate"]["thickness_mm"] = r.plate.thicknessMm;
    rep["plate"]["main_face_area_mm2"] = r.plate.faces[f.bottomFace].areaMm2;
    rep["plate"]["bottom_face"] = f.bottomFace;
    rep["pose"] = poseJson(f.pose);
    rep["frame_lps"] = {{"origin", toJson(f.frameOrigin)}, {"long_axis", toJson(f.frameU)},
                        {"width_axis", toJson(f.frameV)}, {"normal", toJson(f.frameW)}};
    rep["parameters"] = {{"thickness_mode", params.mode == engine::ThicknessMode::Uniform ? "uniform" : "flat-top"},
                         {"thickness_mm", f.thicknessMm},
                         {"clearance_mm", params.clearanceMm},
                         {"min_thickness_mm", params.minThicknessMm},
                         {"max_gap_mm", params.maxGapMm},
                         {"voxel_size_mm", params.voxelSizeMm}};
    rep["surface"] = surface.description;
    if (!surface.shapeWarnings.empty()) rep["surface"]["accepted_despite"] = surface.shapeWarnings;
    rep["gap_to_r_mm"] = {{"min", f.gapMinMm}, {"max", f.gapMaxMm},
                          {"measured", "height of the posed plate's bottom face above R along its normal, over the "
                                       "outline (< 0: R rises above it)"}};
    rep["volume_mm3"] = q.signedVolume;
    rep["contact_area_mm2"] = f.contactAreaMm2;
    rep["thickness"] = {{"min_mm", f.minThicknessMm}, {"max_mm", f.maxThicknessMm},
                        {"thinnest_lps_mm", toJson(f.thinnestLps)}, {"thickest_lps_mm", toJson(f.thickestLps)},
                        {"interior_min_mm", f.interiorMinThicknessMm}, {"interior_max_mm", f.interiorMaxThicknessMm},
                        {"measured", "distance from each top vertex to the bottom surface; interior: the top vertices "
                                     "farther than the thickness from the outline and the holes (near them the nearest "
                                     "bottom point can be the bottom's edge, or lie across a hole)"}};
    rep["fit"] = {{"mean_error_mm", f.fit.meanErrorMm}, {"max_error_mm", f.fit.maxErrorMm},
                  {"samples", f.fit.samples}, {"tolerance_max_mm", 0.1 * params.voxelSizeMm},
                  {"measured", "| distance to R − clearance | at the bottom's vertices and triangle centroids"}};
    rep["quality"] = {{"triangles", q.triangles}, {"vertices", q.vertices}, {"bottom_triangles", f.bottomTriangles},
                      {"top_triangles", f.topTriangles}, {"wall_triangles", f.wallTriangles},
                      {"closed", q.isClosed()}, {"manifold", q.isManifold()},
                      {"consistently_oriented", q.isConsistentlyOriented()}, {"components", q.components},
                      {"genus", q.genus()}, {"self_intersections", f.selfIntersections},
                      {"degenerate_triangles", q.degenerateTriangles}};
    r.print = engine::layOnBed(f);
    const engine::PrintLayout& bed = r.print;
    rep["print"] = {{"files", {"fixture_print.3mf", "fixture_print.stl"}},
                         {"lps_to_bed_matrix", poseJson(bed.pose)["matrix"]},
                         {"extent_mm", toJson(bed.extentMm)},
                         {"bed_mm", {200, 200}},
                         {"fits_bed", bed.fitsBed},
                         {"orientation", "the plate's outer side (its flat top in flat-top mode) on the bed, its "
                                         "long axis along x"}};
    if (!bed.fitsBed)
        warnings.push_back({{"code", "print_bed"},
                                        {"message", "the fixture (" + engine::formatNumber(bed.extentMm[0]) + " × " +
                                                        engine::formatNumber(bed.extentMm[1]) +
                                                        " mm) is larger than a 200 × 200 mm bed; fixture_print is "
                                                        "placed at the bed's corner"}});
    rep["warnings"] = warnings;
    return r;
}


PageContent writeFixtureOutputs(const std::string& dir, const SurfaceSource& surface, const FixtureJobResult& r,
                                engine::StageLog& log, bool previews, const engine::Mesh* neighbours) {
    PageContent page;
    page.viewer = previews;
    log.run("write fixture", [&] {
        engine::writeMesh(dir + "/fixture.stl", r.fixture.mesh);
        engine::writeMesh(dir + "/fixture.3mf", r.fixture.mesh);
        engine::writeMesh(dir + "/plate_posed.stl", r.posedPlate);
        // The pose for 3D Slicer: applied to the plate model (LPS), it gives plate_posed.stl.
        engine::writeItkTransform(dir + "/plate_pose.tfm", r.fixture.pose.rotation, r.fixture.pose.translation);
        // The print-ready copy: outer side down on a 200 mm bed.
        const engine::PrintLayout& bed = r.print;
        engine::MeshMetadata meta;
        meta.name = "ctfix fixture";
        meta.entries = {{"Title", "ctfix fixture"},
                        {"Application", std::string("ctfix ") + kCtfixVersion},
                        {"CreationDate", reportDate()},
                        {"Description", "patient-specific fixture from " +
                                            (surface.sourceCt.empty() ? std::string("an outer bone surface")
                                                                      : "the CT " + surface.sourceCt) +
                                            "; laid outer side down on a 200 x 200 mm bed (print frame, not patient "
                                            "space; fixture.3mf holds it in LPS)"}};
        engine::writeMesh(dir + "/fixture_print.3mf", engine::MeshFormat::ThreeMf, bed.mesh, false,
                          engine::MeshSpace::PrintBed, meta);
        engine::writeMesh(dir + "/fixture_print.stl", engine::MeshFormat::Stl, bed.mesh, false,
                          engine::MeshSpace::PrintBed);

        if (!previews) return;
        const std::string preview = dir + "/preview";
        std::filesystem::create_directories(preview);
        const engine::Vec3f bone{0.86f, 0.84f, 0.78f}, plate{0.25f, 0.5f, 0.95f};
        const auto& f = r.fixture;
        const engine::MeshLayer layerR{&surface.mesh, bone, 0.0, 1.0f, "outer surface R"};
        const engine::MeshLayer layerFixture{&f.mesh, plate, 0.05, 1.0f, "fixture"};
        engine::RenderParams top;
        top.viewDirection = -f.frameW;  // looking down onto the plate
        top.up = f.frameU;
        engine::RenderParams side;
        side.viewDirection = f.frameV;  // along the plate's width: the bottom hugging the bone
        side.up = f.frameW;
        engine::RenderParams under;
        under.viewDirection = f.frameW;  // from below: the fitted bottom
        under.up = f.frameU;
        // On R, and with the bone around it (translucent, framed out of the picture) when known.
        std::vector<engine::MeshLayer> onBone{layerR, layerFixture};
        if (neighbours) {
            onBone.insert(onBone.begin(), {neighbours, {0.7f, 0.7f, 0.68f}, 0.0, 0.35f, "bone around (translucent)"});
            onBone[1].depthBiasMm = 0.5 * surface.voxelSizeMm;  // R over the bone's own surface there
            for (auto* v : {&top, &side}) {
                v->frameLayers = {1, 2};
                v->marginFraction = 0.12;
            }
        }
        page.pictures.resize(3);
        tbb::parallel_invoke(
            [&] {
                page.pictures[0] = writeMeshPreview(preview, "fixture-on-bone.png", "The fixture on R", onBone, top,
                                                    "looking down onto the plate");
            },
            [&] {
                page.pictures[1] = writeMeshPreview(preview, "fixture-side.png", "The fixture on R, from the side", onBone,
                                                    side, "along the plate's width: the bottom on R");
            },
            [&] {
                page.pictures[2] = writeMeshPreview(preview, "fixture-bottom.png", "The fixture's bottom", {layerFixture},
                                                    under, "from below: the fitted bottom");
            });
        const double cell = surface.voxelSizeMm > 0.0 ? surface.voxelSizeMm : 0.5;
        page.meshes.push_back(pageMesh("fixture", "fixture", f.mesh, 100000, 0.5 * cell, plate));
        page.meshes.back().onTop = true;
        page.meshes.back().framed = true;
        page.view = top;
        page.meshes.push_back(pageMesh("plate", "plate model as posed", r.posedPlate, 50000, 0.5 * cell, {0.55f, 0.35f, 0.85f}, 0.5f));
        page.meshes.back().shown = false;
    });
    return page;
}

void printFixtureSummary(const FixtureJobResult& r, bool withSurfaceSize) {
    const auto& rep = r.report;
    const auto num = [](const nlohmann::json& j) { return engine::formatNumber(j.get<double>()); };
    if (withSurfaceSize && rep.contains("surface_size")) {
        const auto& z = rep["surface_size"];
        std::cout << "R: " << num(z["length_along_axis_mm"]) << " mm along the bone axis, section diameter "
                  << num(z["min_diameter_mm"]) << "–" << num(z["max_diameter_mm"]) << " mm\n";
    }
    if (rep["plate"].contains("generated")) {
        const auto& g = rep["plate"]["generated"];
        std::cout << "plate (sized from the bone): " << num(g["length_mm"]) << " × " << num(g["width_mm"]) << " × "
                  << num(g["thickness_mm"]) << " mm, " << g["holes"] << " hole(s) of " << num(g["hole_diameter_mm"])
                  << " mm\n";
    }
    if (rep.contains("placement") && rep["placement"].contains("seat")) {
        const auto& st = rep["placement"]["seat"];
        std::cout << "seat: resting on " << st["contact_groups"] << " contact region(s) (" << st["contacts"]
                  << " points), pitch " << num(st["pitch_deg"]) << "°, gap to R " << num(rep["gap_to_r_mm"]["min"])
                  << "–" << num(rep["gap_to_r_mm"]["max"]) << " mm\n";
    }
    std::cout << "fixture: " << rep["quality"]["triangles"] << " triangles, volume " << rep["volume_mm3"].get<double>()
              << " mm³, genus " << rep["quality"]["genus"] << ", thickness " << rep["thickness"]["min_mm"].get<double>()
              << "–" << rep["thickness"]["max_mm"].get<double>() << " mm, contact area "
              << rep["contact_area_mm2"].get<double>() << " mm²\n"
              << "fit to R: mean " << rep["fit"]["mean_error_mm"].get<double>() << " mm, max "
              << rep["fit"]["max_error_mm"].get<double>() << " mm (clearance "
              << rep["parameters"]["clearance_mm"].get<double>() << " mm)\n";
}

}  // namespace tools
