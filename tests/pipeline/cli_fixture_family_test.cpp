// SPDX-License-Identifier: Apache-2.0
// `ctfix run` with no plate options over a family of shafts (wavy, bowed, tapered, elliptic, short
// sections) at 0.5 and 1 mm voxels, each checked against R and the phantom's analytic axis: the
// default plate fits and is seated (never inside R, thick enough, its normal radial), uniform
// thickness holds at 2 and 3 mm, and the print-ready copy lies on the bed.
#include "engine/fixture/geometry.h"
#include "engine/io/mesh_io.h"
#include "engine/meshing/mesh_quality.h"
#include "engine/meshing/self_intersections.h"
#include "engine/phantom/phantom.h"
#include "tests/support/test_support.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <sstream>

using testing_support::readJson;
using testing_support::runCtfix;
using testing_support::suggestedPipelineArgs;
using testing_support::TempDir;

namespace {

struct Shaft {
    std::string name;
    std::string options;  ///< ctfix phantom options
    engine::BoneShape shape;
    bool secondBone = true;
};

std::vector<Shaft> shafts() {
    std::vector<Shaft> s(6);
    s[0].name = "wavy";  // radius ±12 % along the plate
    s[0].options = " --radius-variation 0.12 --wavelength 30";
    s[0].shape.radiusVariation = 0.12;
    s[0].shape.wavelengthMm = 30.0;
    s[1].name = "bowed";  // curvature radius 90 mm: a bow of 5 mm over 60 mm
    s[1].options = " --half-length 45 --bend 11.25 --no-second-bone";
    s[1].shape.halfLengthMm = 45.0;
    s[1].shape.bendMm = 11.25;
    s[1].secondBone = false;
    s[2].name = "tapered";
    s[2].options = " --taper -0.06 --half-length 60";  // radius 10 ± 1.2 mm along the plate
    s[2].shape.taperPerMm = -0.06;
    s[2].shape.halfLengthMm = 60.0;
    s[3].name = "elliptic";
    s[3].options = " --ellipticity 0.2";
    s[3].shape.ellipticity = 0.2;
    s[4].name = "short12";
    s[4].options = " --pick-distance 12";
    s[4].shape.pickDistanceMm = 12.0;
    s[5].name = "short20";
    s[5].options = " --pick-distance 20";
    s[5].shape.pickDistanceMm = 20.0;
    return s;
}

/// The same volume extent (64 × 64 × 80 mm) at either voxel size.
std::string gridOptions(double voxel) {
    return voxel == 0.5 ? " --size 128,128,160 --spacing 0.5" : " --size 64,64,80 --spacing 1";
}

engine::Phantom truthFor(const Shaft& shaft, double voxel) {
    const std::int64_t dims[3] = {std::int64_t(64 / voxel), std::int64_t(64 / voxel), std::int64_t(80 / voxel)};
    engine::PhantomParams p = engine::phantomPreset("long-bone", dims, engine::Vec3d(voxel));
    engine::reshapePickedBone(p, shaft.shape);
    if (!shaft.secondBone) p.longBones.resize(1);
    return engine::Phantom(p);
}

engine::Vec3d vec(const nlohmann::json& a) { return {a[0].get<double>(), a[1].get<double>(), a[2].get<double>()}; }

/// Distances of a mesh's vertices to R, signed by R's outward normal.
std::vector<double> signedDistancesToR(const engine::Mesh& mesh, const engine::SurfaceQuery& r) {
    std::vector<double> d;
    for (const auto& p : mesh.points) {
        const engine::Vec3d x(p);
        const auto hit = r.closest(x);
        const double len = (x - hit.point).length();
        d.push_back((x - hit.point).dot(r.smoothNormal(hit.point, hit.triangle)) < 0.0 ? -len : len);
    }
    return d;
}

/// Area of the largest flat face of a mesh (triangles binned by normal to 1° and by offset to
/// 0.05 mm), and that face's normal.
std::pair<double, engine::Vec3d> largestFlatFace(const engine::Mesh& m) {
    std::map<std::tuple<long, long, long, long>, std::pair<double, engine::Vec3d>> bins;
    for (const auto& t : m.triangles) {
        const engine::Vec3d a(m.points[t[0]]), b(m.points[t[1]]), c(m.points[t[2]]);
        engine::Vec3d n = (b - a).cross(c - a);
        const double area = 0.5 * n.length();
        if (!(area > 0.0)) continue;
        n.normalize();
        const double q = 1.0 / std::sin(M_PI / 180.0);
        auto& bin = bins[{std::lround(n[0] * q), std::lround(n[1] * q), std::lround(n[2] * q), std::lround(n.dot(a) / 0.05)}];
        bin.first += area;
        bin.second = n;
    }
    std::pair<double, engine::Vec3d> best{0.0, engine::Vec3d(0.0)};
    for (const auto& [key, bin] : bins)
        if (bin.first > best.first) best = bin;
    return best;
}

class FixtureFamily : public ::testing::TestWithParam<std::tuple<int, double>> {};

TEST_P(FixtureFamily, DefaultRunSeatsAFittingPlateAndUniformThicknessHolds) {
    const Shaft shaft = shafts()[std::size_t(std::get<0>(GetParam()))];
    const double voxel = std::get<1>(GetParam());
    SCOPED_TRACE(shaft.name + " at " + std::to_string(voxel) + " mm");
    TempDir dir;
    const std::string ct = dir.file("p.nii.gz");
    ASSERT_EQ(runCtfix("phantom" + gridOptions(voxel) + shaft.options + " --out " + ct + " -q"), 0);
    std::string err;
    const std::string run = dir.file("run");
    ASSERT_EQ(runCtfix("run" + suggestedPipelineArgs(ct) + " -q --out " + run, nullptr, &err), 0) << err;
    const auto rep = readJson(run + "/report.json");
    const auto& fx = rep["fixture"];
    ASSERT_TRUE(fx["plate"].contains("generated")) << fx["plate"];
    for (const auto& w : rep["warnings"])  // one bone, a shaft: no shape warning
        EXPECT_TRUE(w["code"] != "multiple_bones" && w["code"] != "not_a_tube") << w;
    EXPECT_EQ(rep["bone_sections"]["most_bones_in_one_section"], 1);

    const engine::Mesh r = engine::readMesh(run + "/outer_surface.ply");
    const engine::SurfaceQuery rq(r);
    const engine::Mesh fixture = engine::readMesh(run + "/fixture.stl");
    const std::vector<double> d = signedDistancesToR(fixture, rq);
    double deepest = 1e9, bottomWorst = 0.0, thinnest = 1e9;
    for (double v : d) {
        deepest = std::min(deepest, v);
        if (std::abs(v) < 0.2) bottomWorst = std::max(bottomWorst, std::abs(v));
        else thinnest = std::min(thinnest, v);
    }
    EXPECT_GE(deepest, -0.05) << "the fixture enters R";
    EXPECT_LE(bottomWorst, 0.05) << "the bottom leaves R";
    EXPECT_GE(thinnest, 0.5) << "thinner than --min-thickness";
    // Seated: R nowhere above the plate's bottom plane (sampled along the plate's normal over the
    // outline by the fixture stage's own rays), and touching it.
    EXPECT_GE(fx["gap_to_r_mm"]["min"].get<double>(), -1e-4);
    EXPECT_LE(fx["gap_to_r_mm"]["min"].get<double>(), 0.05);
    EXPECT_GE(fx["placement"]["seat"]["contacts"].get<int>(), 1);

    // The plate's normal is radial: the phantom's wall normal at the plate's centre, with its
    // component along the true axis removed.
    const engine::Phantom truth = truthFor(shaft, voxel);
    const engine::Vec3d origin = vec(fx["frame_lps"]["origin"]), normal = vec(fx["frame_lps"]["normal"]);
    engine::Vec3d g;
    for (int k = 0; k < 3; ++k) {
        engine::Vec3d e(0.0);
        e[k] = 0.01;
        g[k] = (truth.outerWallDistance(origin + e) - truth.outerWallDistance(origin - e)) / 0.02;
    }
    const engine::Vec3d axis = truth.axisTangentAt(origin);
    const engine::Vec3d radial = (g - axis * g.dot(axis)).unit();
    EXPECT_LE(std::acos(std::min(1.0, normal.dot(radial))) * 180.0 / M_PI, 5.0) << "the plate is off the bone's centre line";

    // Uniform thickness at 2 and 3 mm: a closed oriented solid, no self-intersection, and every
    // top vertex t ± 5 % from R.
    for (const double t : {2.0, 3.0}) {
        SCOPED_TRACE("uniform " + std::to_string(t) + " mm");
        const std::string out = dir.file("u" + std::to_string(int(t)));
        ASSERT_EQ(runCtfix("fixture --surface-from " + run + " --thickness-mode uniform --thickness " + std::to_string(t) +
                               " -q --out " + out,
                           nullptr, &err),
                  0)
            << err;
        const engine::Mesh u = engine::readMesh(out + "/fixture.stl");
        const engine::MeshQuality q = engine::analyzeMesh(u);
        EXPECT_TRUE(q.isClosed() && q.isManifold() && q.isConsistentlyOriented());
        EXPECT_EQ(q.components, 1u);
        EXPECT_GT(q.signedVolume, 0.0);
        EXPECT_EQ(engine::countMeshSelfIntersections(u), 0u);
        double lo = 1e9, hi = 0.0;
        for (double v : signedDistancesToR(u, rq))
            if (v > 0.2) {
                lo = std::min(lo, v);
                hi = std::max(hi, v);
            }
        EXPECT_GE(lo, 0.95 * t);
        EXPECT_LE(hi, 1.05 * t);
    }

    // The print-ready copy: readable by lib3mf, on the bed (z ≥ 0 from 0, x, y ≥ 0), its largest
    // flat face down, the same solid as fixture.stl.
    const engine::Mesh bed = engine::readMesh(run + "/fixture_print.3mf");
    engine::Vec3d lo(1e9), hi(-1e9);
    for (const auto& p : bed.points)
        for (int k = 0; k < 3; ++k) {
            lo[k] = std::min(lo[k], double(p[k]));
            hi[k] = std::max(hi[k], double(p[k]));
        }
    EXPECT_NEAR(lo[2], 0.0, 1e-6);
    EXPECT_GE(lo[0], 0.0);
    EXPECT_GE(lo[1], 0.0);
    EXPECT_LE(hi[0], 200.0);
    EXPECT_LE(hi[1], 200.0);
    const auto face = largestFlatFace(bed);
    EXPECT_GE(-face.second[2], std::cos(M_PI / 180.0)) << "the largest flat face is not on the bed";
    const double volume = engine::analyzeMesh(fixture).signedVolume;
    EXPECT_NEAR(engine::analyzeMesh(bed).signedVolume, volume, 1e-3 * volume);
}

INSTANTIATE_TEST_SUITE_P(Shafts, FixtureFamily,
                         ::testing::Combine(::testing::Range(0, 6), ::testing::Values(0.5, 1.0)),
                         [](const auto& info) {
                             const double v = std::get<1>(info.param);
                             return shafts()[std::size_t(std::get<0>(info.param))].name + (v == 0.5 ? "_0p5mm" : "_1mm");
                         });

// A uniform plate thicker than a hollow of R allows is refused with the thickness that works
// there, and that thickness does work.
TEST(FixtureRun, AFoldingUniformPlateIsRefusedWithAThicknessThatWorks) {
    TempDir dir;
    const std::string ct = dir.file("p.nii.gz");
    // Radius ±12 % over a 10 mm wavelength: hollows of a few mm radius along the shaft.
    ASSERT_EQ(runCtfix("phantom" + gridOptions(0.5) + " --radius-variation 0.12 --wavelength 10 --out " + ct + " -q"), 0);
    std::string err;
    const std::string run = dir.file("run");
    ASSERT_EQ(runCtfix("run" + suggestedPipelineArgs(ct) + " -q --no-stages --no-preview --out " + run, nullptr, &err), 0)
        << err;
    const std::string base = "fixture --surface-from " + run + " --thickness-mode uniform -q --thickness ";
    EXPECT_EQ(runCtfix(base + "4 --out " + dir.file("u4"), nullptr, &err), 3);
    const std::string key = "works up to --thickness ";
    const std::size_t at = err.find(key);
    ASSERT_NE(at, std::string::npos) << err;
    EXPECT_FALSE(testing_support::exists(dir.file("u4")));
    const double advised = std::stod(err.substr(at + key.size()));
    EXPECT_GT(advised, 0.5);
    EXPECT_LT(advised, 4.0);
    ASSERT_EQ(runCtfix(base + std::to_string(advised) + " --out " + dir.file("ok"), nullptr, &err), 0) << err;
    EXPECT_EQ(engine::countMeshSelfIntersections(engine::readMesh(dir.file("ok/fixture.stl"))), 0u);
}

// A refused fixture leaves R: `run` keeps the extract half, says so, and `fixture --surface-from`
// on it then works with the default plate.
TEST(FixtureRun, ARefusedFixtureKeepsTheExtractOutputs) {
    TempDir dir;
    const std::string ct = dir.file("p.nii.gz");
    ASSERT_EQ(runCtfix("phantom" + gridOptions(1.0) + " --out " + ct + " -q"), 0);
    const std::string plate = dir.file("long.stl");
    ASSERT_EQ(runCtfix("plate --length 70 --width 12 --out " + plate + " -q"), 0);
    std::string err;
    const std::string run = dir.file("run");
    EXPECT_EQ(runCtfix("run" + suggestedPipelineArgs(ct) + " --plate " + plate + " -q --out " + run, nullptr, &err), 3);
    EXPECT_NE(err.find("misses the outer bone surface"), std::string::npos) << err;
    EXPECT_NE(err.find("kept in " + run), std::string::npos) << err;
    EXPECT_FALSE(testing_support::exists(run + "/fixture.stl"));
    const auto rep = readJson(run + "/report.json");
    EXPECT_TRUE(rep["fixture"].contains("failed"));
    bool warned = false;
    for (const auto& w : rep["warnings"]) warned |= w["code"] == "fixture_failed";
    EXPECT_TRUE(warned);
    EXPECT_EQ(runCtfix("fixture --surface-from " + run + " -q --out " + dir.file("fx"), nullptr, &err), 0) << err;
    EXPECT_TRUE(testing_support::exists(dir.file("fx/fixture_print.3mf")));
}

// The print-ready 3MF names its object and says where it came from.
TEST(FixtureRun, PrintReadyThreeMfCarriesNameAndMetadata) {
    TempDir dir;
    const std::string ct = dir.file("p.nii.gz");
    ASSERT_EQ(runCtfix("phantom" + gridOptions(1.0) + " --out " + ct + " -q"), 0);
    const std::string run = dir.file("run");
    std::string err;
    ASSERT_EQ(runCtfix("run" + suggestedPipelineArgs(ct) + " -q --no-stages --no-preview --out " + run, nullptr, &err), 0)
        << err;
    const std::string xml = dir.file("model.xml");
    ASSERT_EQ(std::system(("/usr/bin/python3 -c \"import zipfile,sys; sys.stdout.write(zipfile.ZipFile('" + run +
                           "/fixture_print.3mf').read('3D/3dmodel.model').decode())\" > " + xml)
                              .c_str()),
              0);
    const std::string model = testing_support::readBytes(xml);
    EXPECT_NE(model.find("name=\"ctfix fixture\""), std::string::npos) << model.substr(0, 800);
    EXPECT_NE(model.find("name=\"Application\""), std::string::npos) << model.substr(0, 800);
    EXPECT_NE(model.find("ctfix 0."), std::string::npos);
    EXPECT_NE(model.find(ct), std::string::npos) << "the source CT is not named";
}

}  // namespace
