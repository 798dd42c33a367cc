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

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

using testing_support::readJson;
using testing_support::runCtfix;
using testing_support::suggestedPipelineArgs;
using testing_support::TempDir;

namespace {

std::string voxelTag(double voxel) { return voxel == 0.5 ? "0p5mm" : "1mm"; }

/// A preset's parameters on the grid gridOptions(voxel) gives `ctfix phantom` (64 × 64 × 80 mm).
engine::PhantomParams presetOnGrid(const std::string& preset, double voxel) {
    const std::int64_t dims[3] = {std::int64_t(64 / voxel), std::int64_t(64 / voxel), std::int64_t(80 / voxel)};
    return engine::phantomPreset(preset, dims, engine::Vec3d(voxel));
}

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

/// The pipeline's arguments for the phantom `ct` (its suggested threshold and δ) with picks of
/// one's own.
std::string argsWithPicks(const std::string& ct, const engine::Vec3d& start, const engine::Vec3d& end) {
    const auto s = readJson(ct + ".json")["suggested"];
    return " --ct " + ct + " --threshold " + std::to_string(s["threshold_hu"].get<double>()) + " --hole-diameter " +
           std::to_string(s["hole_diameter_mm"].get<double>()) + " --start=" + lpsArg(start) + " --end=" + lpsArg(end);
}

// R against the picked bone's true outer wall: mean and 99th percentile of |distance| over its
// vertices, and how many lie on the other bone (within 1 mm of it) and clearly off the picked one.
struct WallFit {
    double mean = 0.0, p99 = 0.0;
    std::size_t onOther = 0, vertices = 0;
};
WallFit fitToWall(const engine::Phantom& phantom, const std::string& mesh, double voxel) {
    const engine::Mesh r = engine::readMesh(mesh);
    WallFit f;
    std::vector<double> d;
    for (const auto& p : r.points) {
        const double own = std::abs(phantom.outerWallDistance(engine::Vec3d(p), 0));
        d.push_back(own);
        if (phantom.params().longBones.size() > 1 && own > 1.0 + voxel &&
            phantom.otherBonesDistance(engine::Vec3d(p)) < 1.0)
            ++f.onOther;
    }
    f.vertices = d.size();
    if (d.empty()) return f;
    for (double v : d) f.mean += v / double(d.size());
    std::sort(d.begin(), d.end());
    f.p99 = d[std::min(d.size() - 1, std::size_t(0.99 * double(d.size())))];
    return f;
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
        EXPECT_EQ(rep["outer_surface"]["boundary_loops"], 2);
        engine::PhantomParams pp = presetOnGrid("touching-bones", voxel);
        engine::BoneShape shape;
        shape.contactLengthMm = contact;
        engine::reshapePickedBone(pp, shape);
        const engine::Phantom phantom(pp);
        double farthest = 0.0;
        for (const auto& p : engine::readMesh(sep + "/outer_surface.ply").points)
            farthest = std::max(farthest, std::abs(phantom.outerWallDistance(engine::Vec3d(p), 0)));
        // The same bone without its neighbour, the reference R's error is measured against.
        engine::PhantomParams alone = pp;
        alone.longBones.resize(1);
        const std::string ref = dir.file("alone.nii.gz");
        ASSERT_EQ(runCtfix("phantom --preset touching-bones --no-second-bone --contact-length " + std::to_string(contact) +
                           gridOptions(voxel) + " --out " + ref + " -q"),
                  0);
        ASSERT_EQ(runCtfix("extract" + suggestedPipelineArgs(ref) + " -q --no-preview --no-stages --out " +
                           dir.file("ref"), nullptr, &err),
                  0)
            << err;
        const WallFit base = fitToWall(engine::Phantom(alone), dir.file("ref/outer_surface.ply"), voxel);
        const WallFit f = fitToWall(phantom, sep + "/outer_surface.ply", voxel);
        std::printf("touching, contact %.0f mm, %.1f mm voxels: R to the picked wall mean %.3f p99 %.3f max %.3f mm "
                    "(the bone alone: %.3f / %.3f), %zu of %zu vertices on the other bone\n",
                    contact, voxel, f.mean, f.p99, farthest, base.mean, base.p99, f.onOther, f.vertices);
        EXPECT_EQ(f.onOther, 0u) << "R covers the other bone";
        EXPECT_LE(f.mean, base.mean + 0.01 * voxel) << "alone: " << base.mean;
        EXPECT_LE(f.p99, base.p99 + 0.1 * voxel) << "alone: " << base.p99;
        EXPECT_LE(farthest, 1.1 * voxel) << "the cut face stands off the picked bone's wall";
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
                                    voxelTag(std::get<1>(info.param));
                         });

