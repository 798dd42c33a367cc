// SPDX-License-Identifier: Apache-2.0
// ctfix wrap: cut + the shrinking level set (§3, §4), with every stage grid for inspection.
#include "engine/core/mask_ops.h"
#include "engine/io/vdb_io.h"
#include "engine/pipeline/pipeline.h"
#include "tools/common/cli_helpers.h"
#include "tools/common/console_progress.h"
#include "tools/common/exit_codes.h"
#include "tools/common/job_options.h"
#include "tools/common/output_set.h"
#include "tools/common/previews.h"
#include "tools/ctfix/commands.h"

#include <filesystem>
#include <iostream>

namespace tools {

namespace {
struct WrapOptions {
    CtOptions ct;
    PickOptions picks;
    CutOptions cut;
    FrontOptions front;
    std::string out;
    bool force = false;
};

int runWrap(const WrapOptions& o, const GlobalOptions& g) {
    o.picks.check();
    const engine::CuttingParams cutParams = o.cut.params();
    const engine::OuterFrontParams frontParams = o.front.params(o.cut.holeDiameter);
    const engine::FrontEngine which = o.front.which();
    ConsoleProgress progress(g.quiet);
    OutputSet outputs(o.force);
    outputs.protectInput(o.ct.ct);
    if (!o.picks.picksFile.empty()) outputs.protectInput(o.picks.picksFile);
    const std::string dir = outputs.add(o.out, engine::StagedOutput::Kind::Directory);

    engine::StageLog log;
    const engine::VolumeStages volume = engine::runVolumeStages(o.ct.job(), log, progress);
    const auto [startLps, endLps] = o.picks.resolve(volume, float(o.ct.threshold));
    const engine::CutResult cut = engine::runCut(volume, startLps, endLps, cutParams, log, progress);
    const engine::FrontStageResult fs = engine::runOuterFront(volume, cut, frontParams, which, log, progress);
    const engine::OuterFrontResult& f = fs.front;
    nlohmann::json warnings = nlohmann::json::array();
    for (const auto& w : cut.warnings) warnings.push_back({{"code", "cutting"}, {"message", w}});
    if (!f.converged) {
        const std::string msg = "the level set hit the iteration cap (" + std::to_string(f.params.maxIterations) +
                                " steps) before it stopped moving";
        warnings.push_back({{"code", "iteration_cap"}, {"message", msg}});
    }
    for (const auto& leak : fs.leaks) warnings.push_back(frontLeakWarning(leak));
    for (const auto& w : warnings) progress.note("warning: " + w["message"].get<std::string>());

    log.run("write", [&] {
        openvdb::GridCPtrVec grids{volume.ct, volume.chi, volume.boundary, cut.region, cut.capStart, cut.capEnd,
                                   f.phiInitial, f.phi, f.front, f.tau};
        for (const auto& s : f.snapshots) {
            grids.push_back(s.phi);
            grids.push_back(s.tau);
        }
        engine::writeVdb(dir + "/stages.vdb", grids);
        std::filesystem::create_directory(dir + "/preview");
        const engine::Coord centre = engine::Coord::round(f.sphere.centre);
        writeSlicePreviews(dir + "/preview", "level-set", *volume.ct, centre,
                           {{cut.capStart.get(), {0.1f, 0.8f, 0.2f}, 0.35f},
                            {cut.capEnd.get(), {0.1f, 0.8f, 0.2f}, 0.35f},
                            {f.inside.get(), {1.0f, 0.85f, 0.0f}, 1.0f, true},
                            {f.front.get(), {1.0f, 0.1f, 0.1f}, 0.8f}});
    });
    nlohmann::json report;
    report["command"] = "wrap";
    report["inputs"] = {{"ct", o.ct.ct}, {"threshold_hu", o.ct.threshold}, {"picks", o.picks.describe()}};
    report["cut"] = toJson(cut, cutParams, volume.ct->transform());
    report["level_set"] = toJson(f);
    report["level_set"]["engine"] = o.front.engine;
    report["warnings"] = warnings;
    report["stages"] = toJson(log);
    writeJsonFile(dir + "/report.json", report);
    outputs.commitAll();
    std::cout << "level set: " << f.iterations << " steps, " << (f.converged ? "stopped" : "hit the iteration cap")
              << ", final front " << (f.history.empty() ? 0u : f.history.back().front) << " points\n"
              << "written: " << o.out << "/report.json, " << o.out << "/stages.vdb\n";
    return kExitOk;
}
}  // namespace

void addWrapCommand(CLI::App& app, GlobalOptions& globals, Runner& runner) {
    auto o = std::make_shared<WrapOptions>();
    auto* sub = app.add_subcommand("wrap", "Cut, then shrink the level set onto the outer bone surface (§3–4)");
    o->ct.add(*sub);
    o->picks.add(*sub);
    o->cut.add(*sub);
    o->front.add(*sub);
    sub->add_option("--out", o->out, "Output folder (report.json, stages.vdb)")->required();
    sub->add_flag("--force", o->force, "Replace an existing output folder");
    addGlobalOptions(*sub, globals);
    sub->callback([o, &globals, &runner] { runner = [o, &globals] { return runWrap(*o, globals); }; });
}

}  // namespace tools
