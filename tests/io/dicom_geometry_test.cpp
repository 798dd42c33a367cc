// SPDX-License-Identifier: Apache-2.0
// DICOM series whose slices do not form a regular stack along their normal: gantry tilt (each
// slice shifted in its plane) and slice spacing that changes part-way. They are resampled onto a
// regular stack, and every value is what the real slices give at that point of patient space.
#include "engine/core/errors.h"
#include "engine/io/ct_volume.h"
#include "engine/io/ct_writer.h"
#include "engine/phantom/phantom.h"
#include "tests/support/dicom_tags.h"
#include "tests/support/test_support.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

using namespace engine;
using testing_support::dicomPosition;
using testing_support::setDicomPosition;
using testing_support::TempDir;
namespace fs = std::filesystem;

namespace {

constexpr int kNx = 40, kNy = 36, kNz = 24;

/// The tiny long-bone phantom as a DICOM series (1 mm voxels), and its slices in HU.
struct Series {
    TempDir dir;
    std::string folder;
    std::vector<std::vector<float>> slices;  // by slice index k, as the regular series holds them
    Vec3d row, col, normal;                  // its axes (LPS)
    Series() : folder(dir.file("series")) {
        Phantom phantom(testing_support::presetParams("long-bone", kNx, kNy, kNz, Vec3d(1.0)));
        writeCtVolume(folder, CtFormat::Dicom, phantom);
        auto src = openCtSource(folder, CtLoadParams());
        const auto& d = src->header().geometry.dims;
        EXPECT_EQ(d[0], kNx);
        EXPECT_EQ(d[2], kNz);
        const auto& m = src->header().geometry.direction;
        row = Vec3d(m(0, 0), m(1, 0), m(2, 0));
        col = Vec3d(m(0, 1), m(1, 1), m(2, 1));
        normal = Vec3d(m(0, 2), m(1, 2), m(2, 2));
        for (int k = 0; k < kNz; ++k) {
            slices.emplace_back(std::size_t(kNx * kNy));
            src->readSlice(k, slices.back().data());
        }
    }
    /// The file holding slice k (the writer names them by index) and its ImagePositionPatient.
    std::string file(int k) const { return folder + "/slice_" + std::to_string(k) + ".dcm"; }
};

/// Bilinear value of a slice at pixel position (u, v); air outside it.
double bilinear(const std::vector<float>& s, double u, double v) {
    const auto at = [&](int x, int y) {
        return x < 0 || y < 0 || x >= kNx || y >= kNy ? -1000.0 : double(s[std::size_t(y * kNx + x)]);
    };
    const int x = int(std::floor(u + 1e-9)), y = int(std::floor(v + 1e-9));
    const double tu = std::max(0.0, u - x), tv = std::max(0.0, v - y);
    return (1 - tu) * (1 - tv) * at(x, y) + tu * (1 - tv) * at(x + 1, y) + (1 - tu) * tv * at(x, y + 1) +
           tu * tv * at(x + 1, y + 1);
}

bool hasNote(const CtHeader& h, const std::string& words) {
    for (const auto& n : h.notes)
        if (n.find(words) != std::string::npos) return true;
    return false;
}

}  // namespace

// Gantry tilt: slice k shifted by 0.5 mm × k along its rows. The regular stack keeps the first
// slice's position and the slices' orientation; its value at each point of patient space is the
// real slice there, sampled bilinearly where the stack's column meets it.
TEST(DicomGeometry, AGantryTiltedSeriesIsResampledWhereTheSlicesReallyAre) {
    Series s;
    const Vec3d origin = dicomPosition(s.file(0)), row = s.row;
    std::vector<Vec3d> where(kNz);
    for (int k = 0; k < kNz; ++k) {
        where[std::size_t(k)] = dicomPosition(s.file(k)) + row * (0.5 * k);
        setDicomPosition(s.file(k), where[std::size_t(k)]);
    }
    auto src = openCtSource(s.folder, CtLoadParams());
    const CtHeader& h = src->header();
    EXPECT_TRUE(hasNote(h, "gantry tilt of 26.6")) << (h.notes.empty() ? "" : h.notes.back());
    ASSERT_EQ(h.geometry.dims[2], kNz);
    EXPECT_LT((h.geometry.origin - origin).length(), 1e-6);
    const Vec3d n = s.normal, col = s.col;
    std::vector<float> out(std::size_t(kNx * kNy));
    double worst = 0.0;
    for (int k = 0; k < kNz; ++k) {
        src->readSlice(k, out.data());
        for (int j = 0; j < kNy; ++j)
            for (int i = 0; i < kNx; ++i) {
                const Vec3d p = origin + row * double(i) + col * double(j) + n * double(k);
                // Where p lies in the real slice k (the slice through it along the normal).
                const Vec3d q = p - where[std::size_t(k)];
                const double want = bilinear(s.slices[std::size_t(k)], q.dot(row), q.dot(col));
                worst = std::max(worst, std::abs(double(out[std::size_t(j * kNx + i)]) - want));
            }
    }
    EXPECT_LT(worst, 1e-3) << "HU";
    // The whole load takes it: the grid's voxel (i, j, k) is the stack's.
    const CtGrid::Ptr grid = loadCt(s.folder, CtLoadParams());
    src = openCtSource(s.folder, CtLoadParams());
    for (int k : {0, 7, kNz - 1}) {
        for (int m = 0; m <= k; ++m) src->readSlice(m, out.data());
        auto acc = grid->getConstAccessor();
        for (int j = 0; j < kNy; j += 5)
            for (int i = 0; i < kNx; i += 3) {
                const float want = out[std::size_t(j * kNx + i)];
                EXPECT_NEAR(acc.getValue(Coord(i, j, k)), want < -500.0f ? -1000.0f : want, 1e-3) << i << "," << j << "," << k;
            }
        src = openCtSource(s.folder, CtLoadParams());
    }
}

