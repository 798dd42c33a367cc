// SPDX-License-Identifier: Apache-2.0
// The same bone scanned plainly, with a 15° gantry tilt, and with two slice spacings: R from
// each is within 0.1 mm of the plain scan's R (measured against the phantom's true wall).
#include "engine/io/ct_writer.h"
#include "engine/io/mesh_io.h"
#include "engine/phantom/phantom.h"
#include "tests/support/dicom_tags.h"
#include "tests/support/surface_truth.h"
#include "tests/support/test_support.h"

#include <gdcmReader.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

using namespace engine;
using testing_support::dicomPosition;
using testing_support::readJson;
using testing_support::setDicomTag;
using testing_support::runCtfix;
using testing_support::TempDir;
namespace fs = std::filesystem;

namespace {

constexpr std::int64_t kNx = 64, kNy = 64, kNz = 76;
constexpr double kSpacing = 0.7;

PhantomParams plainParams() {
    PhantomParams p = testing_support::presetParams("long-bone", kNx, kNy, kNz, Vec3d(kSpacing));
    p.noiseHu = 0.0;  // the same values wherever a slice is sampled
    return p;
}

std::string tagOf(const std::string& file, std::uint16_t group, std::uint16_t element) {
    gdcm::Reader r;
    r.SetFileName(file.c_str());
    EXPECT_TRUE(r.Read());
    const gdcm::DataElement& de = r.GetFile().GetDataSet().GetDataElement(gdcm::Tag(group, element));
    const gdcm::ByteValue* bv = de.GetByteValue();
    std::string v = bv ? std::string(bv->GetPointer(), bv->GetLength()) : "";
    while (!v.empty() && (v.back() == '\0' || v.back() == ' ')) v.pop_back();
    return v;
}

/// The plain volume's slice normal (LPS).
Vec3d normalOf(const PhantomParams& p) {
    const Phantom phantom(p);
    const openvdb::math::Mat3d m = phantom.header().geometry.direction;
    return Vec3d(m(0, 2), m(1, 2), m(2, 2));
}
Vec3d rowOf(const PhantomParams& p) {
    const Phantom phantom(p);
    const openvdb::math::Mat3d m = phantom.header().geometry.direction;
    return Vec3d(m(0, 0), m(1, 0), m(2, 0));
}

/// A series whose slice k is the phantom sampled on a plane through `centre(k)` (the slice's
/// centre, LPS), each the first slice of a two-slice phantom, joined into one series (one study,
/// series and frame of reference).
void writeSeries(const std::string& folder, const PhantomParams& plain, const std::vector<Vec3d>& centres) {
    fs::create_directories(folder);
    std::string study, series, frame;
    const Vec3d n = normalOf(plain);
    for (std::size_t k = 0; k < centres.size(); ++k) {
        PhantomParams one = plain;
        one.dims[2] = 2;  // slice 0 lies half a spacing below the centre
        one.volumeCentreMm = centres[k] + n * (0.5 * kSpacing);
        Phantom slice(one);
        const std::string tmp = folder + "/tmp_" + std::to_string(k);
        writeCtVolume(tmp, CtFormat::Dicom, slice);
        const std::string file = folder + "/s" + std::to_string(k) + ".dcm";
        std::string first;
        for (const auto& e : fs::directory_iterator(tmp))
            if (first.empty() || dicomPosition(e.path().string()).dot(n) < dicomPosition(first).dot(n)) first = e.path().string();
        fs::rename(first, file);
        fs::remove_all(tmp);
        if (k == 0) {
            study = tagOf(file, 0x0020, 0x000d);
            series = tagOf(file, 0x0020, 0x000e);
            frame = tagOf(file, 0x0020, 0x0052);
        } else {
            setDicomTag(file, 0x0020, 0x000d, study, gdcm::VR::UI);
            setDicomTag(file, 0x0020, 0x000e, series, gdcm::VR::UI);
            setDicomTag(file, 0x0020, 0x0052, frame, gdcm::VR::UI);
        }
    }
}

/// The plain volume's slice centres: the volume centre, ± half its extent along the normal.
std::vector<Vec3d> plainCentres(const PhantomParams& p) {
    std::vector<Vec3d> c;
    const Vec3d n = normalOf(p);
    for (std::int64_t k = 0; k < p.dims[2]; ++k)
        c.push_back(p.volumeCentreMm + n * ((double(k) - 0.5 * double(p.dims[2] - 1)) * kSpacing));
    return c;
}

struct RResult {
    Mesh mesh;
    testing_support::WallStats stats;
    nlohmann::json report;
};

/// R of `ct` (a series folder with the phantom's description beside it as `<ct>.json`).
RResult extractR(const std::string& ct, const Phantom& truth, const TempDir& dir, const std::string& name) {
    RResult r;
    std::string err;
    const std::string out = dir.file(name);
    EXPECT_EQ(runCtfix("extract" + testing_support::suggestedPipelineArgs(ct) + " -q --no-preview --no-stages" +
                           " --out " + out,
                       nullptr, &err),
              0)
        << err;
    r.report = readJson(out + "/report.json");
    r.mesh = readMesh(out + "/outer_surface.stl");
    r.stats = testing_support::wallStats(r.mesh, truth, kSpacing);
    return r;
}

}  // namespace

