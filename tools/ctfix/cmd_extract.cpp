// SPDX-License-Identifier: Apache-2.0
// ctfix extract: CT → cut (§3) → level set (§4) → hole filling → the outer bone surface R (§5).
#include "engine/core/mask_ops.h"
#include "engine/io/mesh_io.h"
#include "engine/io/vdb_io.h"
#include "engine/pipeline/pipeline.h"
#include "engine/preview/render.h"
#include "tools/common/cli_helpers.h"
#include "tools/common/console_progress.h"
#include "tools/common/exit_codes.h"
#include "tools/common/extract_job.h"
#include "tools/common/output_set.h"
#include "tools/ctfix/commands.h"

#include <iostream>

namespace tools {

namespace {
struct ExtractOptions {
    ExtractJobOptions job;
    std::string out;
    bool force = false;
};

int runExtract(const ExtractOptions& o, const GlobalOptions& g) {
    ConsoleProgress progress(g.quiet);
    OutputSet outputs(o.force);
    o.job.protectInputs(outputs);
    const std::string dir = outputs.add(o.out, engine::StagedOutput::Kind::Directory);
    ExtractJobResult r = runExtractJob(o.job, progress);
    noteWarnings(progress, r.report["warnings"]);
    writeExtractOutputs(dir, o.job, r);
    outputs.commitAll();
    printOuterSurfaceSummary(r);
    std::cout << "written: " << o.out << "/" << extractOutputList(o.job) << "\n";
    return kExitOk;
}
}  // namespace

void addExtractCommand(CLI::App& app, GlobalOptions& globals, Runner& runner) {
    auto o = std::make_shared<ExtractOptions>();
    auto* sub = app.add_subcommand("extract", "CT to the outer bone surface R between two picks (§3–5)");
    o->job.add(*sub);
    sub->add_option("--out", o->out, "Output folder")->required();
    sub->add_flag("--force", o->force, "Replace an existing output folder");
    addGlobalOptions(*sub, globals);
    sub->callback([o, &globals, &runner] { runner = [o, &globals] { return runExtract(*o, globals); }; });
}

}  // namespace tools