// Slice spacing that changes part-way (1 mm, then 1.3 mm): the stack is every 1 mm (the finest
// spacing), each of its slices the linear interpolation along the normal of the two real slices
// around it. A gap of a whole number of spacings is still a missing slice (CliBadInput).
TEST(DicomGeometry, ASeriesWhoseSpacingChangesIsInterpolatedBetweenTheRealSlices) {
    Series s;
    const Vec3d origin = dicomPosition(s.file(0));
    std::vector<double> z(kNz);
    for (int k = 0; k < kNz; ++k) {
        z[std::size_t(k)] = k < 12 ? double(k) : 11.0 + 1.3 * (k - 11);
        setDicomPosition(s.file(k), origin + s.normal * z[std::size_t(k)]);
    }
    auto src = openCtSource(s.folder, CtLoadParams());
    const CtHeader& h = src->header();
    EXPECT_TRUE(hasNote(h, "spacing varies from 1 to 1.3 mm")) << (h.notes.empty() ? "" : h.notes.back());
    EXPECT_NEAR(h.geometry.spacing[2], 1.0, 1e-12);
    ASSERT_EQ(h.geometry.dims[2], std::int64_t(std::floor(z.back() + 1e-4)) + 1);
    std::vector<float> out(std::size_t(kNx * kNy));
    double worst = 0.0;
    for (int m = 0; m < int(h.geometry.dims[2]); ++m) {
        src->readSlice(m, out.data());
        int a = 0;
        while (a + 2 < kNz && z[std::size_t(a + 1)] <= m + 1e-9) ++a;
        const double w = (m - z[std::size_t(a)]) / (z[std::size_t(a + 1)] - z[std::size_t(a)]);
        for (std::size_t v = 0; v < out.size(); ++v) {
            const double want = (1 - w) * s.slices[std::size_t(a)][v] + w * s.slices[std::size_t(a + 1)][v];
            worst = std::max(worst, std::abs(double(out[v]) - want));
        }
    }
    EXPECT_LT(worst, 1e-3) << "HU";
    // With --voxel-size the stack is at that spacing (the load then resamples no further along k).
    CtLoadParams coarse;
    coarse.voxelSize = 0.8;
    auto src2 = openCtSource(s.folder, coarse);
    EXPECT_NEAR(src2->header().geometry.spacing[2], 0.8, 1e-12);
}

// A spacing that doubles part-way (1 mm, then 2 mm) is a change of spacing, resampled like any
// other; a lone gap of two spacings among 1 mm gaps stays a missing slice.
TEST(DicomGeometry, ASpacingThatDoublesIsResampledALoneDoubleGapIsAMissingSlice) {
    {
        Series s;
        const Vec3d origin = dicomPosition(s.file(0));
        for (int k = 0; k < kNz; ++k) setDicomPosition(s.file(k), origin + s.normal * (k < 12 ? double(k) : 11.0 + 2.0 * (k - 11)));
        auto src = openCtSource(s.folder, CtLoadParams());
        EXPECT_TRUE(hasNote(src->header(), "spacing varies from 1 to 2 mm"));
        EXPECT_EQ(src->header().geometry.dims[2], 11 + 2 * (kNz - 12) + 1);
    }
    {
        Series s;
        const Vec3d origin = dicomPosition(s.file(0));
        for (int k = 0; k < kNz; ++k) setDicomPosition(s.file(k), origin + s.normal * (k < 12 ? double(k) : double(k + 1)));
        EXPECT_THROW(
            {
                try {
                    openCtSource(s.folder, CtLoadParams());
                } catch (const InvalidInput& e) {
                    EXPECT_NE(std::string(e.what()).find("missing slice"), std::string::npos) << e.what();
                    throw;
                }
            },
            InvalidInput);
    }
}