TEST(DicomGeometryR, TiltedAndIrregularScansGiveTheRThePlainScanGives) {
    TempDir dir;
    const PhantomParams p = plainParams();
    const Phantom truth(p);
    // The plain scan, as one-slice phantoms joined (so that all three series are made alike),
    // with the phantom's description for the picks.
    const std::vector<Vec3d> plain = plainCentres(p);
    writeSeries(dir.file("plain"), p, plain);
    {
        std::ofstream json(dir.file("plain") + ".json");
        json << truth.describeJson();
    }
    // 15° gantry tilt: slice k shifted by k·Δz·tan 15° along its rows (L).
    std::vector<Vec3d> tilted = plain;
    const double shift = kSpacing * std::tan(15.0 * M_PI / 180.0);
    const Vec3d row = rowOf(p), n = normalOf(p);
    for (std::size_t k = 0; k < tilted.size(); ++k) tilted[k] += row * (shift * (double(k) - 0.5 * (kNz - 1)));
    writeSeries(dir.file("tilted"), p, tilted);
    // Two spacings: 0.7 mm over the lower half, 1.05 mm above (over the same length, fewer slices).
    std::vector<Vec3d> twoSpacings;
    const double half = 0.5 * double(kNz - 1) * kSpacing;
    for (double z = -half; z <= half + 1e-6; z += z < 0.0 ? kSpacing : 1.5 * kSpacing)
        twoSpacings.push_back(p.volumeCentreMm + n * z);
    writeSeries(dir.file("two"), p, twoSpacings);
    for (const char* s : {"tilted", "two"}) fs::copy_file(dir.file("plain") + ".json", dir.file(s) + ".json");

    const RResult a = extractR(dir.file("plain"), truth, dir, "xa");
    const RResult b = extractR(dir.file("tilted"), truth, dir, "xb");
    const RResult c = extractR(dir.file("two"), truth, dir, "xc");
    std::printf("R to the true wall, mean / p99 mm: plain %.3f / %.3f, tilted %.3f / %.3f, two spacings %.3f / %.3f\n",
                a.stats.mean * kSpacing, a.stats.p99 * kSpacing, b.stats.mean * kSpacing, b.stats.p99 * kSpacing,
                c.stats.mean * kSpacing, c.stats.p99 * kSpacing);
    // The plain scan's R is on the wall; the others within 0.1 mm of it (mean and p99).
    EXPECT_LT(a.stats.mean * kSpacing, 0.3) << "mm";
    for (const RResult* r : {&b, &c}) {
        EXPECT_LT(std::abs(r->stats.mean - a.stats.mean) * kSpacing, 0.1) << "mm, mean";
        EXPECT_LT((r->stats.p99 - a.stats.p99) * kSpacing, 0.1) << "mm, p99";
        EXPECT_EQ(r->report["outer_surface"]["components"], 1);
        EXPECT_EQ(r->report["outer_surface"]["boundary_loops"], 2);
        EXPECT_TRUE(r->report["warnings"].empty()) << r->report["warnings"].dump();
    }
    const auto notes = [](const RResult& r) { return r.report["inputs"].value("notes", nlohmann::json::array()).dump(); };
    EXPECT_NE(notes(b).find("gantry tilt of 15.0"), std::string::npos) << notes(b);
    EXPECT_NE(notes(c).find("spacing varies"), std::string::npos) << notes(c);
    EXPECT_EQ(notes(a).find("resampled"), std::string::npos) << notes(a);
}
