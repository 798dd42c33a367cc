// SPDX-License-Identifier: Apache-2.0
// ctfix plate: preliminary plate models like the paper's Fig. 1.
// ctfix fixture: a plate posed on R → a printable fixture whose bottom fits the bone (§6).
#include "engine/fixture/plate.h"
#include "engine/io/mesh_io.h"
#include "engine/meshing/mesh_quality.h"
#include "tools/common/cli_helpers.h"
#include "tools/common/console_progress.h"
#include "tools/common/exit_codes.h"
#include "tools/common/fixture_job.h"
#include "tools/common/job_options.h"
#include "tools/common/output_set.h"
#include "tools/ctfix/commands.h"

#include <iostream>

namespace tools {

namespace {

struct PlateOptions {
    engine::PlateParams params;
    std::string out;
    bool force = false;
};

int runPlate(const PlateOptions& o) {
    const engine::Mesh mesh = engine::generatePlate(o.params);  // refuses bad dimensions first
    engine::meshFormatFromPath(o.out);
    OutputSet outputs(o.force);
    const std::string path = outputs.add(o.out);
    engine::writeMesh(path, engine::meshFormatFromPath(o.out), mesh, true, engine::MeshSpace::Model);
    outputs.commitAll();
    const engine::MeshQuality q = engine::analyzeMesh(mesh);
    std::cout << "plate: " << o.params.lengthMm << " × " << o.params.widthMm << " × " << o.params.thicknessMm << " mm, "
              << o.params.holes << " hole(s), " << q.triangles << " triangles, volume " << q.signedVolume
              << " mm³ → " << o.out << "\n";
    return kExitOk;
}

struct FixtureCommandOptions {
    FixtureJobOptions job;
    std::string surfaceFrom;
    std::string surface;
    double voxelSize = 0.0;
    std::vector<double> axis;
    std::string out;
    bool force = false;
};

int runFixtureCommand(const FixtureCommandOptions& o, const GlobalOptions& g) {
    if (o.surfaceFrom.empty() == o.surface.empty())
        throw UsageError("give the outer bone surface one way: --surface-from DIR (a ctfix extract output) or --surface FILE");
    if (!o.surface.empty() && o.job.pose.empty() && o.job.placeAt.empty())
        throw UsageError("with --surface FILE, give --pose FILE.json or --place-at X,Y,Z");
    ConsoleProgress progress(g.quiet);
    OutputSet outputs(o.force);
    o.job.protectInputs(outputs);
    if (!o.surfaceFrom.empty()) outputs.protectInput(o.surfaceFrom);
    if (!o.surface.empty()) outputs.protectInput(o.surface);
    const PreparedFixture prepared = prepareFixture(o.job);
    const SurfaceSource surface =
        o.surfaceFrom.empty() ? surfaceFromFile(o.surface, o.voxelSize, o.axis) : surfaceFromExtract(o.surfaceFrom);
    const std::string dir = outputs.add(o.out, engine::StagedOutput::Kind::Directory);
    engine::StageLog log;
    FixtureJobResult r = runFixtureJob(prepared, surface, log);
    noteWarnings(progress, r.report["warnings"]);
    PageContent page = writeFixtureOutputs(dir, surface, r, log);
    nlohmann::json report;
    report["command"] = "fixture";
    report["command_line"] = commandLine();
    report["fixture"] = r.report;
    report["warnings"] = r.report["warnings"];
    putTimings(report, log);
    // The page shows every stage's timing but its own, which report.json (written after it) has.
    log.run("report page", [&] {
        // R is the bone of this page (no CT here): shown and framed, the fixture drawn over it.
        PageMesh surfaceR = pageMesh("R", "outer surface R", surface.mesh, 150000, surface.voxelSizeMm, {0.94f, 0.55f, 0.08f});
        surfaceR.framed = true;
        page.meshes.insert(page.meshes.begin(), std::move(surfaceR));
        writeReportPage(dir + "/report.html", report, page);
    });
    putTimings(report, log);
    writeJsonFile(dir + "/report.json", report);
    outputs.commitAll();
    printFixtureSummary(r);
    std::cout << "written: " << o.out
              << "/fixture.stl, fixture.3mf, fixture_print.3mf, fixture_print.stl, plate_posed.stl, plate_pose.tfm, report.json, report.html, preview/\n";
    return kExitOk;
}

}  // namespace

void addPlateCommand(CLI::App& app, GlobalOptions& globals, Runner& runner) {
    auto o = std::make_shared<PlateOptions>();
    auto* sub = app.add_subcommand("plate", "Generate a preliminary plate model (Fig. 1): a bar with rounded ends and screw holes");
    sub->add_option("--length", o->params.lengthMm, "Length, mm (default 60)");
    sub->add_option("--width", o->params.widthMm, "Width, mm (default 12)");
    sub->add_option("--thickness", o->params.thicknessMm, "Thickness, mm (default 3)");
    sub->add_option("--holes", o->params.holes, "Screw holes along the long axis (default 4)");
    sub->add_option("--hole-diameter", o->params.holeDiameterMm, "Screw hole diameter, mm (default 3.5)");
    sub->add_option("--waist", o->params.waist, "Narrow the outline between the holes by this fraction of the width, 0–0.6 (default 0)");
    sub->add_option("--out", o->out, "Output mesh: .stl, .obj, .ply or .3mf")->required();
    sub->add_flag("--force", o->force, "Replace an existing file");
    addGlobalOptions(*sub, globals);
    sub->callback([o, &runner] { runner = [o] { return runPlate(*o); }; });
}

void addFixtureCommand(CLI::App& app, GlobalOptions& globals, Runner& runner) {
    auto o = std::make_shared<FixtureCommandOptions>();
    auto* sub = app.add_subcommand("fixture", "Fit a plate to the outer bone surface R: a printable fixture (§6)");
    sub->add_option("--surface-from", o->surfaceFrom, "Output folder of ctfix extract (R, voxel size, bone axis, picks)");
    sub->add_option("--surface", o->surface, "Or: the outer bone surface as a mesh file (LPS mm)");
    sub->add_option("--voxel-size", o->voxelSize, "With --surface: the CT's voxel size, mm (default: R's median edge)");
    sub->add_option("--axis", o->axis, "With --surface: the bone axis for --place-at, LPS (default: R's principal axis)")
        ->delimiter(',')
        ->expected(3);
    o->job.add(*sub);
    sub->add_option("--out", o->out, "Output folder")->required();
    sub->add_flag("--force", o->force, "Replace an existing output folder");
    addGlobalOptions(*sub, globals);
    sub->callback([o, &globals, &runner] { runner = [o, &globals] { return runFixtureCommand(*o, globals); }; });
}

}  // namespace tools