// The warning's remedy: picks on one side of the contact give one bone between the planes, no
// warning, a clean R and a fixture.
TEST(TouchingBonesRemedy, PicksAwayFromTheContactGiveOneBone) {
    for (const double voxel : {0.5, 1.0}) {
        SCOPED_TRACE(voxel);
        TempDir dir;
        const std::string ct = dir.file("p.nii.gz");
        ASSERT_EQ(runCtfix("phantom --preset touching-bones" + gridOptions(voxel) + " --out " + ct + " -q"), 0);
        const engine::PhantomParams p = presetOnGrid("touching-bones", voxel);
        std::string err;
        const std::string args = argsWithPicks(ct, engine::pointOnOuterWall(p.longBones[0], 12.0),
                                                engine::pointOnOuterWall(p.longBones[0], 32.0));
        ASSERT_EQ(runCtfix("run" + args + " -q --no-stages --no-preview --out " + dir.file("run"), nullptr, &err), 0)
            << err;
        const auto rep = readJson(dir.file("run/report.json"));
        EXPECT_FALSE(hasWarning(rep, "multiple_bones"));
        EXPECT_EQ(rep["bone_sections"]["most_bones_in_one_section"], 1);
        EXPECT_EQ(rep["outer_surface"]["components"], 1);
        EXPECT_EQ(rep["outer_surface"]["boundary_loops"], 2);
    }
}

engine::PhantomParams jointParams(double voxel, double gap, bool partner) {
    engine::PhantomParams pp = presetOnGrid("joint", voxel);
    engine::BoneShape shape;
    shape.jointGapMm = gap;
    engine::reshapePickedBone(pp, shape);
    if (!partner) pp.longBones.resize(1);
    return pp;
}

class Joint : public ::testing::TestWithParam<std::tuple<double, double>> {};

