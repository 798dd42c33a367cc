// SPDX-License-Identifier: Apache-2.0
#include "engine/core/errors.h"
#include "engine/core/volume_info.h"
#include "engine/cutting/cutting_plane.h"
#include "engine/io/ct_writer.h"
#include "engine/io/markups.h"
#include "engine/pipeline/pipeline.h"
#include "tests/support/test_support.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>

using namespace engine;

namespace {

struct Scene {
    PhantomParams params;
    std::unique_ptr<Phantom> phantom;
    VolumeStages volume;
};

Scene makeScene(PhantomParams p) {
    Scene s;
    s.params = p;
    s.phantom = std::make_unique<Phantom>(p);
    CtLoadParams load;
    const float rho0 = testing_support::suggestedThreshold(p);
    load.boneBandThreshold = rho0;
    s.volume.ct = testing_support::loadPhantom(*s.phantom, load);
    ThresholdParams t;
    t.boneThreshold = rho0;
    s.volume.chi = threshold(*s.volume.ct, t);
    s.volume.boundary = boundaryPoints(*s.volume.chi);
    return s;
}

CutResult cut(const Scene& s, const Vec3d& start, const Vec3d& end, PlaneSearch mode = PlaneSearch::Refined,
              double delta = -1.0) {
    CuttingParams c;
    c.holeDiameterMm = delta > 0 ? delta : s.params.suggestedHoleDiameterMm;
    c.search = mode;
    StageLog log;
    return runCut(s.volume, start, end, c, log, Progress::none());
}

double angleDeg(const Vec3d& a, const Vec3d& b) {
    const double c = std::abs(a.dot(b)) / (a.length() * b.length());
    return std::acos(std::min(1.0, c)) * 180.0 / M_PI;
}

Vec3d worldNormal(const Scene& s, const CuttingPlane& p) {
    return normalToWorld(s.volume.ct->transform(), p.plane.normal);
}

Scene straightShaft() {
    return makeScene(testing_support::presetParams("long-bone", 96, 96, 128, Vec3d(0.6)));
}

TEST(CuttingPlane, RefinedNormalsFollowTheTiltedAxisWithinOneDegree) {
    const Scene s = straightShaft();
    const CutResult r = cut(s, s.params.pickStartMm, s.params.pickEndMm);
    const Vec3d axis = s.phantom->axisTangentAt(s.params.pickStartMm);
    EXPECT_LT(angleDeg(worldNormal(s, r.planeStart), axis), 1.0);
    EXPECT_LT(angleDeg(worldNormal(s, r.planeEnd), axis), 1.0);
    // Oriented: v_s towards p_e, v_e away from p_s.
    const Vec3d se = s.params.pickEndMm - s.params.pickStartMm;
    EXPECT_GT(worldNormal(s, r.planeStart).dot(se), 0.0);
    EXPECT_GT(worldNormal(s, r.planeEnd).dot(se), 0.0);
    EXPECT_GT(r.planeStart.neighbourhoodSize, 100u);
}

// runCut splits the N(π) each search found; a fresh flood of the oriented plane must give the
// same N+ and N−, point for point and in order (the region and caps depend on both).
TEST(CuttingPlane, NeighbourhoodsFromTheSearchEqualAFreshFlood) {
    const Scene s = straightShaft();
    for (const PlaneSearch mode : {PlaneSearch::Refined, PlaneSearch::Paper}) {
        CuttingParams c;
        c.holeDiameterMm = s.params.suggestedHoleDiameterMm;
        c.search = mode;
        StageLog log;
        const CutResult r = runCut(s.volume, s.params.pickStartMm, s.params.pickEndMm, c, log, Progress::none());
        for (const bool start : {true, false}) {
            const CuttingPlane& p = start ? r.planeStart : r.planeEnd;
            const PlaneNeighbourhood& got = start ? r.neighbourhoodStart : r.neighbourhoodEnd;
            const PlaneNeighbourhood fresh = planeNeighbourhood(*s.volume.chi, *s.volume.boundary, p.plane, p.pick, c);
            EXPECT_EQ(got.front, fresh.front) << (start ? "start" : "end");
            EXPECT_EQ(got.back, fresh.back) << (start ? "start" : "end");
            EXPECT_FALSE(got.front.empty());
            EXPECT_FALSE(got.back.empty());
            EXPECT_EQ(got.front.size() + got.back.size(), p.neighbourhoodSize);
        }
    }
}

TEST(CuttingPlane, PaperModeIsWithinTheResolutionOfItsThirtyDegreeGrid) {
    const Scene s = straightShaft();
    const CutResult r = cut(s, s.params.pickStartMm, s.params.pickEndMm, PlaneSearch::Paper);
    // The best the 30° grid can do: the candidate closest to the true axis (in index space).
    const Vec3d axisIndex = s.volume.ct->transform().baseMap()->applyInverseJacobian(
        s.phantom->axisTangentAt(s.params.pickStartMm));
    double bestPossible = 90.0;
    for (double th = 0; th <= 180.0; th += 30.0)
        for (double ph = 0; ph <= 180.0; ph += 30.0) {
            const Vec3d v(std::sin(th * M_PI / 180) * std::cos(ph * M_PI / 180),
                          std::sin(th * M_PI / 180) * std::sin(ph * M_PI / 180), std::cos(th * M_PI / 180));
            bestPossible = std::min(bestPossible, angleDeg(v, axisIndex));
        }
    const double got = angleDeg(r.planeStart.plane.normal, axisIndex);
    EXPECT_LE(got, bestPossible + 1e-6) << "the paper's search should pick the candidate nearest the axis";
    EXPECT_LT(angleDeg(r.planeEnd.plane.normal, axisIndex), 30.0);
    // The sampled normals are the grid's: θ, φ multiples of 30°.
    EXPECT_EQ(r.planeStart.evaluations, r.planeEnd.evaluations);
}

TEST(CuttingPlane, DifferentPicksOnTheSameShaftAgree) {
    const Scene s = straightShaft();
    const CutResult a = cut(s, s.params.pickStartMm, s.params.pickEndMm);
    // Other picks: the same stations, the other side of the bone (angle 270° instead of 90°).
    const Vec3d c0 = s.params.pickStartMm, c1 = s.params.pickEndMm;
    const auto opposite = [&](const Vec3d& p) {
        const Vec3d axis = s.phantom->axisTangentAt(p);
        const double st = s.phantom->stationOf(p);
        const Vec3d centre = s.params.longBones[0].centreMm + s.phantom->axisTangentAt(p) * st;
        Vec3d radial = p - centre;
        radial -= axis * radial.dot(axis);
        return centre - radial + axis * 4.0;
    };
    const CutResult b = cut(s, opposite(c0), opposite(c1));
    EXPECT_LT(angleDeg(worldNormal(s, a.planeStart), worldNormal(s, b.planeStart)), 1.0);
    EXPECT_LT(angleDeg(worldNormal(s, a.planeEnd), worldNormal(s, b.planeEnd)), 1.0);
}

TEST(CuttingPlane, FollowsTheLocalAxisOfACurvedTaperingShaft) {
    const Scene s = makeScene(testing_support::presetParams("curved-bone", 96, 96, 128, Vec3d(0.6)));
    ASSERT_GT(std::abs(s.params.longBones[0].bendMm), 3.0);
    const CutResult r = cut(s, s.params.pickStartMm, s.params.pickEndMm);
    const Vec3d ts = s.phantom->axisTangentAt(s.params.pickStartMm);
    const Vec3d te = s.phantom->axisTangentAt(s.params.pickEndMm);
    ASSERT_GT(angleDeg(ts, te), 6.0) << "the phantom should bend noticeably between the picks";
    EXPECT_LT(angleDeg(worldNormal(s, r.planeStart), ts), 3.0);
    EXPECT_LT(angleDeg(worldNormal(s, r.planeEnd), te), 3.0);
}

TEST(Region, HoldsOnlyThePickedBoneBetweenThePlanes) {
    const Scene s = straightShaft();
    const CutResult r = cut(s, s.params.pickStartMm, s.params.pickEndMm);
    const auto& xf = s.volume.ct->transform();
    const double h = 0.6;
    auto bAcc = s.volume.boundary->getConstAccessor();
    std::size_t n = 0;
    for (auto it = r.region->cbeginValueOn(); it; ++it, ++n) {
        const Coord c = it.getCoord();
        ASSERT_TRUE(bAcc.isValueOn(c)) << "M must be boundary points";
        const Vec3d x = xf.indexToWorld(c);
        ASSERT_GT(s.phantom->otherBonesDistance(x), 2.0 * h) << "M reached the second bone at " << x;
        ASSERT_LT(std::abs(s.phantom->firstBoneDistance(x)), 2.0 * h) << "M point off the picked bone";
        ASSERT_GE(r.planeStart.plane.signedDistance(c), 0.0) << "M leaked back past the start plane";
        ASSERT_LE(r.planeEnd.plane.signedDistance(c), 0.0) << "M leaked past the end plane";
    }
    EXPECT_GT(n, 1000u);
    // M has both walls: outer surface and canal wall points between the planes.
    std::size_t canal = 0;
    for (auto it = r.region->cbeginValueOn(); it; ++it)
        canal += s.phantom->canalDistance(xf.indexToWorld(it.getCoord())) > -1.0 &&
                 s.phantom->outerWallDistance(xf.indexToWorld(it.getCoord())) < -1.0;
    EXPECT_GT(canal, 100u);
}

TEST(Caps, CloseTheCanalAndStayOffTheSecondBone) {
    const Scene s = straightShaft();
    const CutResult r = cut(s, s.params.pickStartMm, s.params.pickEndMm);
    const auto& xf = s.volume.ct->transform();
    const double h = 0.6;
    // Lines parallel to the axis through the canal, from between the planes outwards, meet the caps.
    const Vec3d mid = (s.params.pickStartMm + s.params.pickEndMm) * 0.5;
    const Vec3d axis = s.phantom->axisTangentAt(mid);
    const double station = s.phantom->stationOf(mid);
    const Vec3d centre = s.params.longBones[0].centreMm + axis * station;
    Vec3d u = axis.cross(Vec3d(0, 0, 1));
    u.normalize();
    const Vec3d w = axis.cross(u);
    const double canalRadius = s.params.longBones[0].outerRadiusMm * 0.94 - s.params.longBones[0].cortexMm;
    auto capS = r.capStart->getConstAccessor();
    auto capE = r.capEnd->getConstAccessor();
    int lines = 0;
    for (double a = 0; a < 2 * M_PI; a += M_PI / 6)
        for (double rad : {0.0, 0.45 * canalRadius, 0.8 * canalRadius}) {
            const Vec3d origin = centre + u * (rad * std::cos(a)) + w * (rad * std::sin(a));
            for (const auto& [dir, acc] : {std::make_pair(-1.0, &capS), std::make_pair(1.0, &capE)}) {
                bool hit = false;
                for (double t = 0; t < 80.0 && !hit; t += 0.25 * h)
                    hit = acc->isValueOn(Coord::round(xf.worldToIndex(origin + axis * (dir * t))));
                EXPECT_TRUE(hit) << "a line through the canal misses the " << (dir < 0 ? "start" : "end") << " cap";
            }
            ++lines;
            if (rad == 0.0) break;
        }
    EXPECT_GT(lines, 10);
    for (const auto* cap : {&r.capStart, &r.capEnd}) {
        EXPECT_GT((*cap)->activeVoxelCount(), 100u);
        for (auto it = (*cap)->cbeginValueOn(); it; ++it)
            ASSERT_GT(s.phantom->otherBonesDistance(xf.indexToWorld(it.getCoord())), 0.0)
                << "a cap touches the second bone";
    }
}

TEST(Cutting, APickGivenInRasOutsideTheVolumeIsToldSo) {
    // A scan whose LPS box is (100..163, 100..163, 0..63) mm, as scanners and ITK-SNAP exports
    // often place it: RAS coordinates typed as LPS land outside it.
    auto boundary = MaskGrid::create(false);
    auto xform = openvdb::math::Transform::createLinearTransform(1.0);
    xform->postTranslate(Vec3d(100.0, 100.0, 0.0));
    boundary->setTransform(xform);
    setVolumeIndexBox(*boundary, CoordBBox(Coord(0), Coord(63)));
    boundary->tree().setValueOn(Coord(20, 10, 20));
    const auto message = [&](const Vec3d& lps) {
        try {
            snapPick(*boundary, lps, CuttingParams{}, "start");
        } catch (const InvalidInput& e) {
            return std::string(e.what());
        }
        return std::string("no error");
    };
    const std::string ras = message(Vec3d(-120.0, -110.0, 20.0));  // the point (120, 110, 20) LPS, in RAS
    EXPECT_NE(ras.find("outside the CT volume"), std::string::npos) << ras;
    EXPECT_NE(ras.find("--ras"), std::string::npos) << ras;
    EXPECT_EQ(message(Vec3d(120.0, 110.0, 20.0)), "no error") << "the advice works: the same numbers as LPS";
    const std::string far = message(Vec3d(500.0, 0.0, 0.0));  // outside either way: no RAS hint
    EXPECT_NE(far.find("outside the CT volume"), std::string::npos) << far;
    EXPECT_EQ(far.find("--ras"), std::string::npos) << far;
}

TEST(Cutting, RefusesBadPicksWithTheirDistances) {
    const Scene s = straightShaft();
    const auto message = [&](const Vec3d& a, const Vec3d& b) {
        try {
            cut(s, a, b);
        } catch (const InvalidInput& e) {
            return std::string(e.what());
        }
        return std::string("no error");
    };
    const Vec3d start = s.params.pickStartMm, end = s.params.pickEndMm;
    EXPECT_NE(message(Vec3d(500, 0, 0), end).find("start pick (500, 0, 0) LPS mm is outside the CT volume"),
              std::string::npos)
        << message(Vec3d(500, 0, 0), end);
    // 8 mm out into soft tissue from the start pick.
    const Vec3d axis = s.phantom->axisTangentAt(start);
    Vec3d out = start - (s.params.longBones[0].centreMm + axis * s.phantom->stationOf(start));
    out -= axis * out.dot(axis);
    out.normalize();
    const std::string far = message(start, end + out * 8.0);
    EXPECT_NE(far.find("end pick"), std::string::npos) << far;
    EXPECT_NE(far.find("from the nearest bone surface point"), std::string::npos) << far;
    // A pick on the second bone.
    const Vec3d second = s.params.longBones[1].centreMm +
                         Vec3d(s.params.longBones[1].outerRadiusMm, 0, 0) + axis * 0.0;
    const std::string two = message(start, second);
    EXPECT_NE(two.find("two bones that are not connected"), std::string::npos) << two;
    // Picks closer than 2δ.
    const std::string close = message(start, start + axis * 2.0);
    EXPECT_NE(close.find("at least 2δ"), std::string::npos) << close;
}

TEST(Cutting, SameResultWithOneAndTwoThreads) {
    const Scene s = straightShaft();
    CutResult one, two;
    {
        testing_support::ThreadLimit limit(1);
        one = cut(s, s.params.pickStartMm, s.params.pickEndMm);
    }
    {
        testing_support::ThreadLimit limit(2);
        two = cut(s, s.params.pickStartMm, s.params.pickEndMm);
    }
    EXPECT_EQ(one.planeStart.plane.normal, two.planeStart.plane.normal);
    EXPECT_EQ(one.planeEnd.plane.normal, two.planeEnd.plane.normal);
    EXPECT_EQ(one.planeStart.objective, two.planeStart.objective);
    EXPECT_EQ(one.region->activeVoxelCount(), two.region->activeVoxelCount());
    EXPECT_EQ(one.capStart->activeVoxelCount(), two.capStart->activeVoxelCount());
    auto acc = two.region->getConstAccessor();
    for (auto it = one.region->cbeginValueOn(); it; ++it) ASSERT_TRUE(acc.isValueOn(it.getCoord()));
}

TEST(Markups, RasAndLpsFilesGiveTheSamePoints) {
    testing_support::TempDir dir;
    const std::string lps = dir.file("p.mrk.json");
    writeSlicerMarkups(lps, {{"start", Vec3d(1, 2, 3)}, {"end", Vec3d(-4, 5, 6)}});
    const auto a = readSlicerMarkups(lps);
    ASSERT_EQ(a.size(), 2u);
    EXPECT_EQ(a[0].lps, Vec3d(1, 2, 3));
    std::ofstream(dir.file("r.mrk.json")) << R"({"markups":[{"type":"Fiducial","coordinateSystem":"RAS",
        "controlPoints":[{"label":"s","position":[-1,-2,3]},{"label":"e","position":[4,-5,6]}]}]})";
    const auto b = readSlicerMarkups(dir.file("r.mrk.json"));
    EXPECT_EQ(b[0].lps, Vec3d(1, 2, 3));
    EXPECT_EQ(b[1].lps, Vec3d(-4, 5, 6));
    std::ofstream(dir.file("one.mrk.json")) << R"({"markups":[{"controlPoints":[{"position":[0,0,0]}]}]})";
    EXPECT_THROW(readSlicerMarkups(dir.file("one.mrk.json")), InvalidInput);
    std::ofstream(dir.file("bad.mrk.json")) << "{not json";
    EXPECT_THROW(readSlicerMarkups(dir.file("bad.mrk.json")), InvalidInput);
}

