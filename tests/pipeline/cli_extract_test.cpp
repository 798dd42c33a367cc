// SPDX-License-Identifier: Apache-2.0
// ctfix extract end to end: outputs, report, stage grids; bad parameters write nothing.
#include "tests/support/itk_nrrd.h"
#include "tests/support/test_support.h"

#include "engine/io/markups.h"
#include "engine/io/ct_volume.h"
#include "engine/io/vdb_io.h"

#include <gtest/gtest.h>
#include <teem/nrrd.h>
#include <openvdb/io/File.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <cstdint>
#include <cstdlib>
#include <sys/wait.h>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "engine/core/allocator_tuning.h"
#include "engine/phantom/phantom.h"

using testing_support::exists;
using testing_support::commaTriple;
using testing_support::readBytes;
using testing_support::readJson;
using testing_support::suggestedPipelineArgs;
using testing_support::runCtfix;
using testing_support::TempDir;

namespace {

struct Phantom {
    TempDir dir;
    std::string args;  // --ct … --threshold … --hole-diameter … --start … --end …
    Phantom() {
        EXPECT_EQ(runCtfix("phantom --size 64,64,76 --spacing 0.7 --out " + dir.file("p.nii.gz") + " -q"), 0);
        args = suggestedPipelineArgs(dir.file("p.nii.gz")) + " -q";
    }
};

TEST(CliExtract, WritesTheSurfaceTheStagesTheReportAndPreviews) {
    Phantom p;
    std::string err;
    ASSERT_EQ(runCtfix("extract" + p.args + " --out " + p.dir.file("x"), nullptr, &err), 0) << err;
    const auto rep = readJson(p.dir.file("x/report.json"));
    const auto& q = rep["outer_surface"];
    EXPECT_EQ(q["components"], 1);
    EXPECT_EQ(q["boundary_loops"], 2);
    EXPECT_EQ(q["non_manifold_edges"], 0);
    EXPECT_EQ(q["misoriented_edges"], 0);
    EXPECT_GT(q["area_mm2"].get<double>(), 0.0);
    EXPECT_TRUE(rep["warnings"].empty()) << rep["warnings"].dump();
    for (const char* k : {"boundary", "region", "front_between_caps", "hole_patch", "patch", "iterations"})
        EXPECT_TRUE(rep["counts"].contains(k)) << k;
    EXPECT_GT(rep["counts"]["front_between_caps"].get<int>(), 0);
    for (const char* k : {"inputs", "cut", "level_set", "hole_filling", "stages"}) EXPECT_TRUE(rep.contains(k)) << k;
    // Per-stage wall time and peak memory.
    ASSERT_FALSE(rep["stages"].empty());
    // The binary STL holds exactly the report's triangles.
    std::ifstream stl(p.dir.file("x/outer_surface.stl"), std::ios::binary);
    char header[80];
    std::uint32_t count = 0;
    stl.read(header, 80);
    stl.read(reinterpret_cast<char*>(&count), 4);
    EXPECT_EQ(std::int64_t(count), q["triangles"].get<std::int64_t>());
    EXPECT_TRUE(exists(p.dir.file("x/outer_surface.ply")));
    for (const char* png : {"outer-surface.png", "outer-surface-on-bone.png", "stages-axial.png", "stages-sagittal.png",
                            "stages-coronal.png"})
        EXPECT_TRUE(exists(p.dir.file(std::string("x/preview/") + png))) << png;
    // report.html: one file with the viewer, its data and every picture inside (no file or
    // network reference); tests/report/check_report_html.py opens it in Chromium.
    {
        const std::string html = readBytes(p.dir.file("x/report.html"));
        EXPECT_NE(html.find("<canvas id=\"ctfix-viewer\""), std::string::npos);
        EXPECT_NE(html.find("id=\"ctfix-data\""), std::string::npos);
        EXPECT_NE(html.find("Content-Security-Policy"), std::string::npos);
        for (const char* ref : {"src=\"http", "href=\"http", "src=\"file", "src=\"preview/", "<link "})
            EXPECT_EQ(html.find(ref), std::string::npos) << ref;
        std::size_t pictures = 0;
        for (std::size_t at = 0; (at = html.find("src=\"data:image/png;base64,", at)) != std::string::npos; ++at) ++pictures;
        std::size_t written = 0;
        for (const auto& e : std::filesystem::directory_iterator(p.dir.file("x/preview"))) written += e.path().extension() == ".png";
        EXPECT_GE(written, 5u);
        EXPECT_EQ(pictures, written) << "every preview picture is in the page";
        EXPECT_LT(html.size(), 10u << 20);
        for (const char* section : {"id=\"warnings\"", "id=\"quality\"", "id=\"parameters\"", "id=\"timings\""})
            EXPECT_NE(html.find(section), std::string::npos) << section;
    }
    // Every stage grid the issue names, readable by OpenVDB's own tool.
    ASSERT_EQ(std::system(("vdb_print -l " + p.dir.file("x/stages.vdb") + " > " + p.dir.file("list.txt")).c_str()), 0);
    std::ifstream lin(p.dir.file("list.txt"));
    const std::string listing{std::istreambuf_iterator<char>(lin), {}};
    for (const char* g : {"ct", "chi", "boundary", "region", "cap_start", "cap_end", "phi_initial", "phi", "front",
                          "tau", "front_between_caps", "hole_patch", "ct_filled"})
        EXPECT_NE(listing.find(std::string("Name: ") + g + "\n"), std::string::npos) << g;
    // The command line in the report, as it can be run again. (stages.vdb names the command and
    // the report, not the line: --threads and --out must not change its bytes.)
    const std::string line = rep["command_line"].get<std::string>();
    EXPECT_EQ(line.rfind("ctfix extract --ct ", 0), 0u) << line;
    EXPECT_NE(line.find(" --threshold "), std::string::npos) << line;
    EXPECT_NE(line.find(" --out " + p.dir.file("x")), std::string::npos) << line;
    {
        openvdb::io::File file(p.dir.file("x/stages.vdb"));
        file.open();
        EXPECT_EQ(file.getMetadata()->metaValue<std::string>("ctfix_command"), "extract");
        file.close();
    }
    // Existing outputs are never overwritten without --force.
    EXPECT_EQ(runCtfix("extract" + p.args + " --out " + p.dir.file("x"), nullptr, &err), 3);
    EXPECT_NE(err.find("exists"), std::string::npos) << err;
    EXPECT_NE(err.find("--force"), std::string::npos) << "the message says how to replace it: " << err;
}

TEST(CliExtract, AFillValueBelowTheThresholdIsRefusedBeforeAnythingIsWritten) {
    Phantom p;
    std::string err;
    EXPECT_EQ(runCtfix("extract" + p.args + " --fill-value -500 --out " + p.dir.file("y"), nullptr, &err), 3);
    EXPECT_NE(err.find("--fill-value"), std::string::npos) << err;
    EXPECT_FALSE(exists(p.dir.file("y")));
    EXPECT_EQ(runCtfix("extract" + p.args + " --patches bogus --out " + p.dir.file("y"), nullptr, &err), 2);
    EXPECT_NE(err.find("--patches"), std::string::npos) << err;
    EXPECT_FALSE(exists(p.dir.file("y")));
}

// R ends on the cutting planes by default; --trim caps gives §5's edge; a bad value writes nothing.
TEST(CliExtract, RIsCutByThePlanesOrEndsWhereTheCapsBegin) {
    Phantom p;
    std::string err;
    ASSERT_EQ(runCtfix("extract" + p.args + " --no-preview --out " + p.dir.file("planes"), nullptr, &err), 0) << err;
    ASSERT_EQ(runCtfix("extract" + p.args + " --no-preview --trim caps --out " + p.dir.file("caps"), nullptr, &err), 0) << err;
    const auto planes = readJson(p.dir.file("planes/report.json")), caps = readJson(p.dir.file("caps/report.json"));
    EXPECT_EQ(planes["hole_filling"]["trim"], "planes");
    EXPECT_EQ(caps["hole_filling"]["trim"], "caps");
    for (const auto* rep : {&planes, &caps}) {
        const auto& q = (*rep)["outer_surface"];
        EXPECT_EQ(q["components"], 1);
        EXPECT_EQ(q["boundary_loops"], 2);
        EXPECT_EQ(q["self_intersections"], 0);
        EXPECT_TRUE((*rep)["warnings"].empty()) << (*rep)["warnings"].dump();
    }
    EXPECT_LE(planes["outer_surface"]["boundary_off_plane_mm"].get<double>(), 0.01);
    EXPECT_TRUE(planes["outer_surface"].contains("plane_holes_closed"));
    EXPECT_FALSE(caps["outer_surface"].contains("boundary_off_plane_mm")) << "no plane distance is claimed for the caps";
    EXPECT_EQ(runCtfix("extract" + p.args + " --trim staircase --out " + p.dir.file("y"), nullptr, &err), 2);
    EXPECT_NE(err.find("--trim"), std::string::npos) << err;
    EXPECT_FALSE(exists(p.dir.file("y")));
}

// The edited CT around R goes back to 3D Slicer and ITK-SNAP as a volume: ct_filled.nrrd holds
// stages.vdb's grid 'ct_filled' over its active box, voxel for voxel (int16 HU), in its place.
TEST(CliExtract, TheEditedCtIsWrittenAsAVolumeWhereTheStageGridIs) {
    Phantom p;
    std::string err;
    ASSERT_EQ(runCtfix("extract" + p.args + " --no-preview --out " + p.dir.file("x"), nullptr, &err), 0) << err;
    ASSERT_TRUE(exists(p.dir.file("x/ct_filled.nrrd")));
    engine::CtGrid::Ptr filled;
    for (const auto& g : engine::readVdb(p.dir.file("x/stages.vdb")))
        if (g->getName() == "ct_filled") filled = openvdb::gridPtrCast<engine::CtGrid>(g);
    ASSERT_TRUE(filled);
    const engine::CoordBBox box = filled->evalActiveVoxelBoundingBox();
    const engine::CtHeader h = engine::readCtHeader(p.dir.file("x/ct_filled.nrrd"));
    for (int a = 0; a < 3; ++a) {
        EXPECT_EQ(h.geometry.dims[a], box.dim()[a]);
        EXPECT_NEAR(h.geometry.origin[a], filled->transform().indexToWorld(box.min())[a], 1e-4);
        EXPECT_NEAR(h.geometry.spacing[a], filled->voxelSize()[a], 1e-6);
    }
    auto src = engine::openCtSource(p.dir.file("x/ct_filled.nrrd"), engine::CtLoadParams());
    std::vector<float> slice(std::size_t(h.geometry.dims[0] * h.geometry.dims[1]));
    auto acc = filled->getConstAccessor();
    std::size_t differ = 0, seen = 0;
    for (std::int64_t k = 0; k < h.geometry.dims[2]; ++k) {
        src->readSlice(k, slice.data());
        for (std::int64_t j = 0; j < h.geometry.dims[1]; ++j)
            for (std::int64_t i = 0; i < h.geometry.dims[0]; ++i, ++seen) {
                const float want = std::nearbyint(acc.getValue(box.min() + engine::Coord(int(i), int(j), int(k))));
                if (std::abs(slice[std::size_t(j * h.geometry.dims[0] + i)] - want) > 0.5f) ++differ;
            }
    }
    EXPECT_GT(seen, 0u);
    EXPECT_EQ(differ, 0u);
    // The R-only batch mode writes no volume.
    ASSERT_EQ(runCtfix("extract" + p.args + " --no-stages --no-preview --out " + p.dir.file("y"), nullptr, &err), 0)
        << err;
    EXPECT_FALSE(exists(p.dir.file("y/ct_filled.nrrd")));
    // Without previews the page is words only: no viewer, no pictures, no three.js.
    const std::string html = readBytes(p.dir.file("y/report.html"));
    EXPECT_NE(html.find("id=\"warnings\""), std::string::npos);
    EXPECT_EQ(html.find("<canvas"), std::string::npos);
    EXPECT_EQ(html.find("<script"), std::string::npos);
    EXPECT_EQ(html.find("data:image/png"), std::string::npos);
    EXPECT_LT(html.size(), 200u << 10);
}

namespace {
/// Every number in `j` is stored as floating point (Slicer's older markups readers take no
/// integers for coordinates and matrices).
bool allNumbersFloat(const nlohmann::json& j) {
    if (j.is_number()) return j.is_number_float();
    if (j.is_structured())
        for (const auto& e : j)
            if (!allNumbersFloat(e)) return false;
    return true;
}
}  // namespace

// The cutting planes go to 3D Slicer as plane markups: a pointNormal plane through the plane's
// point with its normal (baseToNode: a right-handed orthonormal frame whose z is the normal and
// whose origin is the point, LPS), one per file, every number a float.
TEST(CliExtract, TheCuttingPlanesAreWrittenAsSlicerPlaneMarkups) {
    Phantom p;
    std::string err;
    ASSERT_EQ(runCtfix("extract" + p.args + " --no-stages --no-preview --out " + p.dir.file("x"), nullptr, &err), 0) << err;
    const auto rep = readJson(p.dir.file("x/report.json"));
    for (const char* end : {"start", "end"}) {
        const auto doc = readJson(p.dir.file(std::string("x/plane_") + end + ".mrk.json"));
        ASSERT_EQ(doc["markups"].size(), 1u);
        const auto& m = doc["markups"][0];
        EXPECT_EQ(m["type"], "Plane");
        EXPECT_EQ(m["planeType"], "pointNormal");
        EXPECT_EQ(m["coordinateSystem"], "LPS");
        EXPECT_TRUE(allNumbersFloat(doc)) << end;
        ASSERT_EQ(m["controlPoints"].size(), 1u);
        const auto& plane = rep["cut"]["planes"][end];
        const auto& b = m["baseToNode"];
        ASSERT_EQ(b.size(), 16u);
        const auto col = [&](int c) { return openvdb::Vec3d(b[c].get<double>(), b[4 + c].get<double>(), b[8 + c].get<double>()); };
        for (int a = 0; a < 3; ++a) {
            EXPECT_NEAR(m["controlPoints"][0]["position"][a].get<double>(), plane["point_lps_mm"][a].get<double>(), 1e-9);
            EXPECT_NEAR(col(3)[a], plane["point_lps_mm"][a].get<double>(), 1e-9);
            EXPECT_NEAR(col(2)[a], plane["normal_lps"][a].get<double>(), 1e-9);
        }
        EXPECT_NEAR(col(0).length(), 1.0, 1e-12);
        EXPECT_NEAR(col(1).length(), 1.0, 1e-12);
        EXPECT_NEAR(col(0).dot(col(1)), 0.0, 1e-12);
        EXPECT_NEAR((col(0).cross(col(1)) - col(2)).length(), 0.0, 1e-9) << "right-handed, z the normal";
        EXPECT_EQ(m["size"].size(), 3u);
        const double half = 0.5 * m["size"][0].get<double>();
        EXPECT_NEAR(m["planeBounds"][1].get<double>(), half, 1e-12);
        EXPECT_GT(half, 0.5 * rep["outer_surface"]["size"]["max_diameter_mm"].get<double>()) << "the square spans the bone";
    }
}

// The stages go to 3D Slicer as a segmentation: stages.seg.nrrd holds one layer per stage
// (list axis first, LPS, the CT's voxel geometry over the box around R), each layer exactly the
// stage grid of stages.vdb there, with the segment fields Slicer reads.
TEST(CliExtract, TheStagesAreASlicerSegmentationOverTheCt) {
    Phantom p;
    std::string err;
    ASSERT_EQ(runCtfix("extract" + p.args + " --no-preview --out " + p.dir.file("x"), nullptr, &err), 0) << err;
    Nrrd* nrrd = nrrdNew();
    ASSERT_EQ(nrrdLoad(nrrd, p.dir.file("x/stages.seg.nrrd").c_str(), nullptr), 0);
    ASSERT_EQ(nrrd->dim, 4u);
    EXPECT_EQ(nrrd->type, nrrdTypeUChar);
    EXPECT_EQ(nrrd->space, nrrdSpaceLeftPosteriorSuperior);
    EXPECT_EQ(nrrd->axis[0].kind, nrrdKindList);
    for (int a = 1; a < 4; ++a) EXPECT_EQ(nrrd->axis[a].kind, nrrdKindDomain);
    const std::vector<std::string> ids{"chi", "region", "cap_start", "cap_end", "front_between_caps", "hole_patch",
                                       "outer_surface"};
    ASSERT_EQ(nrrd->axis[0].size, ids.size());
    const auto value = [&](const std::string& key) {
        const char* v = nrrdKeyValueGet(nrrd, key.c_str());
        std::string out = v ? v : "";
        std::free(const_cast<char*>(v));
        return out;
    };
    for (std::size_t s = 0; s < ids.size(); ++s) {
        const std::string k = "Segment" + std::to_string(s) + "_";
        EXPECT_EQ(value(k + "ID"), ids[s]);
        EXPECT_EQ(value(k + "Layer"), std::to_string(s));
        EXPECT_EQ(value(k + "LabelValue"), "1");
        EXPECT_FALSE(value(k + "Name").empty());
        const std::string colour = value(k + "Color");
        EXPECT_EQ(std::count(colour.begin(), colour.end(), ' '), 2) << colour;
    }
    // The voxel geometry is the CT's: stages.vdb's grid transform maps the file's first voxel
    // to its space origin, each axis to its space direction.
    openvdb::io::File file(p.dir.file("x/stages.vdb"));
    file.open();
    const auto grid = [&](const std::string& name) { return openvdb::gridPtrCast<openvdb::BoolGrid>(file.readGrid(name)); };
    const auto chi = grid("chi"), region = grid("region");
    ASSERT_TRUE(chi && region);
    const auto& xf = chi->transform();
    const openvdb::Vec3d o(nrrd->spaceOrigin[0], nrrd->spaceOrigin[1], nrrd->spaceOrigin[2]);
    const openvdb::Coord first = openvdb::Coord::round(xf.worldToIndex(o));
    EXPECT_LT((xf.indexToWorld(first) - o).length(), 1e-4);
    for (int a = 0; a < 3; ++a) {
        openvdb::Coord step = first;
        step[a] += 1;
        const openvdb::Vec3d d = xf.indexToWorld(step) - xf.indexToWorld(first);
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(nrrd->axis[a + 1].spaceDirection[c], d[c], 1e-5);
    }
    // Each layer is its stage grid there, voxel by voxel (chi and region), and R's layer is not empty.
    const std::size_t L = ids.size(), nx = nrrd->axis[1].size, ny = nrrd->axis[2].size, nz = nrrd->axis[3].size;
    const auto* data = static_cast<const unsigned char*>(nrrd->data);
    std::size_t differ = 0, onChi = 0, onR = 0;
    auto ca = chi->getConstAccessor();
    auto ra = region->getConstAccessor();
    for (std::size_t k = 0; k < nz; ++k)
        for (std::size_t j = 0; j < ny; ++j)
            for (std::size_t i = 0; i < nx; ++i) {
                const openvdb::Coord c = first + openvdb::Coord(int(i), int(j), int(k));
                const unsigned char* v = data + ((k * ny + j) * nx + i) * L;
                differ += (v[0] != 0) != ca.isValueOn(c);
                differ += (v[1] != 0) != ra.isValueOn(c);
                onChi += v[0];
                onR += v[6];
            }
    file.close();
    EXPECT_EQ(differ, 0u);
    EXPECT_GT(onChi, 1000u);
    EXPECT_GT(onR, 100u);
    // ITK (Slicer's and ITK-SNAP's reader) reads the same file as a 3-D image of 7 components
    // per voxel with the same geometry and the same bytes.
    const testing_support::ItkNrrd itk = testing_support::readNrrdWithItk(p.dir.file("x/stages.seg.nrrd"));
    EXPECT_EQ(itk.dimensions, 3u);
    EXPECT_EQ(itk.components, L);
    EXPECT_EQ(itk.componentType, "unsigned_char");
    ASSERT_EQ(itk.size.size(), 3u);
    for (int a = 0; a < 3; ++a) {
        EXPECT_EQ(itk.size[std::size_t(a)], nrrd->axis[a + 1].size);
        EXPECT_NEAR(itk.origin[std::size_t(a)], nrrd->spaceOrigin[a], 1e-6);
        for (int c = 0; c < 3; ++c)
            EXPECT_NEAR(itk.spacing[std::size_t(a)] * itk.direction[std::size_t(a)][std::size_t(c)],
                        nrrd->axis[a + 1].spaceDirection[c], 1e-6);
    }
    ASSERT_EQ(itk.bytes.size(), L * nx * ny * nz);
    EXPECT_EQ(std::memcmp(itk.bytes.data(), data, itk.bytes.size()), 0);
    nrrdNuke(nrrd);
}

// `ctfix view` starts vdb_view with the stages on its standard input (vdb_view reads stdin
// whenever it is not a terminal); --print says the command; no stages.vdb is a clear refusal.
TEST(CliView, StartsVdbViewWithTheStagesOnItsStandardInput) {
    Phantom p;
    std::string err, out;
    ASSERT_EQ(runCtfix("extract" + p.args + " --no-preview --out " + p.dir.file("x"), nullptr, &err), 0) << err;
    // A vdb_view that keeps what it was given.
    const std::string bin = p.dir.file("bin");
    std::filesystem::create_directory(bin);
    {
        std::ofstream fake(bin + "/vdb_view");
        fake << "#!/bin/sh\ncat > " << p.dir.file("seen.vdb") << "\necho \"$#\" > " << p.dir.file("argc") << "\n";
    }
    std::filesystem::permissions(bin + "/vdb_view", std::filesystem::perms::owner_all);
    const std::string run = "PATH=" + bin + ":/usr/bin:/bin " + std::string(CTFIX_BINARY) + " view " + p.dir.file("x");
    EXPECT_EQ(std::system((run + " --masks boxes </dev/null").c_str()), 0);
    EXPECT_EQ(readBytes(p.dir.file("seen.vdb")), readBytes(p.dir.file("x/stages.vdb")));
    std::ifstream argc(p.dir.file("argc"));
    int args = -1;
    argc >> args;
    EXPECT_EQ(args, 0) << "vdb_view ignores a file argument when stdin is not a terminal";
    // By default the masks reach it as level sets (surfaces in vdb_view): each mask voxel inside
    // or on the zero set, the float grids unchanged, no temporary file left behind.
    const std::string tmp = p.dir.file("tmp");
    std::filesystem::create_directory(tmp);
    EXPECT_EQ(std::system(("TMPDIR=" + tmp + " " + run + " 2>" + p.dir.file("view.err") + " </dev/null").c_str()), 0);
    EXPECT_TRUE(std::filesystem::is_empty(tmp));
    EXPECT_NE(readBytes(p.dir.file("view.err")).find("as surfaces"), std::string::npos);
    {
        openvdb::io::File seen(p.dir.file("seen.vdb")), stored(p.dir.file("x/stages.vdb"));
        seen.open();
        stored.open();
        for (const char* name : {"chi", "region", "cap_start", "front_between_caps"}) {
            const auto ls = openvdb::gridPtrCast<openvdb::FloatGrid>(seen.readGrid(name));
            const auto mask = openvdb::gridPtrCast<openvdb::BoolGrid>(stored.readGrid(name));
            ASSERT_TRUE(ls && mask) << name;
            EXPECT_EQ(ls->getGridClass(), openvdb::GRID_LEVEL_SET) << name;
            const double dx = ls->voxelSize()[0];
            auto acc = ls->getConstAccessor();
            std::size_t outside = 0;
            for (auto it = mask->cbeginValueOn(); it; ++it) outside += acc.getValue(it.getCoord()) > 0.5 * dx;
            EXPECT_EQ(outside, 0u) << name;
        }
        const auto ct = openvdb::gridPtrCast<openvdb::FloatGrid>(seen.readGrid("ct"));
        const auto ctStored = openvdb::gridPtrCast<openvdb::FloatGrid>(stored.readGrid("ct"));
        ASSERT_TRUE(ct && ctStored);
        EXPECT_EQ(ct->activeVoxelCount(), ctStored->activeVoxelCount());
    }
    // --out writes the same grids for other OpenVDB tools: vdb_render ray-traces the region M.
    ASSERT_EQ(runCtfix("view " + p.dir.file("x") + " --out " + p.dir.file("v.vdb") + " -q", &out, &err), 0) << err;
    ASSERT_EQ(std::system(("vdb_render " + p.dir.file("v.vdb") + " " + p.dir.file("m.ppm") +
                           " -name region -res 160x120 -cpus 1 > /dev/null 2>&1").c_str()),
              0);
    {
        const std::string ppm = readBytes(p.dir.file("m.ppm"));
        ASSERT_EQ(ppm.rfind("P6", 0), 0u);
        // The header: P6, width, height, maxval, then one whitespace byte before the pixels.
        std::istringstream head(ppm);
        std::string magic;
        int w = 0, hgt = 0, maxval = 0;
        head >> magic >> w >> hgt >> maxval;
        const std::size_t start = std::size_t(head.tellg()) + 1;
        ASSERT_EQ(w * hgt * 3, int(ppm.size() - start));
        std::size_t lit = 0;
        for (std::size_t i = start; i + 2 < ppm.size(); i += 3)
            lit += ppm[i] != ppm[start] || ppm[i + 1] != ppm[start + 1] || ppm[i + 2] != ppm[start + 2];
        EXPECT_GT(lit, std::size_t(w * hgt / 100)) << "the rendered region covers more than 1 % of the picture";
    }
    {
        openvdb::io::File written(p.dir.file("v.vdb"));
        written.open();
        EXPECT_EQ(written.getMetadata()->metaValue<std::string>("ctfix_command"), "extract") << "the file's metadata kept";
        written.close();
    }
    EXPECT_EQ(runCtfix("view " + p.dir.file("x") + " --out " + p.dir.file("v.vdb") + " -q", &out, &err), 3)
        << "an existing --out is not replaced without --force";
    ASSERT_EQ(runCtfix("view --print " + p.dir.file("x"), &out, &err), 0) << err;
    EXPECT_EQ(out, "vdb_view < " + p.dir.file("x") + "/stages.vdb\n");
    ASSERT_EQ(runCtfix("extract" + p.args + " --no-stages --no-preview --out " + p.dir.file("y"), nullptr, &err), 0)
        << err;
    EXPECT_EQ(runCtfix("view " + p.dir.file("y"), nullptr, &err), 3);
    EXPECT_NE(err.find("no stages.vdb there"), std::string::npos) << err;
}

// The picks as the cut used them go back to 3D Slicer as a markups file, and into ctfix again:
// read back they are the report's snapped picks, and --picks with them gives the same R.
TEST(CliExtract, ThePicksFileHoldsTheSnappedPicksAndGivesTheSameRAgain) {
    Phantom p;
    std::string err;
    ASSERT_EQ(runCtfix("extract" + p.args + " --no-stages --no-preview --out " + p.dir.file("x"), nullptr, &err), 0)
        << err;
    const auto points = engine::readSlicerMarkups(p.dir.file("x/picks.mrk.json"), 2);
    ASSERT_EQ(points.size(), 2u);
    EXPECT_EQ(points[0].label, "start");
    EXPECT_EQ(points[1].label, "end");
    const auto picks = readJson(p.dir.file("x/report.json"))["cut"]["picks"];
    for (int a = 0; a < 3; ++a) {
        EXPECT_NEAR(points[0].lps[a], picks["start"]["snapped_lps_mm"][a].get<double>(), 1e-9);
        EXPECT_NEAR(points[1].lps[a], picks["end"]["snapped_lps_mm"][a].get<double>(), 1e-9);
    }
    const auto s = readJson(p.dir.file("p.nii.gz.json"))["suggested"];
    ASSERT_EQ(runCtfix("extract --ct " + p.dir.file("p.nii.gz") + " --threshold " +
                           std::to_string(s["threshold_hu"].get<double>()) + " --hole-diameter " +
                           std::to_string(s["hole_diameter_mm"].get<double>()) + " --picks " +
                           p.dir.file("x/picks.mrk.json") + " -q --no-stages --no-preview --out " + p.dir.file("y"),
                       nullptr, &err),
              0)
        << err;
    EXPECT_EQ(readBytes(p.dir.file("y/outer_surface.stl")), readBytes(p.dir.file("x/outer_surface.stl")));
}

// Batch runs that need R only: the same surface, and only the surface files and the report.
TEST(CliExtract, NoStagesAndNoPreviewWriteTheSameSurfaceAndNothingElse) {
    Phantom p;
    std::string err;
    ASSERT_EQ(runCtfix("extract" + p.args + " --out " + p.dir.file("all"), nullptr, &err), 0) << err;
    std::string out;
    ASSERT_EQ(runCtfix("extract" + p.args + " --no-stages --no-preview --out " + p.dir.file("r"), &out, &err), 0) << err;
    EXPECT_NE(out.find("outer_surface.ply, picks.mrk.json, plane_start.mrk.json, plane_end.mrk.json, report.json, report.html\n"),
              std::string::npos)
        << out;
    std::set<std::string> files;
    for (const auto& e : std::filesystem::directory_iterator(p.dir.file("r"))) files.insert(e.path().filename().string());
    EXPECT_EQ(files, (std::set<std::string>{"outer_surface.stl", "outer_surface.ply", "picks.mrk.json",
                                            "plane_start.mrk.json", "plane_end.mrk.json", "report.json", "report.html"}));
    EXPECT_EQ(readBytes(p.dir.file("r/outer_surface.stl")), readBytes(p.dir.file("all/outer_surface.stl")));
    EXPECT_EQ(readBytes(p.dir.file("r/outer_surface.ply")), readBytes(p.dir.file("all/outer_surface.ply")));
    const auto rep = readJson(p.dir.file("r/report.json"));
    EXPECT_EQ(rep["outputs"]["stages_vdb"], false);
    EXPECT_EQ(rep["outputs"]["preview"], false);
    EXPECT_EQ(rep["outer_surface"], readJson(p.dir.file("all/report.json"))["outer_surface"]);
    // Either alone leaves the other output in place.
    ASSERT_EQ(runCtfix("extract" + p.args + " --no-preview --out " + p.dir.file("s"), nullptr, &err), 0) << err;
    EXPECT_TRUE(exists(p.dir.file("s/stages.vdb")));
    EXPECT_FALSE(exists(p.dir.file("s/preview")));
    // Snapshots live only in stages.vdb: asking for both is a usage error, and nothing is written.
    EXPECT_EQ(runCtfix("extract" + p.args + " --no-stages --snapshot-every 5 --out " + p.dir.file("y"), nullptr, &err), 2);
    EXPECT_NE(err.find("--snapshot-every"), std::string::npos) << err;
    EXPECT_NE(err.find("--no-stages"), std::string::npos) << err;
    EXPECT_FALSE(exists(p.dir.file("y")));
}

/// The warnings of a report with this code.
std::vector<nlohmann::json> warningsOf(const nlohmann::json& report, const std::string& code) {
    std::vector<nlohmann::json> out;
    for (const auto& w : report["warnings"])
        if (w["code"] == code) out.push_back(w);
    return out;
}

TEST(CliExtract, ALeakIsReportedWithItsOpeningAndWhetherTheBoneAllowsBridgingIt) {
    // defect-bone: an 8 mm defect in a bone about 18 mm wide; δ = 2.5 mm.
    TempDir dir;
    ASSERT_EQ(runCtfix("phantom --preset defect-bone --size 80,80,96 --spacing 0.7 --out " + dir.file("d.nii.gz") + " -q"), 0);
    std::string err;
    ASSERT_EQ(runCtfix("extract" + suggestedPipelineArgs(dir.file("d.nii.gz")) + " --no-preview --out " + dir.file("x"),
                       nullptr, &err),
              0)
        << err;
    const auto rep = readJson(dir.file("x/report.json"));
    const auto leaks = warningsOf(rep, "front_leak");
    ASSERT_GE(leaks.size(), 1u) << rep["warnings"].dump(1);
    const auto& w = leaks[0];
    ASSERT_TRUE(w["opening_found"].get<bool>());
    EXPECT_GT(w["opening_diameter_mm"].get<double>(), 6.0);
    EXPECT_LT(w["opening_diameter_mm"].get<double>(), 10.0);
    EXPECT_GT(w["bridging_hole_diameter_mm"].get<double>(), 8.0);
    EXPECT_FALSE(w["bridgeable"].get<bool>()) << "a δ over 8 mm would cut a bone 18 mm wide";
    const std::string msg = w["message"];
    EXPECT_NE(msg.find("too large for a bone about"), std::string::npos) << msg;
    EXPECT_NE(err.find("ctfix: warning: the front reached an inner surface"), std::string::npos) << err;
    EXPECT_GT(rep["level_set"]["bone_width_mm"].get<double>(), 14.0);
}

TEST(CliExtract, TooLargeAHoleDiameterForAThinBoneIsReportedAndTheAdviceWorks) {
    // The long-bone preset in a small volume: a bone about 6 mm wide, cortex 1.5 mm, δ = 5 mm.
    TempDir dir;
    ASSERT_EQ(runCtfix("phantom --size 40,40,60 --spacing 0.5 --cortex 1.5 --foramina 1.0,1.0,1.0 --out " +
                       dir.file("t.nii.gz") + " -q"),
              0);
    const auto truth = readJson(dir.file("t.nii.gz.json"));
    const auto s = truth["suggested"];
    const std::string base = " --ct " + dir.file("t.nii.gz") + " --threshold " +
                             std::to_string(s["threshold_hu"].get<double>()) + " --start=" +
                             commaTriple(s["start_lps_mm"]) + " --end=" + commaTriple(s["end_lps_mm"]) +
                             " --no-preview --no-stages";
    std::string err;
    ASSERT_EQ(runCtfix("extract" + base + " --hole-diameter 5 --out " + dir.file("big"), nullptr, &err), 0) << err;
    const auto rep = readJson(dir.file("big/report.json"));
    const auto eroded = warningsOf(rep, "bone_eroded");
    ASSERT_EQ(eroded.size(), 1u) << rep["warnings"].dump(1);
    ASSERT_TRUE(eroded[0].contains("advised_hole_diameter_mm")) << eroded[0].dump(1);
    const double advised = eroded[0]["advised_hole_diameter_mm"];
    EXPECT_LT(advised, 5.0);
    EXPECT_NE(eroded[0]["message"].get<std::string>().find("lower it to"), std::string::npos);
    // Followed: no erosion, no leak, and R is one tube with two boundary loops.
    ASSERT_EQ(runCtfix("extract" + base + " --hole-diameter " + std::to_string(advised) + " --out " + dir.file("ok"),
                       nullptr, &err),
              0)
        << err;
    const auto good = readJson(dir.file("ok/report.json"));
    EXPECT_TRUE(warningsOf(good, "bone_eroded").empty()) << good["warnings"].dump(1);
    EXPECT_TRUE(warningsOf(good, "front_leak").empty()) << good["warnings"].dump(1);
    EXPECT_LE(good["level_set"]["eroded_region_fraction"].get<double>(), 0.05);
    EXPECT_EQ(good["outer_surface"]["components"], 1);
    EXPECT_EQ(good["outer_surface"]["boundary_loops"], 2);
}

/// `ctfix extract` with the `--voxel-size` a thin_wall warning advised (in `args`) into `out`:
/// no thin_wall and no front_leak is reported, and R is one tube with two boundary loops.
nlohmann::json extractFollowingThinWallAdvice(const std::string& args, const std::string& out) {
    std::string err;
    EXPECT_EQ(runCtfix(args + " --out " + out, nullptr, &err), 0) << err;
    const auto rep = readJson(out + "/report.json");
    EXPECT_TRUE(warningsOf(rep, "thin_wall").empty()) << rep["warnings"].dump(1);
    EXPECT_TRUE(warningsOf(rep, "front_leak").empty()) << rep["warnings"].dump(1);
    EXPECT_EQ(rep["outer_surface"]["components"], 1);
    EXPECT_EQ(rep["outer_surface"]["boundary_loops"], 2);
    return rep;
}

TEST(CliExtract, AThinWallIsReportedWithAVoxelSizeThatHolds) {
    // The long-bone preset with a 1.5 mm cortex at 0.95 mm voxels, box-averaged: 1.6 voxels.
    TempDir dir;
    ASSERT_EQ(runCtfix("phantom --size 80,80,100 --spacing 0.95 --cortex 1.5 --sampling box --out " +
                       dir.file("t.nii.gz") + " -q"),
              0);
    const std::string base = "extract" + suggestedPipelineArgs(dir.file("t.nii.gz")) + " --no-preview --no-stages";
    std::string err;
    ASSERT_EQ(runCtfix(base + " --out " + dir.file("thin"), nullptr, &err), 0) << err;
    const auto rep = readJson(dir.file("thin/report.json"));
    const auto thin = warningsOf(rep, "thin_wall");
    ASSERT_EQ(thin.size(), 1u) << rep["warnings"].dump(1);
    EXPECT_NEAR(thin[0]["wall_thickness_mm"].get<double>(), 1.5, 0.25);
    EXPECT_LT(thin[0]["wall_thickness_voxels"].get<double>(), 1.9);
    EXPECT_EQ(thin[0]["wall_thickness_mm"], rep["hole_filling"]["wall_under_r"]["median_mm"]);
    const double advised = thin[0]["advised_voxel_size_mm"];
    EXPECT_LE(advised, 0.475);
    std::ostringstream flag;
    flag << "--voxel-size " << advised;
    EXPECT_NE(thin[0]["message"].get<std::string>().find(flag.str()), std::string::npos) << thin[0]["message"];
    EXPECT_NE(err.find("ctfix: warning: the bone under R is about"), std::string::npos) << err;
    // Followed: the wall is at least 2 voxels, and nothing is said of it.
    const auto fine = extractFollowingThinWallAdvice(base + " " + flag.str(), dir.file("fine"));
    EXPECT_GE(fine["hole_filling"]["wall_under_r"]["median_voxels"].get<double>(), 2.0);
}

TEST(CliExtract, AThinStretchIsReportedWhereItIsWithAVoxelSizeThatHolds) {
    // The long-bone preset (3.52 mm cortex) at 0.95 mm voxels with its canal shifted 2.3 mm
    // towards the middle foramen: 1.2 mm of wall on that side, 4 voxels over most of R.
    TempDir dir;
    const std::string ct = dir.file("t.nii.gz");
    ASSERT_EQ(runCtfix("phantom --size 80,80,100 --spacing 0.95 --canal-offset 2.3 --canal-offset-angle 220 --out " +
                       ct + " -q"),
              0);
    const auto truth = readJson(ct + ".json");
    EXPECT_EQ(truth["bones"][0]["canal_offset_mm"], 2.3);
    const std::string base = "extract" + suggestedPipelineArgs(ct) + " --no-preview --no-stages";
    std::string err;
    ASSERT_EQ(runCtfix(base + " --out " + dir.file("thin"), nullptr, &err), 0) << err;
    const auto rep = readJson(dir.file("thin/report.json"));
    const auto thin = warningsOf(rep, "thin_wall");
    ASSERT_EQ(thin.size(), 1u) << rep["warnings"].dump(1);
    EXPECT_GE(thin[0]["wall_thickness_voxels"].get<double>(), 1.9) << "the median alone would not have said it";
    EXPECT_NEAR(thin[0]["thinnest_stretch_mm"].get<double>(), 3.52 - 2.3, 0.25);
    EXPECT_EQ(thin[0]["thinnest_stretch_mm"], rep["hole_filling"]["wall_under_r"]["thinnest_stretch"]["median_mm"]);
    // Where: on the side the canal was shifted towards (the middle foramen's side).
    const auto& f = truth["bones"][0]["holes"][1];
    ASSERT_EQ(f["angle_deg"], 220.0);
    const auto at = thin[0]["thinnest_stretch_lps_mm"], hole = f["centre_on_outer_wall_lps_mm"];
    const auto axis = truth["bones"][0]["axis_direction_lps"];
    engine::Vec3d d, u;
    for (int k = 0; k < 3; ++k) {
        d[k] = at[k].get<double>() - hole[k].get<double>();
        u[k] = axis[k].get<double>();
    }
    EXPECT_LT((d - u * d.dot(u)).length(), 6.0) << "the stretch is not on the foramen's side of the bone";
    const double advised = thin[0]["advised_voxel_size_mm"];
    std::ostringstream flag;
    flag << "--voxel-size " << advised;
    EXPECT_NE(thin[0]["message"].get<std::string>().find("over a stretch near"), std::string::npos) << thin[0]["message"];
    // What following it costs: (0.95 / advised)³ as many voxels.
    const std::string times = "about " + std::to_string(std::lround(std::pow(0.95 / advised, 3.0))) + "× the voxels";
    EXPECT_NE(thin[0]["message"].get<std::string>().find(times), std::string::npos) << thin[0]["message"];
    EXPECT_NE(thin[0]["message"].get<std::string>().find(flag.str()), std::string::npos) << thin[0]["message"];
    // Followed: nothing is said of the wall, and R is one tube.
    const auto fine = extractFollowingThinWallAdvice(base + " " + flag.str(), dir.file("fine"));
    EXPECT_TRUE(fine["warnings"].empty()) << fine["warnings"].dump(1);
}

TEST(CliExtract, AWallThinnerThanAVoxelIsReportedWithoutAVoxelSize) {
    // 0.7 mm of wall at 0.95 mm voxels: no resampling restores it, so none is advised.
    TempDir dir;
    const std::string ct = dir.file("u.nii.gz");
    ASSERT_EQ(runCtfix("phantom --size 80,80,100 --spacing 0.95 --canal-offset 2.8 --canal-offset-angle 220 --out " +
                       ct + " -q"),
              0);
    std::string err;
    ASSERT_EQ(runCtfix("extract" + suggestedPipelineArgs(ct) + " --no-preview --no-stages -q --out " + dir.file("u"),
                       nullptr, &err),
              0)
        << err;
    const auto rep = readJson(dir.file("u/report.json"));
    const auto thin = warningsOf(rep, "thin_wall");
    ASSERT_EQ(thin.size(), 1u);
    // Where the threshold breaks such a wall, the broken-off stretch is the same bone's, not a
    // bone touching it: nothing is cut off, and nothing says two bones.
    EXPECT_TRUE(warningsOf(rep, "bones_separated").empty()) << rep["warnings"].dump(1);
    EXPECT_TRUE(warningsOf(rep, "multiple_bones").empty()) << rep["warnings"].dump(1);
    EXPECT_LT(thin[0]["thinnest_stretch_voxels"].get<double>(), 1.0);
    EXPECT_FALSE(thin[0].contains("advised_voxel_size_mm"));
    const std::string msg = thin[0]["message"];
    EXPECT_EQ(msg.find("--voxel-size"), std::string::npos) << msg;
    EXPECT_NE(msg.find("not resolved by the scan"), std::string::npos) << msg;
}

TEST(CliPhantom, ACanalOffsetOutsideTheCortexIsRefusedNamingTheOption) {
    TempDir dir;
    std::string err;
    EXPECT_EQ(runCtfix("phantom --size 40,40,50 --canal-offset 4 --out " + dir.file("x.nii") + " -q", nullptr, &err), 2);
    EXPECT_NE(err.find("--canal-offset must be between 0 and the cortex"), std::string::npos) << err;
    EXPECT_FALSE(testing_support::exists(dir.file("x.nii")));
    EXPECT_EQ(runCtfix("phantom --preset bar --canal-offset 1 --out " + dir.file("y.nii") + " -q", nullptr, &err), 2);
    EXPECT_NE(err.find("--canal-offset apply to the long-bone presets"), std::string::npos) << err;
}

// `ctfix` is a launcher: it starts ctfix-core with glibc's malloc tunables (huge pages), unless
// the user has malloc settings of their own. The report says which; the outputs are the same.
TEST(CliLauncher, StartsTheCoreWithItsTunablesUnlessTheUserHasOwnSettings) {
    // This test sets the variables itself: the caller's are put back at the end.
    struct SavedEnvironment {
        std::vector<std::pair<std::string, std::string>> saved;
        SavedEnvironment() {
            const auto save = [&](const char* v) {
                if (const char* x = std::getenv(v)) {
                    saved.emplace_back(v, x);
                    ::unsetenv(v);
                }
            };
            for (const char* v : engine::allocator::kUserSettings) save(v);
            save(engine::allocator::kLauncherMark);
        }
        ~SavedEnvironment() {
            ::unsetenv("GLIBC_TUNABLES");
            for (const auto& [k, v] : saved) ::setenv(k.c_str(), v.c_str(), 1);
        }
    } environment;
    Phantom p;
    const std::string args = "extract" + p.args + " --no-stages --no-preview --threads 2 --out ";
    std::string err;
    ASSERT_EQ(runCtfix(args + p.dir.file("l"), nullptr, &err), 0) << err;
    const auto launched = readJson(p.dir.file("l/report.json"))["runtime"];
    // In sanitizer builds the sanitizer's allocator replaces glibc's: the same label every time.
    const std::string sanitizer = "the sanitizer's allocator (malloc settings do not apply)";
    const bool sanitized = launched["allocator"] == sanitizer;
    EXPECT_EQ(launched["allocator"], sanitized ? sanitizer : "glibc tunables from the ctfix launcher (huge pages)");
    char expected[engine::allocator::kTunablesSize];
    engine::allocator::tunables(expected);
    EXPECT_EQ(launched["glibc_tunables"], expected);
    EXPECT_NE(std::string(expected).find("glibc.malloc.hugetlb=1"), std::string::npos) << expected;
    EXPECT_EQ(launched["threads"], 2);
    const std::string mine = "glibc.malloc.mmap_threshold=4194304";
    ASSERT_EQ(::setenv("GLIBC_TUNABLES", mine.c_str(), 1), 0);
    const int userRc = runCtfix(args + p.dir.file("u"), nullptr, &err);
    ::unsetenv("GLIBC_TUNABLES");
    ASSERT_EQ(userRc, 0) << err;
    const auto user = readJson(p.dir.file("u/report.json"))["runtime"];
    EXPECT_EQ(user["allocator"], sanitized ? sanitizer : "the user's GLIBC_TUNABLES / MALLOC_* settings");
    EXPECT_EQ(user["glibc_tunables"], mine);
    // ctfix-core started directly sets the same thresholds itself (without huge pages).
    const std::string core = std::filesystem::path(CTFIX_BINARY).parent_path() / "ctfix-core";
    ASSERT_EQ(std::system((core + " " + args + p.dir.file("c") + " 2>" + p.dir.file("c.err")).c_str()), 0);
    const auto direct = readJson(p.dir.file("c/report.json"))["runtime"];
    EXPECT_EQ(direct["allocator"], sanitized ? sanitizer : "glibc mallopt (no huge pages: started without the ctfix launcher)");
    EXPECT_EQ(direct["glibc_tunables"], "");
    for (const char* d : {"u", "c"})
        EXPECT_EQ(readBytes(p.dir.file(std::string(d) + "/outer_surface.stl")), readBytes(p.dir.file("l/outer_surface.stl"))) << d;
    // Without ctfix-core next to it, the launcher says what it cannot start, and exits 127.
    const std::string alone = p.dir.file("alone");
    std::filesystem::create_directory(alone);
    std::filesystem::copy_file(CTFIX_BINARY, alone + "/ctfix");
    const int rc = std::system((alone + "/ctfix --version >" + p.dir.file("a.out") + " 2>" + p.dir.file("a.err")).c_str());
    ASSERT_TRUE(WIFEXITED(rc));
    EXPECT_EQ(WEXITSTATUS(rc), 127);
    const std::string message = readBytes(p.dir.file("a.err"));
    EXPECT_NE(message.find(std::filesystem::canonical(alone).string() + "/ctfix-core"), std::string::npos) << message;
    EXPECT_NE(message.find("same folder"), std::string::npos) << message;
}

}  // namespace

