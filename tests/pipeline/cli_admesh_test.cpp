// SPDX-License-Identifier: Apache-2.0
// Every STL `ctfix` writes, read back by admesh as a slicer reads it (vertices joined by
// position): on a phantom stored as whole HU, where many voxels hold exactly the threshold.
#include "tests/support/test_support.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <string>

using testing_support::readBytes;
using testing_support::readJson;
using testing_support::runCtfix;
using testing_support::suggestedPipelineArgs;
using testing_support::TempDir;

namespace {

/// admesh's statistics of an STL. `closed`: the full check (fixes included, as a slicer would
/// apply them); else only the exact edge match and the normals (an open surface such as R has
/// holes by design, which admesh would otherwise fill).
struct AdmeshStats {
    double degenerate = -1, edgesFixed = -1, removed = -1, added = -1, reversed = -1, backwards = -1, parts = -1;
};
AdmeshStats admesh(const TempDir& dir, const std::string& stl, bool closed) {
    const std::string log = dir.file("admesh.txt");
    const std::string cmd = std::string("admesh ") + (closed ? "" : "-e -d -v ") + stl + " > " + log + " 2>&1";
    EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
    const std::string out = readBytes(log);
    const auto stat = [&](const std::string& label) { return testing_support::reportNumber(out, label); };
    AdmeshStats s;
    s.degenerate = stat("Degenerate facets");
    s.edgesFixed = stat("Edges fixed");
    s.removed = stat("Facets removed");
    s.added = stat("Facets added");
    s.reversed = stat("Facets reversed");
    s.backwards = stat("Backwards edges");
    s.parts = stat("Number of parts");
    return s;
}

void expectClean(const AdmeshStats& s, const std::string& what) {
    EXPECT_EQ(s.degenerate, 0) << what;
    EXPECT_EQ(s.edgesFixed, 0) << what;
    EXPECT_EQ(s.removed, 0) << what;
    EXPECT_EQ(s.reversed, 0) << what;
    EXPECT_EQ(s.backwards, 0) << what;
}

TEST(CliAdmesh, EverySTLCtfixWritesIsCleanAsAReaderJoinsIt) {
    TempDir dir;
    ASSERT_EQ(runCtfix("phantom --size 64,64,76 --spacing 0.7 --integer-hu --out " + dir.file("p.nii.gz") + " -q"), 0);
    const std::string args = suggestedPipelineArgs(dir.file("p.nii.gz")) + " -q";
    std::string err;
    // T: the whole iso-surface (closed).
    const auto truth = readJson(dir.file("p.nii.gz.json"));
    const std::string threshold = std::to_string(truth["suggested"]["threshold_hu"].get<double>());
    ASSERT_EQ(runCtfix("mesh --ct " + dir.file("p.nii.gz") + " --threshold " + threshold + " --out " + dir.file("t.stl") +
                           " --report " + dir.file("t.json") + " -q",
                       nullptr, &err),
              0)
        << err;
    const AdmeshStats t = admesh(dir, dir.file("t.stl"), true);
    expectClean(t, "mesh");
    EXPECT_EQ(t.added, 0) << "mesh: closed surfaces need no filling";
    const auto tRep = readJson(dir.file("t.json"));
    EXPECT_EQ(tRep["coincident_vertices"], 0);
    EXPECT_EQ(tRep["degenerate_triangles"], 0);
    EXPECT_EQ(tRep["non_manifold_edges"], 0);
    // R (open: two boundary loops), the plate and the fixture (closed).
    ASSERT_EQ(runCtfix("plate --length 22 --width 8 --thickness 2.5 --holes 2 --hole-diameter 2.5 --out " +
                       dir.file("plate.stl") + " -q"),
              0);
    ASSERT_EQ(runCtfix("run" + args + " --plate " + dir.file("plate.stl") + " --no-preview --out " + dir.file("run"), nullptr,
                       &err),
              0)
        << err;
    expectClean(admesh(dir, dir.file("run/outer_surface.stl"), false), "R");
    const auto rep = readJson(dir.file("run/report.json"));
    EXPECT_EQ(rep["outer_surface"]["coincident_vertices"], 0) << rep["outer_surface"].dump(1);
    EXPECT_EQ(rep["outer_surface"]["degenerate_triangles"], 0);
    for (const char* f : {"plate.stl", "run/fixture.stl"}) {
        const AdmeshStats s = admesh(dir, dir.file(f), true);
        expectClean(s, f);
        EXPECT_EQ(s.added, 0) << f;
        EXPECT_EQ(s.parts, 1) << f;
    }
    // The files say what their coordinates are: patient space (SPACE=LPS, read by 3D Slicer), or
    // the plate model's own frame, which must not claim LPS.
    for (const char* f : {"t.stl", "run/outer_surface.stl", "run/fixture.stl", "run/plate_posed.stl"})
        EXPECT_NE(readBytes(dir.file(f)).substr(0, 80).find("SPACE=LPS"), std::string::npos) << f;
    EXPECT_EQ(readBytes(dir.file("plate.stl")).substr(0, 80).find("LPS"), std::string::npos);
    EXPECT_NE(readBytes(dir.file("plate.stl")).substr(0, 80).find("not patient space"), std::string::npos);
    const std::string ply = readBytes(dir.file("run/outer_surface.ply"));
    const std::string plyHeader = ply.substr(0, ply.find("end_header"));
    EXPECT_NE(plyHeader.find("comment SPACE=LPS\n"), std::string::npos) << plyHeader;
    EXPECT_NE(plyHeader.find("property float nx"), std::string::npos) << plyHeader;
}

}  // namespace
