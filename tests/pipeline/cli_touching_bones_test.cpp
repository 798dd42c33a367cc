// SPDX-License-Identifier: Apache-2.0
// A neighbouring bone that touches the picked one between the planes, and a site that is not a
// shaft, as `ctfix phantom` makes them: extract cuts the touching bone off (or, with
// --separate-bones off, says so: multiple_bones), says not_a_tube where it is true and only
// there, `run`/`fixture` refuse to build on such an R unless told to, and the remedy the warning
// gives (picks away from the contact) gives a clean R.
#include "engine/io/mesh_io.h"
#include "engine/phantom/phantom.h"
#include "tests/support/test_support.h"

#include <gtest/gtest.h>

#include <sstream>

using testing_support::readJson;
using testing_support::runCtfix;
using testing_support::suggestedPipelineArgs;
using testing_support::TempDir;

namespace {

std::string gridOptions(double voxel) {
    return voxel == 0.5 ? " --size 128,128,160 --spacing 0.5" : " --size 64,64,80 --spacing 1";
}

bool hasWarning(const nlohmann::json& report, const std::string& code) {
    for (const auto& w : report["warnings"])
        if (w["code"] == code) return true;
    return false;
}

std::string lpsArg(const engine::Vec3d& p) {
    std::ostringstream s;
    s.precision(10);
    s << p[0] << "," << p[1] << "," << p[2];
    return s.str();
}

class TouchingBones : public ::testing::TestWithParam<std::tuple<double, double>> {};

// By default the touching bone is cut off before M: R covers the picked bone (its vertices near
// its true wall, few near the other bone's), one piece, its two loops on the planes, and the
// fixture is built. With --separate-bones off, the paper's M: multiple_bones, and no fixture on it
// unless accepted.
TEST_P(TouchingBones, AreSeparatedOrReportedAndNotBuiltOnUnlessAccepted) {
    const double contact = std::get<0>(GetParam()), voxel = std::get<1>(GetParam());
    TempDir dir;
    const std::string ct = dir.file("p.nii.gz");
    ASSERT_EQ(runCtfix("phantom --preset touching-bones --contact-length " + std::to_string(contact) +
                       gridOptions(voxel) + " --out " + ct + " -q"),
              0);
    const auto truth = readJson(ct + ".json");
    EXPECT_NEAR(truth["contact"]["length_mm"].get<double>(), contact, 1e-9);
    std::string err;
    const std::string sep = dir.file("sep");
    ASSERT_EQ(runCtfix("run" + suggestedPipelineArgs(ct) + " -q --no-preview --no-stages --out " + sep, nullptr, &err), 0)
        << err;
    {
        const auto rep = readJson(sep + "/report.json");
        EXPECT_TRUE(hasWarning(rep, "bones_separated"));
        EXPECT_FALSE(hasWarning(rep, "multiple_bones"));
        EXPECT_TRUE(rep["bone_sections"]["separation"]["performed"].get<bool>());
        EXPECT_GE(rep["bone_sections"]["separation"]["sections_before"]["with_several_bones"].get<int>(), 2);
        EXPECT_EQ(rep["outer_surface"]["components"], 1);
        EXPECT_LE(rep["outer_surface"]["boundary_loops"].get<int>(), voxel == 0.5 ? 2 : 3);
        const std::int64_t dims[3] = {std::int64_t(64 / voxel), std::int64_t(64 / voxel), std::int64_t(80 / voxel)};
        engine::PhantomParams pp = engine::phantomPreset("touching-bones", dims, engine::Vec3d(voxel));
        engine::BoneShape shape;
        shape.contactLengthMm = contact;
        engine::reshapePickedBone(pp, shape);
        const engine::Phantom phantom(pp);
        const engine::Mesh r = engine::readMesh(sep + "/outer_surface.ply");
        double farthest = 0.0;
        std::size_t onOther = 0;
        for (const auto& p : r.points) {
            const double own = phantom.outerWallDistance(engine::Vec3d(p), 0);
            farthest = std::max(farthest, std::abs(own));
            // On the other bone and clearly off the picked one (beyond the cut face, a voxel deep).
            if (std::abs(own) > 1.0 + voxel && phantom.outerWallDistance(engine::Vec3d(p), 1) < 1.0) ++onOther;
        }
        EXPECT_LE(farthest, 2.0 + voxel) << "R leaves the picked bone's wall";
        EXPECT_LE(double(onOther), 0.01 * double(r.points.size())) << onOther << " vertices: R covers the other bone";
    }
    const std::string run = dir.file("run");
    EXPECT_EQ(runCtfix("run" + suggestedPipelineArgs(ct) + " --separate-bones off -q --no-preview --out " + run, nullptr,
                       &err),
              3);
    EXPECT_NE(err.find("multiple_bones"), std::string::npos) << err;
    if (!testing_support::exists(run + "/report.json")) {
        // The level set or the hole filling failed on the two bones: the error names the cause.
        EXPECT_NE(err.find("the likely cause (multiple_bones)"), std::string::npos) << err;
        return;
    }
    EXPECT_NE(err.find("not the shaft of one bone"), std::string::npos) << err;
    const auto rep = readJson(run + "/report.json");  // the extract half is kept
    EXPECT_TRUE(hasWarning(rep, "multiple_bones"));
    EXPECT_FALSE(hasWarning(rep, "not_a_tube"));
    EXPECT_GE(rep["bone_sections"]["most_bones_in_one_section"].get<int>(), 2);
    EXPECT_FALSE(testing_support::exists(run + "/fixture.stl"));
    // Knowingly: the shape check is waived (the fixture may still be refused for R's holes).
    const int code = runCtfix("fixture --surface-from " + run + " --accept-surface -q --out " + dir.file("fx"), nullptr, &err);
    if (code == 0)
        EXPECT_EQ(readJson(dir.file("fx/report.json"))["fixture"]["surface"]["accepted_despite"][0]["code"],
                  "multiple_bones");
    else
        EXPECT_EQ(err.find("not the shaft of one bone"), std::string::npos) << err;
}

INSTANTIATE_TEST_SUITE_P(ContactAndVoxel, TouchingBones,
                         ::testing::Combine(::testing::Values(1.0, 4.0), ::testing::Values(0.5, 1.0)),
                         [](const auto& info) {
                             return "contact" + std::to_string(int(std::get<0>(info.param))) + "mm_" +
                                    (std::get<1>(info.param) == 0.5 ? "0p5mm" : "1mm");
                         });

// The warning's remedy: picks on one side of the contact give one bone between the planes, no
// warning, a clean R and a fixture.
TEST(TouchingBonesRemedy, PicksAwayFromTheContactGiveOneBone) {
    for (const double voxel : {0.5, 1.0}) {
        SCOPED_TRACE(voxel);
        TempDir dir;
        const std::string ct = dir.file("p.nii.gz");
        ASSERT_EQ(runCtfix("phantom --preset touching-bones" + gridOptions(voxel) + " --out " + ct + " -q"), 0);
        const std::int64_t dims[3] = {std::int64_t(64 / voxel), std::int64_t(64 / voxel), std::int64_t(80 / voxel)};
        const engine::PhantomParams p = engine::phantomPreset("touching-bones", dims, engine::Vec3d(voxel));
        const auto s = readJson(ct + ".json")["suggested"];
        std::string err;
        const std::string args = " --ct " + ct + " --threshold " + std::to_string(s["threshold_hu"].get<double>()) +
                                 " --hole-diameter " + std::to_string(s["hole_diameter_mm"].get<double>()) +
                                 " --start=" + lpsArg(engine::pointOnOuterWall(p.longBones[0], 12.0)) +
                                 " --end=" + lpsArg(engine::pointOnOuterWall(p.longBones[0], 32.0));
        ASSERT_EQ(runCtfix("run" + args + " -q --no-stages --no-preview --out " + dir.file("run"), nullptr, &err), 0)
            << err;
        const auto rep = readJson(dir.file("run/report.json"));
        EXPECT_FALSE(hasWarning(rep, "multiple_bones"));
        EXPECT_EQ(rep["bone_sections"]["most_bones_in_one_section"], 1);
        EXPECT_EQ(rep["outer_surface"]["components"], 1);
        EXPECT_EQ(rep["outer_surface"]["boundary_loops"], 2);
    }
}

// A flat plate of bone between the planes is not a shaft; a square bar is.
TEST(NotATube, AFlatPlateOfBoneIsReportedAndASquareBarIsNot) {
    for (const bool flat : {true, false}) {
        SCOPED_TRACE(flat ? "flat" : "square");
        TempDir dir;
        const std::string ct = dir.file("p.nii.gz");
        ASSERT_EQ(runCtfix(std::string("phantom --preset bar") + (flat ? " --bar-thickness 3" : "") + gridOptions(0.5) +
                           " --out " + ct + " -q"),
                  0);
        std::string err;
        EXPECT_EQ(runCtfix("extract" + suggestedPipelineArgs(ct) + " -q --no-stages --no-preview --out " + dir.file("x"),
                           nullptr, &err),
                  0)
            << err;
        const auto rep = readJson(dir.file("x/report.json"));
        EXPECT_EQ(hasWarning(rep, "not_a_tube"), flat);
        EXPECT_FALSE(hasWarning(rep, "multiple_bones"));
        const int code = runCtfix("fixture --surface-from " + dir.file("x") + " -q --out " + dir.file("fx"), nullptr, &err);
        if (flat) {
            EXPECT_EQ(code, 3);
            EXPECT_NE(err.find("not_a_tube"), std::string::npos) << err;
        }
    }
}

}  // namespace
