// SPDX-License-Identifier: Apache-2.0
// ctfix extract end to end: outputs, report, stage grids; bad parameters write nothing.
#include "tests/support/test_support.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdint>
#include <cstdlib>
#include <fstream>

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
    // Every stage grid the issue names, readable by OpenVDB's own tool.
    ASSERT_EQ(std::system(("vdb_print -l " + p.dir.file("x/stages.vdb") + " > " + p.dir.file("list.txt")).c_str()), 0);
    std::ifstream lin(p.dir.file("list.txt"));
    const std::string listing{std::istreambuf_iterator<char>(lin), {}};
    for (const char* g : {"ct", "chi", "boundary", "region", "cap_start", "cap_end", "phi_initial", "phi", "front",
                          "tau", "front_between_caps", "hole_patch", "ct_filled"})
        EXPECT_NE(listing.find(std::string("Name: ") + g + "\n"), std::string::npos) << g;
    // Existing outputs are never overwritten without --force.
    EXPECT_EQ(runCtfix("extract" + p.args + " --out " + p.dir.file("x"), nullptr, &err), 3);
    EXPECT_NE(err.find("exists"), std::string::npos) << err;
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

}  // namespace