// An end-to-end joint: the picked bone's head in its partner's socket, the partner's rim beside
// the neck within the slab, a 0–1 mm gap that partial volume closes at the threshold. By default
// R covers the picked bone only, as well as the same bone without its partner does; with
// --separate-bones off, multiple_bones and no fixture.
TEST_P(Joint, RCoversThePickedBoneOnlyOrIsReportedAndRefused) {
    const double gap = std::get<0>(GetParam()), voxel = std::get<1>(GetParam());
    TempDir dir;
    const std::string ct = dir.file("j.nii.gz"), alone = dir.file("alone.nii.gz");
    ASSERT_EQ(runCtfix("phantom --preset joint --joint-gap " + std::to_string(gap) + gridOptions(voxel) + " --out " + ct +
                       " -q"),
              0);
    ASSERT_EQ(runCtfix("phantom --preset joint --no-second-bone --joint-gap " + std::to_string(gap) +
                       gridOptions(voxel) + " --out " + alone + " -q"),
              0);
    const auto truth = readJson(ct + ".json");
    EXPECT_NEAR(truth["joint"]["gap_mm"].get<double>(), gap, 1e-9);
    EXPECT_TRUE(truth["bones"][0]["closed_end"].get<bool>());
    const engine::Phantom phantom(jointParams(voxel, gap, true)), single(jointParams(voxel, gap, false));
    // The partner really is between the planes: beside the neck, short of the end pick's station.
    {
        const engine::LongBoneParams& bone = phantom.params().longBones[0];
        const double pickStation = phantom.params().pickStationMm;
        bool inSlab = false;
        for (double back = 0.5; back < 6.0 && !inSlab; back += 0.5)
            for (int a = 0; a < 72 && !inSlab; ++a) {
                const engine::Vec3d wall = engine::pointOnOuterWall(bone, pickStation - back, 5.0 * a);
                const engine::Vec3d axisPoint = bone.centreMm + phantom.axisTangentAt(wall, 0) * (pickStation - back);
                const engine::Vec3d out = (wall - axisPoint).unit();
                for (double r = 10.0; r < 15.0 && !inSlab; r += 0.25)
                    inSlab = phantom.otherBonesDistance(axisPoint + out * r) < 0.0;
            }
        ASSERT_TRUE(inSlab) << "the partner does not reach between the planes: the case tests nothing";
    }
    std::string err;
    const std::string ref = dir.file("alone");
    ASSERT_EQ(runCtfix("extract" + suggestedPipelineArgs(alone) + " -q --no-preview --no-stages --out " + ref, nullptr,
                       &err),
              0)
        << err;
    const WallFit base = fitToWall(single, ref + "/outer_surface.ply", voxel);
    const std::string sep = dir.file("sep");
    ASSERT_EQ(runCtfix("run" + suggestedPipelineArgs(ct) + " -q --no-preview --no-stages --out " + sep, nullptr, &err), 0)
        << err;
    {
        const auto rep = readJson(sep + "/report.json");
        EXPECT_TRUE(hasWarning(rep, "bones_separated"));
        EXPECT_FALSE(hasWarning(rep, "multiple_bones"));
        EXPECT_FALSE(hasWarning(rep, "surface_topology"));
        EXPECT_EQ(rep["outer_surface"]["components"], 1);
        EXPECT_EQ(rep["outer_surface"]["boundary_loops"], 2);
        const WallFit f = fitToWall(phantom, sep + "/outer_surface.ply", voxel);
        std::printf("joint gap %.1f mm, %.1f mm voxels: R to the picked wall mean %.3f p99 %.3f mm (the bone alone: "
                    "%.3f / %.3f), %zu of %zu vertices on the partner\n",
                    gap, voxel, f.mean, f.p99, base.mean, base.p99, f.onOther, f.vertices);
        EXPECT_EQ(f.onOther, 0u) << "R covers the partner";
        EXPECT_LE(f.mean, base.mean + 0.01 * voxel) << "alone: " << base.mean;
        EXPECT_LE(f.p99, base.p99 + 0.1 * voxel) << "alone: " << base.p99;
        EXPECT_TRUE(testing_support::exists(sep + "/fixture.stl"));
    }
    const std::string off = dir.file("off");
    EXPECT_EQ(runCtfix("run" + suggestedPipelineArgs(ct) + " --separate-bones off -q --no-preview --no-stages --out " + off,
                       nullptr, &err),
              3);
    EXPECT_NE(err.find("multiple_bones"), std::string::npos) << err;
    EXPECT_FALSE(testing_support::exists(off + "/fixture.stl"));
    if (testing_support::exists(off + "/report.json")) {
        const auto rep = readJson(off + "/report.json");
        EXPECT_TRUE(hasWarning(rep, "multiple_bones"));
        EXPECT_FALSE(hasWarning(rep, "not_a_tube"));
        // The paper's M: R wraps the partner's rim too.
        EXPECT_GT(fitToWall(phantom, off + "/outer_surface.ply", voxel).onOther, 0u);
    }
}

INSTANTIATE_TEST_SUITE_P(GapAndVoxel, Joint,
                         ::testing::Combine(::testing::Values(0.0, 0.5, 1.0), ::testing::Values(0.5, 1.0)),
                         [](const auto& info) {
                             const double g = std::get<0>(info.param);
                             return "gap" + std::string(g == 0.0 ? "0" : g == 0.5 ? "0p5" : "1") + "mm_" +
                                    voxelTag(std::get<1>(info.param));
                         });

