// SPDX-License-Identifier: Apache-2.0
// ctfix mesh: the iso-surface T of the bone (dual contouring, §2) as STL/PLY/OBJ.
#include "engine/io/mesh_io.h"
#include "engine/io/vdb_io.h"
#include "engine/pipeline/pipeline.h"
#include "engine/preview/render.h"
#include "tools/common/cli_helpers.h"
#include "tools/common/console_progress.h"
#include "tools/common/exit_codes.h"
#include "tools/common/output_set.h"
#include "tools/ctfix/commands.h"

#include <iostream>

namespace tools {

namespace {
struct MeshOptions {
    std::string ct;
    double threshold = 0.0;
    std::string out;
    std::string stages;
    std::string report;
    std::string preview;
    double voxelSize = 0.0;
    std::string series;
    bool force = false;
};

int runMeshCommand(const MeshOptions& o, const GlobalOptions& g) {
    ConsoleProgress progress(g.quiet);
    engine::meshFormatFromPath(o.out);  // refuse a bad extension before any work
    OutputSet outputs(o.force);
    outputs.protectInput(o.ct);
    const std::string meshTemp = outputs.add(o.out);
    const std::string stagesTemp = o.stages.empty() ? "" : outputs.add(o.stages);
    const std::string reportTemp = o.report.empty() ? "" : outputs.add(o.report);
    const std::string previewTemp = o.preview.empty() ? "" : outputs.add(o.preview);

    engine::VolumeJob job;
    job.ctPath = o.ct;
    job.threshold.boneThreshold = float(o.threshold);
    if (o.voxelSize != 0.0) job.load.voxelSize = o.voxelSize;  // ≤ 0: refused by the loader, naming it
    job.load.seriesUid = o.series;
    engine::StageLog log;
    engine::MeshResult r = engine::runMesh(job, log, progress);
    log.run("write", [&] {
        engine::writeMesh(meshTemp, engine::meshFormatFromPath(o.out), r.surface.mesh, true);
        if (!stagesTemp.empty())
            engine::writeVdb(stagesTemp, {r.volume.ct, r.volume.chi, r.volume.boundary}, true);
        if (!previewTemp.empty())
            engine::writePng(previewTemp, engine::renderMeshes({{&r.surface.mesh, {0.92f, 0.86f, 0.72f}, 0.0, 1.0f, "mesh"}}));
    });
    const auto& q = r.quality;
    if (!reportTemp.empty()) {
        nlohmann::json j;
        j["ct"] = o.ct;
        j["threshold_hu"] = o.threshold;
        j["triangles"] = q.triangles;
        j["vertices"] = q.vertices;
        j["components"] = q.components;
        j["boundary_edges"] = q.boundaryEdges;
        j["non_manifold_edges"] = q.nonManifoldEdges;
        j["non_manifold_vertices"] = q.nonManifoldVertices;
        j["coincident_vertices"] = q.coincidentVertices;
        j["degenerate_triangles"] = q.degenerateTriangles;
        j["self_intersections"] = r.selfIntersections;
        j["measured_as"] = "written: vertices at equal single-precision positions joined, as STL readers join them";
        j["euler_characteristic"] = q.eulerCharacteristic;
        j["area_mm2"] = q.area;
        j["volume_mm3"] = q.signedVolume;
        nlohmann::json stages = nlohmann::json::array();
        for (const auto& s : log.records())
            stages.push_back({{"stage", s.name}, {"seconds", s.seconds}, {"peak_rss_bytes", s.peakRssBytes}});
        j["stages"] = stages;
        writeJsonFile(reportTemp, j, true);
    }
    outputs.commitAll();
    std::cout << "mesh: " << q.triangles << " triangles, " << q.vertices << " vertices, "
              << q.components << " components, " << (q.isClosed() ? "closed" : "open")
              << (q.isManifold() ? ", manifold" : ", NOT manifold")
              << (q.degenerateTriangles ? ", " + std::to_string(q.degenerateTriangles) + " zero-area triangles" : "")
              << (r.selfIntersections ? ", " + std::to_string(r.selfIntersections) + " self-intersecting triangle pairs" : "")
              << ", area " << q.area << " mm², volume " << q.signedVolume << " mm³\n"
              << "written: " << o.out << (o.stages.empty() ? "" : ", " + o.stages)
              << (o.report.empty() ? "" : ", " + o.report) << (o.preview.empty() ? "" : ", " + o.preview)
              << "\n";
    return kExitOk;
}
}  // namespace

void addMeshCommand(CLI::App& app, GlobalOptions& globals, Runner& runner) {
    auto o = std::make_shared<MeshOptions>();
    auto* sub = app.add_subcommand("mesh", "Iso-surface of the bone by dual contouring (§2)");
    sub->add_option("--ct", o->ct, "CT: DICOM folder, .nii/.nii.gz, .nrrd/.nhdr, .mha/.mhd or .vdb")
        ->required();
    sub->add_option("--threshold", o->threshold, "Bone threshold ρ0 in HU")->required();
    sub->add_option("--out", o->out, "Output mesh: .stl (binary), .ply or .obj, in LPS mm")->required();
    sub->add_option("--stages", o->stages, "Also write the grids ct, chi, boundary to this .vdb");
    sub->add_option("--report", o->report, "Also write a JSON report");
    sub->add_option("--preview", o->preview, "Also write a PNG picture of the mesh (anterior view)");
    sub->add_option("--voxel-size", o->voxelSize, "Cubic voxel size in mm (default: finest spacing)");
    sub->add_option("--series", o->series, "DICOM SeriesInstanceUID (default: the CT series with the most slices)");
    sub->add_flag("--force", o->force, "Replace existing outputs");
    addGlobalOptions(*sub, globals);
    sub->callback([o, &globals, &runner] { runner = [o, &globals] { return runMeshCommand(*o, globals); }; });
}

}  // namespace tools
