// SPDX-License-Identifier: Apache-2.0
// The fixture job (R + plate + pose → a printable fixture, §6) shared by `ctfix fixture` and
// `ctfix run`: options, reading the plate and pose, running, outputs.
#pragma once

#include "engine/fixture/fixture.h"
#include "engine/cutting/bone_sections.h"
#include "engine/pipeline/stage_log.h"
#include "tools/common/output_set.h"
#include "tools/common/report_page.h"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace tools {

struct FixtureJobOptions {
    std::string plate;            ///< model file; empty: a generated default plate
    std::string pose;             ///< pose JSON; or
    std::vector<double> placeAt;  ///< automatic placement at this LPS point
    double lift = 0.0;
    std::string placement = "seated";
    std::string mode = "flat-top";
    double thickness = std::numeric_limits<double>::quiet_NaN();  ///< NaN: the plate model's
    double clearance = 0.0;
    double minThickness = 0.5;
    double maxGap = 10.0;
    bool acceptSurface = false;
    void add(CLI::App& sub);
    void protectInputs(OutputSet& outputs) const;
};

/// The plate, pose and parameters, read and checked before any heavy work.
struct PreparedFixture {
    std::optional<engine::PlateModel> plate; ///< from --plate; none: a default plate sized from R
    nlohmann::json plateSource;              ///< the file (a sized default plate is described by the job)
    std::optional<engine::RigidPose> pose;   ///< from --pose
    std::optional<engine::Vec3d> placeAt;    ///< from --place-at
    double lift = 0.0;
    bool tangent = false;                    ///< --placement tangent: §6's pose, tangent at one point
    bool acceptSurface = false;              ///< --accept-surface: build on R despite multiple_bones / not_a_tube
    engine::FixtureParams params;            ///< voxel size filled in later
};

/// @throw UsageError / InvalidInput / IoError naming the option or file.
PreparedFixture prepareFixture(const FixtureJobOptions& options);

/// @brief Read a pose file: {"matrix": 4×4 rows} or {"translation": [x,y,z], "rotation": {"axis":
/// [..], "angle_deg": a} | {"matrix": 3×3 rows} | {"quaternion": [w,x,y,z]}}, optional
/// "coordinate_system": "LPS" (default) or "RAS". Maps model mm to patient mm.
/// @throw InvalidInput naming the file and the field.
engine::RigidPose readPoseFile(const std::string& path);

/// The outer surface the fixture is fitted to, and what is known about it.
struct SurfaceSource {
    engine::Mesh mesh;
    double voxelSizeMm = 0.5;
    std::optional<engine::Vec3d> boneAxis;      ///< LPS, start → end
    std::optional<engine::Vec3d> defaultPlace;  ///< LPS, between the picks
    struct PlaneLps {
        engine::Vec3d point, normal;
    };
    std::vector<PlaneLps> planes;               ///< the cutting planes, when known
    std::string sourceCt;                       ///< the CT R came from, when known
    std::vector<nlohmann::json> shapeWarnings;  ///< the extract's multiple_bones / not_a_tube warnings
    nlohmann::json description;
};

/// R and what an extract report says about it: voxel size, bone axis (v_s + v_e), the midpoint
/// of the snapped picks. `where` names the report in messages.
SurfaceSource surfaceFromReport(engine::Mesh mesh, const nlohmann::json& report, const std::string& where);
/// R from an `extract` output folder (outer_surface.ply and report.json).
SurfaceSource surfaceFromExtract(const std::string& dir);
/// R from a mesh file; the voxel size is R's median edge length unless given, the axis its
/// principal axis unless given.
SurfaceSource surfaceFromFile(const std::string& path, double voxelSizeMm, const std::vector<double>& axis);

struct FixtureJobResult {
    engine::PlateModel plate;  ///< the plate used (the file's, or the default sized from R)
    engine::FixtureResult fixture;
    engine::Mesh posedPlate;
    engine::PrintLayout print;  ///< the print-ready copy
    nlohmann::json report;  ///< the "fixture" section of report.json
};

FixtureJobResult runFixtureJob(const PreparedFixture& prepared, const SurfaceSource& surface, engine::StageLog& log);

/// fixture.stl, fixture.3mf, plate_posed.stl, the print-ready fixture_print.3mf/.stl and (with
/// `previews`) preview/fixture-*.png into `dir`. Returns, with `previews`, the pictures and the
/// posed plate's and the fixture's display meshes for report.html. `neighbours`: the bone
/// around R (`run` has the CT), drawn translucent in the pictures of the fixture on R.
PageContent writeFixtureOutputs(const std::string& dir, const SurfaceSource& surface, const FixtureJobResult& result,
                                engine::StageLog& log, bool previews = true,
                                const engine::Mesh* neighbours = nullptr);

/// R's sections between the planes for report.json, and the warnings they give
/// (`multiple_bones`, `not_a_tube`).
nlohmann::json sectionShapeJson(const engine::SectionShape& shape);
std::vector<nlohmann::json> sectionShapeWarnings(const engine::SectionShape& shape);

/// R's size along the bone axis (length, section calipers) for report.json.
nlohmann::json surfaceSizeJson(const engine::Mesh& r, const engine::Vec3d& axis);

/// One line per fact for the terminal (R's size too unless the extract summary said it).
void printFixtureSummary(const FixtureJobResult& result, bool withSurfaceSize = true);

}  // namespace tools
