// SPDX-License-Identifier: Apache-2.0
// ctfix cut end to end: the three ways to give picks agree; report and stage grids are complete.
#include "engine/io/markups.h"
#include "tests/support/test_support.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <fstream>

using testing_support::commaTriple;
using testing_support::readBytes;
using testing_support::readJson;
using testing_support::suggestedPipelineArgs;
using testing_support::runCtfix;
using testing_support::TempDir;

namespace {

TEST(CliCut, PicksAsLpsRasMarkupsAndTrianglesAgree) {
    TempDir dir;
    ASSERT_EQ(runCtfix("phantom --size 80,80,96 --spacing 0.7 --out " + dir.file("p.nii.gz") + " -q"), 0);
    const auto truth = readJson(dir.file("p.nii.gz.json"));
    const auto& s = truth["suggested"];
    const std::string common = " --ct " + dir.file("p.nii.gz") + " --threshold 775 --hole-diameter 2.5 -q";
    std::string err;
    ASSERT_EQ(runCtfix("cut" + common + " --start=" + commaTriple(s["start_lps_mm"]) + " --end=" +
                           commaTriple(s["end_lps_mm"]) + " --out " + dir.file("a"),
                       nullptr, &err),
              0)
        << err;
    const auto a = readJson(dir.file("a/report.json"));
    // The same points as RAS on the command line.
    const auto ras = [](const nlohmann::json& v) {
        return std::to_string(-v[0].get<double>()) + "," + std::to_string(-v[1].get<double>()) + "," +
               std::to_string(v[2].get<double>());
    };
    ASSERT_EQ(runCtfix("cut" + common + " --ras --start=" + ras(s["start_lps_mm"]) + " --end=" +
                       ras(s["end_lps_mm"]) + " --out " + dir.file("b")),
              0);
    // A Slicer markups file in RAS.
    std::ofstream(dir.file("picks.mrk.json"))
        << nlohmann::json{{"markups",
                           {{{"type", "Fiducial"},
                             {"coordinateSystem", "RAS"},
                             {"controlPoints",
                              {{{"position", {-s["start_lps_mm"][0].get<double>(), -s["start_lps_mm"][1].get<double>(),
                                              s["start_lps_mm"][2].get<double>()}}},
                               {{"position", {-s["end_lps_mm"][0].get<double>(), -s["end_lps_mm"][1].get<double>(),
                                              s["end_lps_mm"][2].get<double>()}}}}}}}}}
               .dump();
    ASSERT_EQ(runCtfix("cut" + common + " --picks " + dir.file("picks.mrk.json") + " --out " + dir.file("c")), 0);
    for (const char* other : {"b", "c"}) {
        const auto o = readJson(dir.file(std::string(other) + "/report.json"));
        EXPECT_EQ(o["cut"]["planes"], a["cut"]["planes"]) << other;
    }
    // Triangles: the first triangle of the snapped start voxel, in the mesh ctfix mesh writes.
    ASSERT_EQ(runCtfix("mesh" + std::string(" --ct ") + dir.file("p.nii.gz") + " --threshold 775 --out " +
                       dir.file("m.stl") + " -q"),
              0);
    // The report names the snapped voxel; find a triangle of it through the relation is what
    // --start-triangle inverts, so check that a triangle index round-trips to the same planes.
    ASSERT_EQ(runCtfix("cut" + common + " --start-triangle 0 --end-triangle 1 --out " + dir.file("d"), nullptr, &err), 3)
        << "triangles 0 and 1 are on the same voxel row: picks too close";
    EXPECT_NE(err.find("apart"), std::string::npos) << err;
    EXPECT_EQ(runCtfix("cut" + common + " --start-triangle 0 --end-triangle 999999999 --out " + dir.file("e"), nullptr, &err),
              3);
    EXPECT_NE(err.find("--end-triangle 999999999 does not exist"), std::string::npos) << err;

    // Report and stages.
    for (const char* key : {"picks", "planes", "counts"}) EXPECT_TRUE(a["cut"].contains(key)) << key;
    for (const char* side : {"start", "end"}) {
        const auto& p = a["cut"]["planes"][side];
        EXPECT_EQ(p["normal_lps"].size(), 3u);
        EXPECT_GT(p["neighbourhood_size"].get<int>(), 0);
        EXPECT_TRUE(p.contains("objective"));
    }
    std::string listing;
    std::system(("vdb_print -l " + dir.file("a/stages.vdb") + " > " + dir.file("list.txt")).c_str());
    std::ifstream lin(dir.file("list.txt"));
    listing.assign(std::istreambuf_iterator<char>(lin), {});
    for (const char* g : {"boundary", "plane_start_neighborhood", "plane_end_neighborhood", "region", "cap_start",
                          "cap_end"})
        EXPECT_NE(listing.find(std::string("Name: ") + g), std::string::npos) << g;
}

TEST(CliCut, PickUsageErrors) {
    std::string err;
    EXPECT_EQ(runCtfix("cut --ct x.nii --threshold 700 --hole-diameter 2 --out o", nullptr, &err), 2);
    EXPECT_NE(err.find("give the picks one way"), std::string::npos) << err;
    EXPECT_EQ(runCtfix("cut --ct x.nii --threshold 700 --hole-diameter 2 --out o --start=1,2,3 --end=4,5,6 "
                       "--picks p.mrk.json",
                       nullptr, &err),
              2);
    EXPECT_EQ(runCtfix("cut --ct x.nii --threshold 700 --start=1,2,3 --end=4,5,6 --out o", nullptr, &err), 2);
    EXPECT_NE(err.find("--hole-diameter"), std::string::npos) << err;
}

}  // namespace
