// SPDX-License-Identifier: Apache-2.0
// ctfix info: what a CT file holds, and what it costs as a sparse grid.
#include "engine/core/volume_info.h"
#include "engine/io/ct_volume.h"
#include "tools/common/cli_helpers.h"
#include "tools/common/console_progress.h"
#include "tools/common/exit_codes.h"
#include "tools/ctfix/commands.h"

#include <openvdb/tools/Count.h>

#include <iostream>

namespace tools {

namespace {
struct InfoOptions {
    std::string ct;
    bool json = false;
    double voxelSize = 0.0;
    std::string series;
    double threshold = std::numeric_limits<double>::quiet_NaN();
};

int runInfo(const InfoOptions& o, const GlobalOptions& g) {
    ConsoleProgress progress(g.quiet);
    engine::CtLoadParams load;
    if (o.voxelSize != 0.0) load.voxelSize = o.voxelSize;  // ≤ 0: refused by the loader, naming it
    load.seriesUid = o.series;
    if (std::isfinite(o.threshold)) load.boneBandThreshold = float(o.threshold);
    auto source = engine::openCtSource(o.ct, load);
    const engine::CtHeader hdr = source->header();
    engine::CtGrid::Ptr ct = engine::buildCtGrid(*source, load, progress);
    const engine::GridMemory mem = engine::gridMemory(*ct);
    const engine::CoordBBox box = engine::volumeIndexBox(*ct);
    const auto minMax = openvdb::tools::minMax(ct->tree());
    const auto& geo = hdr.geometry;
    const double h = engine::uniformVoxelSize(*ct, "info");

    nlohmann::json j;
    j["path"] = hdr.path;
    j["format"] = engine::toString(hdr.format);
    j["orientation_source"] = hdr.orientationSource;
    j["stored_type"] = hdr.storedType;
    j["dims"] = {geo.dims[0], geo.dims[1], geo.dims[2]};
    j["spacing_mm"] = toJson(geo.spacing);
    j["origin_lps_mm"] = toJson(geo.origin);
    j["direction_columns_lps"] = {
        toJson(engine::Vec3d(geo.direction(0, 0), geo.direction(1, 0), geo.direction(2, 0))),
        toJson(engine::Vec3d(geo.direction(0, 1), geo.direction(1, 1), geo.direction(2, 1))),
        toJson(engine::Vec3d(geo.direction(0, 2), geo.direction(1, 2), geo.direction(2, 2)))};
    if (!hdr.seriesUid.empty()) j["series_uid"] = hdr.seriesUid;
    if (hdr.format == engine::CtFormat::Dicom) j["files"] = hdr.fileCount;
    j["description"] = hdr.description;
    j["notes"] = hdr.notes;
    j["grid"] = {{"voxel_size_mm", h},
                 {"dims", {box.dim().x(), box.dim().y(), box.dim().z()}},
                 {"keep_policy", ct->metaValue<std::string>("keep_policy")},
                 {"active_voxels", mem.activeVoxels},
                 {"memory_bytes", mem.treeBytes},
                 {"dense_float_bytes", mem.denseFloatBytes},
                 {"dense_int16_bytes", mem.denseInt16Bytes},
                 {"min_hu", minMax.min()},
                 {"max_hu", minMax.max()}};
    if (o.json) {
        std::cout << j.dump(2) << "\n";
        return kExitOk;
    }
    std::cout << "file:         " << hdr.path << "\n"
              << "format:       " << j["format"].get<std::string>() << " (orientation from "
              << hdr.orientationSource << ")\n"
              << "stored as:    " << hdr.storedType << "\n"
              << "size:         " << geo.dims[0] << " x " << geo.dims[1] << " x " << geo.dims[2]
              << " voxels\n"
              << "spacing:      " << geo.spacing[0] << " x " << geo.spacing[1] << " x "
              << geo.spacing[2] << " mm\n"
              << "origin:       (" << geo.origin[0] << ", " << geo.origin[1] << ", " << geo.origin[2]
              << ") mm LPS\n";
    const char* axes[3] = {"i", "j", "k"};
    for (int a = 0; a < 3; ++a)
        std::cout << "axis " << axes[a] << ":       (" << geo.direction(0, a) << ", "
                  << geo.direction(1, a) << ", " << geo.direction(2, a) << ") LPS\n";
    if (!hdr.seriesUid.empty())
        std::cout << "series:       " << hdr.seriesUid << " (" << hdr.fileCount << (hdr.fileCount == 1 ? " file)\n" : " files)\n");
    std::cout << "grid:         " << box.dim().x() << " x " << box.dim().y() << " x " << box.dim().z()
              << " cubic voxels of " << h << " mm, keeping "
              << ct->metaValue<std::string>("keep_policy") << " voxels\n"
              << "values:       " << minMax.min() << " .. " << minMax.max() << " HU (active voxels)\n"
              << "memory:       " << formatBytes(double(mem.treeBytes)) << " sparse ("
              << mem.activeVoxels << " active voxels) vs " << formatBytes(double(mem.denseFloatBytes))
              << " dense float, " << formatBytes(double(mem.denseInt16Bytes)) << " dense int16\n";
    for (const auto& n : hdr.notes) std::cout << "note:         " << n << "\n";
    return kExitOk;
}
}  // namespace

void addInfoCommand(CLI::App& app, GlobalOptions& globals, Runner& runner) {
    auto o = std::make_shared<InfoOptions>();
    auto* sub = app.add_subcommand("info", "Describe a CT volume and its sparse-grid memory");
    sub->add_option("ct", o->ct, "CT: DICOM folder, .nii/.nii.gz, .nrrd/.nhdr, .mha/.mhd or .vdb")
        ->required();
    sub->add_flag("--json", o->json, "Print JSON instead of text");
    sub->add_option("--voxel-size", o->voxelSize, "Cubic voxel size in mm (default: finest spacing)");
    sub->add_option("--series", o->series, "DICOM SeriesInstanceUID (default: the CT series with the most slices)");
    sub->add_option("--threshold", o->threshold,
                    "If given, keep only bone ≥ HU and a band around it (as the pipeline does)");
    addGlobalOptions(*sub, globals);
    sub->callback([o, &globals, &runner] { runner = [o, &globals] { return runInfo(*o, globals); }; });
}

}  // namespace tools