namespace {

// The full-body preset (issue 7), sampled coarsely: a skeleton of separate bones in a body.
TEST(FullBodyPhantom, SlicesEqualTheVoxelSamplerAndHoldASkeletonOfSeparateBones) {
    const std::int64_t dims[3] = {64, 64, 250};
    engine::PhantomParams params = engine::phantomPreset("full-body", dims, engine::Vec3d(6.4, 6.4, 8.0));
    params.noiseHu = 0.0;
    engine::Phantom phantom(params);
    // readSlice skips the bones whose box misses the slice: it must give exactly the values of
    // the per-voxel sampler, which tests every bone.
    std::vector<float> slice(std::size_t(dims[0] * dims[1]));
    std::size_t differences = 0, bone = 0;
    const float threshold = 0.5f * (params.boneHu + params.softTissueHu);
    for (std::int64_t k = 0; k < dims[2]; k += 3) {
        phantom.readSlice(k, slice.data());
        for (std::int64_t j = 0; j < dims[1]; ++j)
            for (std::int64_t i = 0; i < dims[0]; ++i) {
                const float v = slice[std::size_t(j * dims[0] + i)];
                if (v != phantom.sampleHu(i, j, k)) ++differences;
                if (v >= threshold) ++bone;
            }
    }
    EXPECT_EQ(differences, 0u);
    EXPECT_GT(bone, 1000u);
    // Every kind of structure is where the preset puts it: bone at the centre of each femur,
    // tibia, humerus and vertebral body, inside the skull's shell; soft tissue in the canals;
    // air outside the body.
    const auto& bones = params.longBones;
    ASSERT_GE(bones.size(), 6u + 10u + 24u + 2u);
    for (std::size_t b = 0; b < 6; ++b) {
        const engine::Vec3d c = bones[b].centreMm;
        EXPECT_LT(phantom.canalDistance(c, b), 0.0) << "long bone " << b;
        EXPECT_LT(phantom.expectedHu(c), threshold) << "canal of long bone " << b;
    }
    EXPECT_GE(phantom.expectedHu(bones[6].centreMm), threshold) << "a vertebral body";
    const auto& skull = params.spheres.at(0);
    EXPECT_GE(phantom.expectedHu(skull.centreMm + engine::Vec3d(0, 0, skull.radiusMm - 0.5 * skull.shellMm)), threshold);
    EXPECT_LT(phantom.expectedHu(skull.centreMm), threshold) << "the skull is a shell";
    EXPECT_LT(phantom.expectedHu(engine::Vec3d(0.49 * 63 * 6.4, 0.49 * 63 * 6.4, 0.0)), -500.0f) << "air outside the body";
    // The picks lie on the outer wall of the left femur, between the hip and the knee.
    EXPECT_NEAR(phantom.outerWallDistance(params.pickStartMm, 0), 0.0, 1e-6);
    EXPECT_NEAR(phantom.outerWallDistance(params.pickEndMm, 0), 0.0, 1e-6);
    EXPECT_GT(params.pickStartMm[0], 0.0) << "left (+L) femur";
}

// A femoral shaft of the full-body phantom between two picks: `ctfix extract` finds its outer
// surface as one tube with two cut ends, the neighbouring bones left alone.
TEST(FullBodyPhantom, ExtractFindsTheFemoralShaftAsOneTube) {
    TempDir dir;
    ASSERT_EQ(runCtfix("phantom --preset full-body --size 200,200,800 --spacing 2.05,2.05,2.5 --out " +
                       dir.file("body.nii.gz") + " -q"), 0);
    std::string err;
    ASSERT_EQ(runCtfix("extract" + suggestedPipelineArgs(dir.file("body.nii.gz")) + " -q --out " + dir.file("x"), nullptr,
                       &err), 0) << err;
    const auto rep = readJson(dir.file("x/report.json"));
    const auto& q = rep["outer_surface"];
    EXPECT_EQ(q["components"], 1);
    EXPECT_EQ(q["boundary_loops"], 2);
    EXPECT_EQ(q["non_manifold_edges"], 0);
    EXPECT_TRUE(rep["warnings"].empty()) << rep["warnings"].dump();
}

}  // namespace
