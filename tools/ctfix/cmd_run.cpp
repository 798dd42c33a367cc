// SPDX-License-Identifier: Apache-2.0
// ctfix run: CT → cut → level set → hole filling → R → fixture, in one command and one folder.
#include "engine/core/errors.h"
#include "tools/common/cli_helpers.h"
#include "tools/common/console_progress.h"
#include "tools/common/exit_codes.h"
#include "tools/common/extract_job.h"
#include "tools/common/fixture_job.h"
#include "tools/common/job_options.h"
#include "tools/common/output_set.h"
#include "tools/ctfix/commands.h"

#include <iostream>

namespace tools {

namespace {
struct RunOptions {
    ExtractJobOptions extract;
    FixtureJobOptions fixture;
    std::string out;
    bool force = false;
};

int runRun(const RunOptions& o, const GlobalOptions& g) {
    ConsoleProgress progress(g.quiet);
    OutputSet outputs(o.force);
    o.extract.protectInputs(outputs);
    o.fixture.protectInputs(outputs);
    const PreparedFixture prepared = prepareFixture(o.fixture);  // a bad plate or pose fails before the CT is read
    const std::string dir = outputs.add(o.out, engine::StagedOutput::Kind::Directory);
    ExtractJobResult x = runExtractJob(o.extract, progress);
    noteWarnings(progress, x.report["warnings"]);
    SurfaceSource surface = surfaceFromReport(x.surface.surface.mesh, x.report, "the extract report");
    surface.description = {{"from", "this run"}, {"voxel_size_mm", surface.voxelSizeMm}};
    x.report["command"] = "run";
    x.report["command_line"] = commandLine();
    FixtureJobResult f;
    try {
        f = runFixtureJob(prepared, surface, x.log);
    } catch (const engine::InvalidInput& e) {
        // The fixture is refused for a reason of its own (plate, pose, fit): R and its stages are
        // fine, so they are kept for `ctfix fixture --surface-from` with other plate options.
        const std::string why = e.what();
        x.report["fixture"] = {{"failed", why}};
        x.report["warnings"].push_back({{"code", "fixture_failed"}, {"message", "the fixture stage refused: " + why}});
        writeExtractOutputs(dir, o.extract, x);
        outputs.commitAll();
        printOuterSurfaceSummary(x);
        throw engine::InvalidInput(why + "\nthe extract outputs (R, stages, report.json) are kept in " + o.out +
                                   "; `ctfix fixture --surface-from " + o.out +
                                   " --out FOLDER …` builds on them with other fixture options");
    }
    noteWarnings(progress, f.report["warnings"]);
    // The bone around R, for the fixture's pictures (and later extract's previews and page).
    const engine::Mesh* neighbours =
        o.extract.noPreview ? nullptr : x.log.run("bone around R", [&] { return &boneAroundR(o.extract, x); });
    PageContent fixturePage = writeFixtureOutputs(dir, surface, f, x.log, !o.extract.noPreview, neighbours);
    x.report["fixture"] = f.report;
    for (const auto& w : f.report["warnings"]) x.report["warnings"].push_back(w);
    writeExtractOutputs(dir, o.extract, x, &fixturePage);  // also report.json, with every stage's timing
    outputs.commitAll();
    printOuterSurfaceSummary(x);
    printFixtureSummary(f, false);
    std::cout << "written: " << o.out << "/fixture.stl, fixture.3mf, fixture_print.3mf, fixture_print.stl, plate_posed.stl, plate_pose.tfm, "
              << extractOutputList(o.extract) << "\n";
    return kExitOk;
}
}  // namespace

void addRunCommand(CLI::App& app, GlobalOptions& globals, Runner& runner) {
    auto o = std::make_shared<RunOptions>();
    auto* sub = app.add_subcommand("run", "CT to a printable fixture in one command: extract (§3–5), then fixture (§6)");
    o->extract.add(*sub);
    o->fixture.add(*sub);
    sub->add_option("--out", o->out, "Output folder")->required();
    sub->add_flag("--force", o->force, "Replace an existing output folder");
    addGlobalOptions(*sub, globals);
    sub->callback([o, &globals, &runner] { runner = [o, &globals] { return runRun(*o, globals); }; });
}

}  // namespace tools
