// SPDX-License-Identifier: Apache-2.0
// The extract job (CT → R) shared by `ctfix extract` and `ctfix run`: options, running, outputs.
#pragma once

#include "engine/pipeline/pipeline.h"
#include "tools/common/job_options.h"
#include "tools/common/report_page.h"
#include "tools/common/output_set.h"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <limits>
#include <memory>
#include <string>

namespace tools {

struct ExtractJobOptions {
    CtOptions ct;
    PickOptions picks;
    CutOptions cut;
    FrontOptions front;
    double fillValue = std::numeric_limits<double>::quiet_NaN();
    std::string patches = "flush";  ///< flush | paper
    std::string trim = "planes";    ///< planes | caps
    std::string separateBones = "on";  ///< on | off: cut off a bone that touches the picked one
    double smooth = std::numeric_limits<double>::quiet_NaN();  ///< NaN: off; else the maximum displacement, voxels
    bool noStages = false;   ///< --no-stages: no stages.vdb (and no φ(0) grid, which only it holds)
    bool noPreview = false;  ///< --no-preview: no preview/ folder
    void add(CLI::App& sub);
    void protectInputs(OutputSet& outputs) const;
};

struct ExtractJobResult {
    engine::StageLog log;
    engine::VolumeStages volume;
    engine::CutResult cut;
    engine::FrontStageResult front;
    engine::OuterSurfaceResult surface;
    engine::MaskGrid::Ptr separated;  ///< the touching bone's voxels cut off before M (or null)
    nlohmann::json report;  ///< everything report.json says (written by writeExtractOutputs)
    /// The bone's iso-surface around R (boneAroundR), once made: the previews and report.html
    /// of extract and run, and run's fixture pictures, share it.
    std::shared_ptr<const engine::Mesh> boneAround;
};

ExtractJobResult runExtractJob(const ExtractJobOptions& options, engine::Progress& progress);

/// @brief The iso-surface of the bone at the threshold in the box of the level set's initial
/// sphere (the bone around R, not the whole scan), made once and kept in `result.boneAround`.
const engine::Mesh& boneAroundR(const ExtractJobOptions& options, ExtractJobResult& result);

/// R's quality and the level set's step count, for the terminal.
void printOuterSurfaceSummary(const ExtractJobResult& result);

/// The files writeExtractOutputs writes, for the terminal: "outer_surface.stl, …, preview/".
std::string extractOutputList(const ExtractJobOptions& options);

/// outer_surface.stl/.ply, report.json, report.html, and unless switched off stages.vdb and
/// preview/, into `dir`. `extra`: more for report.html's 3D view and pictures (the fixture of
/// `ctfix run`), moved from.
void writeExtractOutputs(const std::string& dir, const ExtractJobOptions& options, ExtractJobResult& result,
                         PageContent* extra = nullptr);

}  // namespace tools
