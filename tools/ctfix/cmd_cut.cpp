// SPDX-License-Identifier: Apache-2.0
// ctfix cut: picks → optimal cutting planes (Eq. 3.1) → region M and end caps (§3, §4.3).
#include "engine/core/mask_ops.h"
#include "engine/io/vdb_io.h"
#include "engine/pipeline/pipeline.h"
#include "tools/common/cli_helpers.h"
#include "tools/common/console_progress.h"
#include "tools/common/exit_codes.h"
#include "tools/common/job_options.h"
#include "tools/common/output_set.h"
#include "tools/ctfix/commands.h"

#include <filesystem>
#include <iostream>

namespace tools {

namespace {
struct CutCommandOptions {
    CtOptions ct;
    PickOptions picks;
    CutOptions cut;
    std::string out;
    bool force = false;
};

int runCutCommand(const CutCommandOptions& o, const GlobalOptions& g) {
    o.picks.check();
    const engine::CuttingParams params = o.cut.params();
    ConsoleProgress progress(g.quiet);
    OutputSet outputs(o.force);
    outputs.protectInput(o.ct.ct);
    if (!o.picks.picksFile.empty()) outputs.protectInput(o.picks.picksFile);
    const std::string dir = outputs.add(o.out, engine::StagedOutput::Kind::Directory);

    engine::StageLog log;
    const engine::VolumeStages volume = engine::runVolumeStages(o.ct.job(), log, progress);
    const auto [startLps, endLps] = o.picks.resolve(volume, float(o.ct.threshold));
    const engine::CutResult cut = engine::runCut(volume, startLps, endLps, params, log, progress);
    for (const auto& w : cut.warnings) progress.note("warning: " + w);

    log.run("write", [&] {
        engine::writeVdb(dir + "/stages.vdb",
                         {volume.boundary, cut.planeStartNeighbourhood, cut.planeEndNeighbourhood, cut.region,
                          cut.capStart, cut.capEnd});
    });
    nlohmann::json report;
    report["command"] = "cut";
    report["command_line"] = commandLine();
    report["inputs"] = {{"ct", o.ct.ct}, {"threshold_hu", o.ct.threshold}, {"picks", o.picks.describe()}};
    report["cut"] = toJson(cut, params, volume.ct->transform());
    report["counts"] = {{"boundary", engine::countVoxels(*volume.boundary)},
                        {"region", engine::countVoxels(*cut.region)}};
    nlohmann::json warnings = nlohmann::json::array();
    for (const auto& w : cut.warnings) warnings.push_back({{"code", "cutting"}, {"message", w}});
    report["warnings"] = warnings;
    putTimings(report, log);
    writeJsonFile(dir + "/report.json", report);
    outputs.commitAll();
    const auto& xf = volume.ct->transform();
    for (const auto* p : {&cut.planeStart, &cut.planeEnd}) {
        const engine::Vec3d q = xf.indexToWorld(p->plane.point), n = engine::normalToWorld(xf, p->plane.normal);
        std::cout << (p == &cut.planeStart ? "start" : "end  ") << " plane: point (" << q[0] << ", " << q[1]
                  << ", " << q[2] << ") normal (" << n[0] << ", " << n[1] << ", " << n[2] << ") LPS, |N| "
                  << p->neighbourhoodSize << "\n";
    }
    std::cout << "region M: " << engine::countVoxels(*cut.region) << " boundary points\n"
              << "written: " << o.out << "/report.json, " << o.out << "/stages.vdb\n";
    return kExitOk;
}
}  // namespace

void addCutCommand(CLI::App& app, GlobalOptions& globals, Runner& runner) {
    auto o = std::make_shared<CutCommandOptions>();
    auto* sub = app.add_subcommand("cut", "Optimal cutting planes, region M and end caps (§3)");
    o->ct.add(*sub);
    o->picks.add(*sub);
    o->cut.add(*sub);
    sub->add_option("--out", o->out, "Output folder (report.json, stages.vdb)")->required();
    sub->add_flag("--force", o->force, "Replace an existing output folder");
    addGlobalOptions(*sub, globals);
    sub->callback([o, &globals, &runner] { runner = [o, &globals] { return runCutCommand(*o, globals); }; });
}

}  // namespace tools
