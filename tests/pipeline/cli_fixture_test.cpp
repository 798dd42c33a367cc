// SPDX-License-Identifier: Apache-2.0
// ctfix plate / fixture / run end to end on a phantom: printable output (admesh agrees), the fit
// the report claims, determinism across thread counts, and bad inputs that write nothing.
#include "engine/io/mesh_io.h"
#include "engine/meshing/mesh_quality.h"
#include "tests/support/test_support.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdlib>
#include <fstream>
#include <sstream>

using testing_support::entriesIn;
using testing_support::exists;
using testing_support::commaTriple;
using testing_support::readBytes;
using testing_support::readJson;
using testing_support::suggestedPipelineArgs;
using testing_support::runCtfix;
using testing_support::TempDir;

namespace {

/// One phantom, one small plate and one `ctfix run` shared by the tests below.
struct Shared {
    TempDir dir;
    std::string extractArgs;
    std::string plate;
    int runExit = -1;
    std::string runErr;
    Shared() {
        EXPECT_EQ(runCtfix("phantom --size 64,64,76 --spacing 0.7 --out " + dir.file("p.nii.gz") + " -q"), 0);
        extractArgs = suggestedPipelineArgs(dir.file("p.nii.gz")) + " -q";
        plate = dir.file("plate.stl");
        EXPECT_EQ(runCtfix("plate --length 22 --width 8 --thickness 2.5 --holes 2 --hole-diameter 2.5 --out " + plate + " -q"), 0);
        runExit = runCtfix("run" + extractArgs + " --plate " + plate + " --out " + dir.file("run"), nullptr, &runErr);
    }
};

Shared& shared() {
    static Shared s;
    return s;
}

// `run` with R only: the same fixture and surface, no stages.vdb and no pictures at all.
TEST(CliFixture, RunWithoutStagesAndPreviewsWritesTheSameFixtureAndNoPictures) {
    Shared& s = shared();
    ASSERT_EQ(s.runExit, 0) << s.runErr;
    std::string out, err;
    ASSERT_EQ(runCtfix("run" + s.extractArgs + " --plate " + s.plate + " --no-stages --no-preview --out " + s.dir.file("lean"),
                       &out, &err),
              0)
        << err;
    EXPECT_FALSE(exists(s.dir.file("lean/stages.vdb")));
    EXPECT_FALSE(exists(s.dir.file("lean/preview")));
    EXPECT_EQ(out.find("preview"), std::string::npos) << out;
    EXPECT_EQ(out.find("stages.vdb"), std::string::npos) << out;
    for (const char* f : {"fixture.stl", "fixture.3mf", "plate_posed.stl", "outer_surface.stl", "outer_surface.ply"})
        EXPECT_TRUE(readBytes(s.dir.file(std::string("lean/") + f)) == readBytes(s.dir.file(std::string("run/") + f))) << f;
    EXPECT_EQ(readJson(s.dir.file("lean/report.json"))["outputs"]["preview"], false);
}

// The plate's pose goes to 3D Slicer as an ITK transform file: ITK files hold the resampling
// direction, so the file's affine map takes plate_posed.stl's points back onto the plate model's
// (the --plate file); Slicer inverts it and moves the model onto its pose.
TEST(CliFixture, ThePlatePoseIsAnItkTransformThatSlicerAppliesToThePlateModel) {
    Shared& s = shared();
    ASSERT_EQ(s.runExit, 0) << s.runErr;
    const std::string tfm = readBytes(s.dir.file("run/plate_pose.tfm"));
    EXPECT_EQ(tfm.rfind("#Insight Transform File V1.0", 0), 0u) << tfm;
    EXPECT_NE(tfm.find("Transform: AffineTransform_double_3_3"), std::string::npos) << tfm;
    const auto numbersAfter = [&](const std::string& key) {
        std::vector<double> v;
        const std::size_t at = tfm.find("\n" + key);
        if (at == std::string::npos) return v;
        std::istringstream line(tfm.substr(at + key.size() + 1, tfm.find('\n', at + 1) - at - key.size() - 1));
        for (double x; line >> x;) v.push_back(x);
        return v;
    };
    const std::vector<double> p = numbersAfter("Parameters:"), c = numbersAfter("FixedParameters:");
    ASSERT_EQ(p.size(), 12u) << tfm;
    ASSERT_EQ(c.size(), 3u) << tfm;
    for (const double x : c) EXPECT_EQ(x, 0.0);
    const engine::Mesh model = engine::readMesh(s.plate), posed = engine::readMesh(s.dir.file("run/plate_posed.stl"));
    ASSERT_EQ(model.points.size(), posed.points.size());
    double worst = 0.0;
    for (std::size_t i = 0; i < posed.points.size(); ++i) {
        const openvdb::Vec3d q(posed.points[i]), m(model.points[i]);
        openvdb::Vec3d back;
        for (int r = 0; r < 3; ++r) back[r] = p[3 * r] * q[0] + p[3 * r + 1] * q[1] + p[3 * r + 2] * q[2] + p[9 + r];
        worst = std::max(worst, (back - m).length());
    }
    EXPECT_LT(worst, 1e-3) << "mm: the file maps the posed plate back onto the model";
}

TEST(CliFixture, RunWritesAPrintableFixtureThatAdmeshAccepts) {
    Shared& s = shared();
    ASSERT_EQ(s.runExit, 0) << s.runErr;
    for (const char* f : {"fixture.stl", "fixture.3mf", "plate_posed.stl", "plate_pose.tfm", "outer_surface.stl",
                          "outer_surface.ply", "plane_start.mrk.json", "plane_end.mrk.json", "stages.vdb", "report.json", "report.html", "preview/fixture-on-bone.png", "preview/fixture-side.png"})
        EXPECT_TRUE(exists(s.dir.file(std::string("run/") + f))) << f;
    const auto rep = readJson(s.dir.file("run/report.json"));
    EXPECT_EQ(rep["command"], "run");
    const auto& f = rep["fixture"];
    EXPECT_EQ(f["quality"]["genus"], 2);
    EXPECT_EQ(f["quality"]["self_intersections"], 0);
    EXPECT_TRUE(f["quality"]["closed"].get<bool>() && f["quality"]["manifold"].get<bool>());
    EXPECT_GT(f["volume_mm3"].get<double>(), 0.0);
    EXPECT_LE(f["fit"]["mean_error_mm"].get<double>(), 0.05);
    EXPECT_LE(f["fit"]["max_error_mm"].get<double>(), 0.1 * 0.7);
    EXPECT_GE(f["thickness"]["min_mm"].get<double>(), 0.5);
    // The fixture stage's time is in the report next to the others.
    bool timed = false;
    for (const auto& st : rep["stages"]) timed |= st["stage"] == "fixture";
    EXPECT_TRUE(timed);

    // The STL as a printer's software reads it: admesh finds no open edges, no flipped normals,
    // one part, and the volume we report.
    const std::string log = s.dir.file("admesh.txt");
    ASSERT_EQ(std::system(("admesh " + s.dir.file("run/fixture.stl") + " > " + log + " 2>&1").c_str()), 0);
    const std::string out = readBytes(log);
    const auto stat = [&](const std::string& label) { return testing_support::reportNumber(out, label); };
    EXPECT_EQ(stat("Total disconnected facets"), 0);
    EXPECT_EQ(stat("Number of parts"), 1);
    EXPECT_EQ(stat("Degenerate facets"), 0);
    EXPECT_EQ(stat("Backwards edges"), 0);
    EXPECT_EQ(stat("Normals fixed"), 0);
    EXPECT_NEAR(stat("Volume"), f["volume_mm3"].get<double>(), 1e-3 * f["volume_mm3"].get<double>());

    // The 3MF holds the same solid.
    const engine::Mesh stl = engine::readMesh(s.dir.file("run/fixture.stl"));
    const engine::Mesh tmf = engine::readMesh(s.dir.file("run/fixture.3mf"));
    EXPECT_EQ(stl.triangles.size(), tmf.triangles.size());
    const engine::MeshQuality q = engine::analyzeMesh(tmf);
    EXPECT_TRUE(q.isClosed() && q.isManifold() && q.isConsistentlyOriented());
    EXPECT_NEAR(q.signedVolume, f["volume_mm3"].get<double>(), 1e-3 * f["volume_mm3"].get<double>());
}

TEST(CliFixture, FixtureFromAnExtractFolderFitsWithClearanceInBothModes) {
    Shared& s = shared();
    ASSERT_EQ(s.runExit, 0) << s.runErr;
    for (const char* mode : {"flat-top", "uniform"}) {
        const std::string out = s.dir.file(std::string("fx-") + mode);
        std::string err;
        ASSERT_EQ(runCtfix("fixture --surface-from " + s.dir.file("run") + " --plate " + s.plate +
                               " --clearance 0.3 --thickness 2 --thickness-mode " + mode + " --out " + out + " -q",
                           nullptr, &err),
                  0)
            << err;
        const auto f = readJson(out + "/report.json")["fixture"];
        EXPECT_LE(f["fit"]["mean_error_mm"].get<double>(), 0.05) << mode;
        EXPECT_LE(f["fit"]["max_error_mm"].get<double>(), 0.07) << mode;
        EXPECT_EQ(f["parameters"]["clearance_mm"], 0.3);
        EXPECT_EQ(f["quality"]["genus"], 2);
        if (std::string(mode) == "uniform") {
            EXPECT_NEAR(f["thickness"]["min_mm"].get<double>(), 2.0, 0.1);
            EXPECT_NEAR(f["thickness"]["max_mm"].get<double>(), 2.0, 0.1);
        }
    }
    // The run's inputs and outputs were not touched.
    EXPECT_EQ(readJson(s.dir.file("run/report.json"))["command"], "run");
}

TEST(CliFixture, OutputsAreByteIdenticalForOneAndTwoThreads) {
    Shared& s = shared();
    ASSERT_EQ(s.runExit, 0) << s.runErr;
    for (const char* threads : {"1", "2"}) {
        std::string err;
        ASSERT_EQ(runCtfix("fixture --surface-from " + s.dir.file("run") + " --plate " + s.plate + " --threads " +
                               threads + " --out " + s.dir.file(std::string("t") + threads) + " -q",
                           nullptr, &err),
                  0)
            << err;
    }
    for (const char* f : {"fixture.stl", "fixture.3mf"})
        EXPECT_TRUE(readBytes(s.dir.file(std::string("t1/") + f)) == readBytes(s.dir.file(std::string("t2/") + f))) << f;
    // … and equal to the fixture `run` made from the same R.
    EXPECT_TRUE(readBytes(s.dir.file("t1/fixture.stl")) == readBytes(s.dir.file("run/fixture.stl")));
}

TEST(CliFixture, BadPlatesPosesAndParametersExitThreeAndWriteNothing) {
    Shared& s = shared();
    ASSERT_EQ(s.runExit, 0) << s.runErr;
    // An open plate: a binary STL with its last triangle cut off (count patched to match).
    std::string stl = readBytes(s.plate);
    std::uint32_t count = 0;
    std::memcpy(&count, stl.data() + 80, 4);
    --count;
    std::memcpy(stl.data() + 80, &count, 4);
    stl.resize(stl.size() - 50);
    std::ofstream(s.dir.file("open.stl"), std::ios::binary) << stl;
    // A non-rigid pose and a pose that puts the plate far beyond the bone's cut end.
    std::ofstream(s.dir.file("scaled.json")) << R"({"matrix": [[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]})";
    std::ofstream(s.dir.file("far.json")) << R"({"translation": [0, 0, 500], "rotation": {"axis": [0,0,1], "angle_deg": 0}})";
    std::ofstream(s.dir.file("broken.json")) << R"({"translation": [0, 0)";
    const std::string base = "fixture --surface-from " + s.dir.file("run") + " -q --out " + s.dir.file("bad");
    const std::vector<std::pair<std::string, std::string>> cases{
        {" --plate " + s.dir.file("open.stl"), "not closed"},
        {" --plate " + s.plate + " --pose " + s.dir.file("scaled.json"), "rigid"},
        {" --plate " + s.plate + " --pose " + s.dir.file("far.json"), "misses the outer bone surface"},
        {" --plate " + s.plate + " --pose " + s.dir.file("broken.json"), "not valid JSON"},
        {" --plate " + s.plate + " --place-at 200,200,200", "from the outer bone surface R"},
        {" --plate " + s.plate + " --clearance -0.2", "--clearance"},
        {" --plate " + s.plate + " --thickness 0", "--thickness"},
        {" --plate " + s.plate + " --thickness -1", "--thickness"},
        {" --plate " + s.plate + " --min-thickness 0", "--min-thickness"},
        {" --plate " + s.plate + " --min-thickness 5", "--min-thickness"},
        {" --plate " + s.dir.file("missing.stl"), "missing.stl"},
    };
    for (const auto& [args, expected] : cases) {
        std::string err;
        EXPECT_EQ(runCtfix(base + args, nullptr, &err), 3) << args << "\n" << err;
        EXPECT_NE(err.find(expected), std::string::npos) << args << "\n" << err;
        EXPECT_FALSE(exists(s.dir.file("bad"))) << args;
    }
    // `run` refuses a bad plate before reading the CT, and writes nothing either.
    std::string err;
    EXPECT_EQ(runCtfix("run" + s.extractArgs + " --plate " + s.dir.file("open.stl") + " --out " + s.dir.file("badrun"),
                       nullptr, &err),
              3);
    EXPECT_FALSE(exists(s.dir.file("badrun")));
    // Nothing stray was left next to the outputs (temporary files, half-written folders).
    EXPECT_FALSE(exists(s.dir.file("bad")));
    const std::size_t before = entriesIn(s.dir.path());
    EXPECT_EQ(runCtfix(base + " --plate " + s.plate + " --clearance -1"), 3);
    EXPECT_EQ(entriesIn(s.dir.path()), before);
}

TEST(CliFixture, PlateWritesEveryFormatAndRefusesImpossibleDimensions) {
    TempDir dir;
    for (const char* ext : {"stl", "obj", "ply", "3mf"}) {
        const std::string path = dir.file(std::string("p.") + ext);
        ASSERT_EQ(runCtfix("plate --holes 3 --waist 0.2 --out " + path + " -q"), 0) << ext;
        const engine::MeshQuality q = engine::analyzeMesh(engine::readMesh(path));
        EXPECT_TRUE(q.isClosed() && q.isManifold()) << ext;
        EXPECT_EQ(q.genus(), 3) << ext;
    }
    std::string err;
    EXPECT_EQ(runCtfix("plate --hole-diameter 20 --out " + dir.file("x.stl") + " -q", nullptr, &err), 3);
    EXPECT_NE(err.find("--hole-diameter"), std::string::npos) << err;
    EXPECT_FALSE(exists(dir.file("x.stl")));
    EXPECT_EQ(runCtfix("plate --out " + dir.file("p.stl") + " -q", nullptr, &err), 3);  // exists: not overwritten
    EXPECT_NE(err.find("exists"), std::string::npos) << err;
}

}  // namespace