/// The message of the InvalidInput that reading `path` throws ("" if it reads).
std::string markupsError(const std::string& path) {
    try {
        readSlicerMarkups(path);
    } catch (const InvalidInput& e) {
        return e.what();
    }
    return "";
}

TEST(Markups, ReadAsSlicer5ReadsThem) {
    testing_support::TempDir dir;
    // Slicer 5 writes an unplaced point as "undefined" with an empty position; a point being
    // placed is "preview"; neither is a pick, even with numbers in its position.
    std::ofstream(dir.file("unplaced.mrk.json")) << R"({"markups":[{"type":"Fiducial","coordinateSystem":"LPS",
        "controlPoints":[{"label":"s","position":[1,2,3],"positionStatus":"defined"},
                         {"label":"u","position":"","positionStatus":"undefined"},
                         {"label":"z","position":[0,0,0],"positionStatus":"undefined"},
                         {"label":"p","position":[9,9,9],"positionStatus":"preview"},
                         {"label":"e","position":[4,5,6]}]}]})";
    const auto a = readSlicerMarkups(dir.file("unplaced.mrk.json"));
    ASSERT_EQ(a.size(), 2u);
    EXPECT_EQ(a[0].label, "s");
    EXPECT_EQ(a[1].label, "e");
    EXPECT_EQ(a[1].lps, Vec3d(4, 5, 6));
    // No coordinateSystem: LPS, the schema's default and what Slicer's reader assumes.
    std::ofstream(dir.file("nocs.mrk.json")) << R"({"markups":[{"controlPoints":[{"position":[1,2,3]},{"position":[4,5,6]}]}]})";
    EXPECT_EQ(readSlicerMarkups(dir.file("nocs.mrk.json"))[0].lps, Vec3d(1, 2, 3));
    // Micrometres.
    std::ofstream(dir.file("um.mrk.json")) << R"({"markups":[{"coordinateSystem":"RAS","coordinateUnits":"um",
        "controlPoints":[{"position":[1000,-2000,3500]},{"position":[0,0,-500]}]}]})";
    const auto um = readSlicerMarkups(dir.file("um.mrk.json"));
    EXPECT_NEAR((um[0].lps - Vec3d(-1.0, 2.0, 3.5)).length(), 0.0, 1e-12);
    EXPECT_NEAR((um[1].lps - Vec3d(0.0, 0.0, -0.5)).length(), 0.0, 1e-12);
    std::ofstream(dir.file("inch.mrk.json")) << R"({"markups":[{"coordinateUnits":"inch","controlPoints":[{"position":[1,2,3]},{"position":[4,5,6]}]}]})";
    EXPECT_NE(markupsError(dir.file("inch.mrk.json")).find("coordinateUnits 'inch'"), std::string::npos);
    // Too few placed points: the unplaced ones do not count, and the message says so.
    std::ofstream(dir.file("one.mrk.json")) << R"({"markups":[{"controlPoints":[{"position":[1,2,3]},
        {"position":"","positionStatus":"undefined"}]}]})";
    EXPECT_NE(markupsError(dir.file("one.mrk.json")).find("with a defined position, the largest has 1"), std::string::npos)
        << markupsError(dir.file("one.mrk.json"));
    // A placed point without a position is named.
    std::ofstream(dir.file("broken.mrk.json")) << R"({"markups":[{"controlPoints":[{"position":[1,2,3]},
        {"label":"end","position":"","positionStatus":"defined"}]}]})";
    const std::string broken = markupsError(dir.file("broken.mrk.json"));
    EXPECT_NE(broken.find("control point 2 ('end')"), std::string::npos) << broken;
    EXPECT_NE(broken.find(dir.file("broken.mrk.json")), std::string::npos) << broken;
}