// multiple_bones' remedy, followed: the end pick moved back as far as the warning says gives one
// bone between the planes and no warning, with --separate-bones off.
TEST(JointRemedy, TheEndPickMovedAsAdvisedGivesOneBone) {
    for (const double voxel : {0.5, 1.0}) {
        SCOPED_TRACE(voxel);
        TempDir dir;
        const std::string ct = dir.file("j.nii.gz");
        ASSERT_EQ(runCtfix("phantom --preset joint" + gridOptions(voxel) + " --out " + ct + " -q"), 0);
        std::string err;
        ASSERT_EQ(runCtfix("extract" + suggestedPipelineArgs(ct) + " --separate-bones off -q --no-preview --no-stages --out " +
                           dir.file("x"), nullptr, &err),
                  0)
            << err;
        std::string message;
        const auto first = readJson(dir.file("x/report.json"));
        for (const auto& w : first["warnings"])
            if (w["code"] == "multiple_bones") message = w["message"];
        ASSERT_FALSE(message.empty()) << first["warnings"].dump() << first["bone_sections"].dump();
        const std::string key = "move the end pick at least ";
        const std::size_t at = message.find(key);
        ASSERT_NE(at, std::string::npos) << message;
        const double back = std::stod(message.substr(at + key.size()));
        EXPECT_GT(back, 0.0);
        EXPECT_LT(back, 20.0) << "advice that shortens the plate more than the contact needs";
        const engine::PhantomParams p = jointParams(voxel, 0.5, true);
        const std::string args = argsWithPicks(ct, engine::pointOnOuterWall(p.longBones[0], -p.pickStationMm),
                                                engine::pointOnOuterWall(p.longBones[0], p.pickStationMm - back));
        ASSERT_EQ(runCtfix("extract" + args + " --separate-bones off -q --no-stages --no-preview --out " + dir.file("y"),
                           nullptr, &err),
                  0)
            << err;
        const auto rep = readJson(dir.file("y/report.json"));
        EXPECT_FALSE(hasWarning(rep, "multiple_bones"));
        EXPECT_EQ(rep["bone_sections"]["most_bones_in_one_section"], 1);
        EXPECT_EQ(rep["outer_surface"]["components"], 1);
        EXPECT_EQ(rep["outer_surface"]["boundary_loops"], 2);
        EXPECT_EQ(fitToWall(engine::Phantom(p), dir.file("y/outer_surface.ply"), voxel).onOther, 0u);
    }
}

// Picks on two bones that cross and touch (one on the picked bone, one on its neighbour): the
// planes are far apart and their mean far off the picks' line, so the stretch is no shaft:
// not_a_tube, nothing separated or counted as a touching bone, and no fixture on it.
TEST(PicksOnTwoBones, GiveNotATubeAndNoSeparation) {
    TempDir dir;
    const std::string ct = dir.file("p.nii.gz");
    ASSERT_EQ(runCtfix("phantom --preset touching-bones" + gridOptions(1.0) + " --out " + ct + " -q"), 0);
    const engine::PhantomParams p = presetOnGrid("touching-bones", 1.0);
    const engine::LongBoneParams& other = p.longBones[1];
    const std::string args = argsWithPicks(ct, engine::pointOnOuterWall(p.longBones[0], -p.pickStationMm),
                                            engine::pointOnOuterWall(other, 20.0, 0.0));
    std::string err;
    EXPECT_EQ(runCtfix("run" + args + " -q --no-stages --no-preview --out " + dir.file("run"), nullptr, &err), 3);
    EXPECT_NE(err.find("not_a_tube"), std::string::npos) << err;
    EXPECT_NE(err.find("planes are"), std::string::npos) << err;
    ASSERT_TRUE(testing_support::exists(dir.file("run/report.json"))) << err;
    const auto rep = readJson(dir.file("run/report.json"));
    EXPECT_TRUE(hasWarning(rep, "not_a_tube"));
    EXPECT_FALSE(hasWarning(rep, "multiple_bones"));
    EXPECT_FALSE(hasWarning(rep, "bones_separated"));
    EXPECT_FALSE(rep["bone_sections"]["separation"]["performed"].get<bool>());
    EXPECT_GT(rep["bone_sections"]["planes_angle_deg"].get<double>(), 20.0);
    EXPECT_FALSE(testing_support::exists(dir.file("run/fixture.stl")));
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