TEST(Markups, SlicerFourFiducialListsAreRead) {
    testing_support::TempDir dir;
    const std::string header = "# Markups fiducial file version = 4.11\n";
    const std::string columns = "# columns = id,x,y,z,ow,ox,oy,oz,vis,sel,lock,label,desc,associatedNodeID\n";
    const std::string rows = "vtkMRMLMarkupsFiducialNode_0,-1,-2,3,0,0,0,1,1,1,0,start,,\n"
                             "vtkMRMLMarkupsFiducialNode_1,4,-5,6,0,0,0,1,1,1,0,end,,\n";
    // RAS when the file does not say (Slicer 4), as numbers (0 = RAS, 1 = LPS) or as words.
    for (const auto& [system, lps] : std::vector<std::pair<std::string, bool>>{
             {"", false}, {"# CoordinateSystem = 0\n", false}, {"# CoordinateSystem = RAS\n", false},
             {"# CoordinateSystem = 1\n", true}, {"# CoordinateSystem = LPS\n", true}}) {
        const std::string path = dir.file("f.fcsv");
        std::ofstream(path) << header << system << columns << rows;
        const auto p = readSlicerMarkups(path);
        ASSERT_EQ(p.size(), 2u) << system;
        EXPECT_EQ(p[0].label, "start");
        EXPECT_EQ(p[0].lps, lps ? Vec3d(-1, -2, 3) : Vec3d(1, 2, 3)) << system;
        EXPECT_EQ(p[1].lps, lps ? Vec3d(4, -5, 6) : Vec3d(-4, 5, 6)) << system;
    }
    // Columns in another order, from the header.
    std::ofstream(dir.file("o.fcsv")) << "# CoordinateSystem = LPS\n# columns = label,z,y,x\nA,3,2,1\nB,6,5,4\n";
    EXPECT_EQ(readSlicerMarkups(dir.file("o.fcsv"))[1].lps, Vec3d(4, 5, 6));
    std::ofstream(dir.file("bad.fcsv")) << "# CoordinateSystem = LPS\n" << columns << "id0,1,2,3\nid1,4,x,6\n";
    EXPECT_THROW(readSlicerMarkups(dir.file("bad.fcsv")), InvalidInput);
}

}  // namespace
