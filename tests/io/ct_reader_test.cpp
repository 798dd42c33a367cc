// SPDX-License-Identifier: Apache-2.0
#include "engine/core/errors.h"
#include "engine/core/volume_info.h"
#include "engine/io/ct_volume.h"
#include "engine/io/ct_writer.h"
#include "engine/phantom/phantom.h"
#include "tests/support/test_support.h"

#include <gtest/gtest.h>
#include <nifti/nifti2_io.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>

using namespace engine;
using testing_support::TempDir;

namespace {

PhantomParams smallLongBone(double oblique = 0.0) {
    PhantomParams p = testing_support::presetParams("long-bone", 44, 40, 36, Vec3d(0.9));
    p.obliqueDeg = oblique;
    return p;
}

/// Centroid (LPS) of voxels above `hu`.
Vec3d centroidAbove(const CtGrid& ct, float hu) {
    Vec3d sum(0.0);
    double n = 0;
    for (auto it = ct.cbeginValueOn(); it; ++it)
        if (*it > hu) {
            sum += ct.transform().indexToWorld(it.getCoord());
            n += 1;
        }
    return n > 0 ? sum / n : Vec3d(1e9);
}

/// Largest distance between the LPS positions that two grids give to the volume's corners.
double cornerMismatchMm(const CtGrid& a, const CtGrid& b) {
    const CoordBBox box = volumeIndexBox(a);
    double worst = 0;
    for (int c = 0; c < 8; ++c) {
        const Coord ijk(c & 1 ? box.max().x() : box.min().x(), c & 2 ? box.max().y() : box.min().y(),
                        c & 4 ? box.max().z() : box.min().z());
        worst = std::max(worst, (a.transform().indexToWorld(ijk) - b.transform().indexToWorld(ijk)).length());
    }
    return worst;
}

struct FormatCase {
    const char* name;
    const char* file;
    CtFormat format;
    DicomCompression compression;
};

class ReadersAgree : public ::testing::TestWithParam<FormatCase> {};

TEST_P(ReadersAgree, SamePhantomGivesIdenticalVoxelsAndLandmark) {
    const FormatCase fc = GetParam();
    TempDir dir;
    Phantom phantom(smallLongBone(12.0));
    // Reference: the .vdb written from the same phantom (values rounded to int16 as all formats).
    const std::string vdbPath = dir.file("ref.vdb");
    writeCtVolume(vdbPath, CtFormat::Vdb, phantom);
    const CtGrid::Ptr reference = loadCt(vdbPath);

    CtWriteOptions w;
    w.dicomCompression = fc.compression;
    w.shuffleDicomNames = true;
    const std::string path = dir.file(fc.file);
    writeCtVolume(path, fc.format, phantom, w);
    const CtGrid::Ptr ct = loadCt(path);

    EXPECT_EQ(volumeIndexBox(*ct), volumeIndexBox(*reference));
    EXPECT_EQ(testing_support::countDifferences(*ct, *reference), 0u) << fc.name;
    EXPECT_LT(cornerMismatchMm(*ct, *reference), 1e-4) << fc.name;
    // The bead landmark lands where the phantom put it, in LPS.
    const Vec3d bead = centroidAbove(*ct, 2000.0f);
    EXPECT_LT((bead - phantom.params().beadCentreMm).length(), 0.35 * 0.9) << fc.name;
}

INSTANTIATE_TEST_SUITE_P(
    AllFormats, ReadersAgree,
    ::testing::Values(FormatCase{"nifti", "p.nii", CtFormat::Nifti, DicomCompression::None},
                      FormatCase{"nifti-gz", "p.nii.gz", CtFormat::Nifti, DicomCompression::None},
                      FormatCase{"nrrd", "p.nrrd", CtFormat::Nrrd, DicomCompression::None},
                      FormatCase{"metaimage", "p.mha", CtFormat::MetaImage, DicomCompression::None},
                      FormatCase{"dicom", "dicom", CtFormat::Dicom, DicomCompression::None},
                      FormatCase{"dicom-jpeg-lossless", "dicom-jpeg", CtFormat::Dicom,
                                 DicomCompression::JpegLossless},
                      FormatCase{"dicom-jpeg2000", "dicom-j2k", CtFormat::Dicom,
                                 DicomCompression::Jpeg2000Lossless}),
    [](const ::testing::TestParamInfo<FormatCase>& info) {
        std::string n = info.param.name;
        std::replace(n.begin(), n.end(), '-', '_');
        return n;
    });

TEST(CtReader, TransformMapsIndexToPhantomLps) {
    Phantom phantom(smallLongBone(20.0));
    const CtGrid::Ptr ct = testing_support::loadPhantom(phantom);
    for (const Vec3d ijk : {Vec3d(0, 0, 0), Vec3d(43, 0, 0), Vec3d(5, 39, 35), Vec3d(20, 20, 20)}) {
        const Vec3d expected = phantom.header().geometry.indexToWorld(ijk);
        EXPECT_LT((ct->transform().indexToWorld(ijk) - expected).length(), 1e-9);
    }
}

TEST(CtReader, NiftiRasIsConvertedToLps) {
    TempDir dir;
    Phantom phantom(smallLongBone(15.0));
    const std::string path = dir.file("p.nii");
    writeCtVolume(path, CtFormat::Nifti, phantom);
    // Read the raw header with nifticlib: the sform is RAS = diag(-1,-1,1) LPS.
    nifti_image* nim = nifti_image_read(path.c_str(), 0);
    ASSERT_NE(nim, nullptr);
    const auto& g = phantom.header().geometry;
    for (const Vec3d ijk : {Vec3d(0, 0, 0), Vec3d(10, 3, 7), Vec3d(43, 39, 35)}) {
        const Vec3d lps = g.indexToWorld(ijk);
        for (int r = 0; r < 3; ++r) {
            double ras = nim->sto_xyz.m[r][3];
            for (int c = 0; c < 3; ++c) ras += nim->sto_xyz.m[r][c] * ijk[c];
            EXPECT_NEAR(ras, r < 2 ? -lps[r] : lps[r], 1e-4);
        }
    }
    EXPECT_GT(nim->sform_code, 0);
    EXPECT_GT(nim->qform_code, 0);
    nifti_image_free(nim);
    const CtGrid::Ptr ct = loadCt(path);
    EXPECT_LT((ct->transform().indexToWorld(Vec3d(10, 3, 7)) - g.indexToWorld(Vec3d(10, 3, 7))).length(), 1e-4);
}

TEST(CtReader, QformOnlyNiftiAndLeftHandedOrientation) {
    // A hand-made NIfTI: qform only, with qfac = -1 (left-handed: k runs inferior).
    TempDir dir;
    const std::string path = dir.file("q.nii");
    const int64_t dims[8] = {3, 6, 5, 4, 1, 1, 1, 1};
    nifti_image* nim = nifti_make_new_nim(dims, DT_INT16, 1);
    ASSERT_NE(nim, nullptr);
    nim->dx = nim->pixdim[1] = 0.5;
    nim->dy = nim->pixdim[2] = 0.75;
    nim->dz = nim->pixdim[3] = 2.0;
    nim->sform_code = 0;
    nim->qform_code = NIFTI_XFORM_SCANNER_ANAT;
    nim->quatern_b = nim->quatern_c = nim->quatern_d = 0.0;
    nim->qfac = -1.0;
    nim->qoffset_x = 10.0;
    nim->qoffset_y = 20.0;
    nim->qoffset_z = 30.0;
    nim->qto_xyz = nifti_quatern_to_dmat44(0, 0, 0, 10, 20, 30, 0.5, 0.75, 2.0, -1.0);
    auto* data = static_cast<std::int16_t*>(nim->data);
    for (int v = 0; v < 6 * 5 * 4; ++v) data[v] = std::int16_t(v);
    free(nim->fname);
    free(nim->iname);
    nim->fname = strdup(path.c_str());
    nim->iname = strdup(path.c_str());
    nim->nifti_type = NIFTI_FTYPE_NIFTI1_1;
    nifti_image_write(nim);
    nifti_image_free(nim);

    const CtHeader hdr = readCtHeader(path);
    EXPECT_EQ(hdr.orientationSource, "qform");
    // RAS (10,20,30) → LPS (-10,-20,30); the k axis points to RAS -z = LPS -S.
    EXPECT_NEAR(hdr.geometry.origin[0], -10.0, 1e-6);
    EXPECT_NEAR(hdr.geometry.origin[1], -20.0, 1e-6);
    EXPECT_NEAR(hdr.geometry.origin[2], 30.0, 1e-6);
    EXPECT_NEAR(hdr.geometry.direction(0, 0), -1.0, 1e-6);
    EXPECT_NEAR(hdr.geometry.direction(1, 1), -1.0, 1e-6);
    EXPECT_NEAR(hdr.geometry.direction(2, 2), -1.0, 1e-6);
    CtLoadParams all;
    all.airCutoff = -1e9f;
    const CtGrid::Ptr ct = loadCt(path, all);
    EXPECT_TRUE(isLeftHanded(ct->transform()));
    // Resampled to 0.5 mm: voxel (2, 0, 0) is the stored voxel (2, 0, 0).
    EXPECT_EQ(ct->tree().getValue(Coord(2, 0, 0)), 2.0f);
}

TEST(CtReader, AnisotropicVoxelsAreResampledToCubicKeepingGeometry) {
    PhantomParams p = testing_support::presetParams("long-bone", 40, 36, 20, Vec3d(0.7, 0.7, 1.4));
    Phantom phantom(p);
    CtLoadParams all;
    all.airCutoff = -1e9f;  // keep every voxel, to compare values
    const CtGrid::Ptr ct = testing_support::loadPhantom(phantom, all);
    EXPECT_NEAR(uniformVoxelSize(*ct, "test"), 0.7, 1e-12);
    const CoordBBox box = volumeIndexBox(*ct);
    EXPECT_EQ(box.dim(), Coord(40, 36, 39));  // 19 gaps of 1.4 mm = 38 steps of 0.7 mm
    // Even output slices coincide with input slices and hold the same values; odd ones are the
    // average of their two neighbours (linear interpolation).
    std::vector<float> s0(40 * 36), s1(40 * 36);
    phantom.readSlice(3, s0.data());
    phantom.readSlice(4, s1.data());
    auto acc = ct->getConstAccessor();
    for (int j = 0; j < 36; j += 5)
        for (int i = 0; i < 40; i += 3) {
            EXPECT_EQ(acc.getValue(Coord(i, j, 6)), s0[std::size_t(j * 40 + i)]);
            EXPECT_FLOAT_EQ(acc.getValue(Coord(i, j, 7)), 0.5f * (s0[std::size_t(j * 40 + i)] + s1[std::size_t(j * 40 + i)]));
        }
    // World geometry is unchanged: the same index-0 origin and the same far corner.
    const auto& g = phantom.header().geometry;
    EXPECT_LT((ct->transform().indexToWorld(Vec3d(0, 0, 38)) - g.indexToWorld(Vec3d(0, 0, 19))).length(), 1e-9);
    // The bead is still where the phantom put it.
    EXPECT_LT((centroidAbove(*ct, 2000.0f) - p.beadCentreMm).length(), 0.5);
}

TEST(CtReader, VoxelSizeOptionResamples) {
    Phantom phantom(smallLongBone());
    CtLoadParams params;
    params.voxelSize = 1.8;
    const CtGrid::Ptr ct = testing_support::loadPhantom(phantom, params);
    EXPECT_NEAR(uniformVoxelSize(*ct, "test"), 1.8, 1e-12);
    EXPECT_EQ(volumeIndexBox(*ct).dim(), Coord(22, 20, 18));
    params.voxelSize = -1.0;
    EXPECT_THROW(testing_support::loadPhantom(phantom, params), InvalidInput);
}

TEST(CtReader, AirIsBackgroundNotStored) {
    Phantom phantom(smallLongBone());
    const CtGrid::Ptr ct = testing_support::loadPhantom(phantom);
    const GridMemory m = gridMemory(*ct);
    EXPECT_LT(m.activeVoxels, std::uint64_t(44 * 40 * 36));
    for (auto it = ct->cbeginValueOn(); it; ++it) ASSERT_GE(*it, -500.0f);
    // Bone band keeps bone and a band only: far fewer voxels.
    CtLoadParams band;
    band.boneBandThreshold = testing_support::suggestedThreshold(phantom.params());
    const CtGrid::Ptr banded = testing_support::loadPhantom(phantom, band);
    EXPECT_LT(banded->activeVoxelCount(), ct->activeVoxelCount());
    // Every voxel within the band of a bone voxel is kept with its exact value.
    auto accFull = ct->getConstAccessor();
    auto accBand = banded->getConstAccessor();
    for (auto it = ct->cbeginValueOn(); it; ++it) {
        if (*it < *band.boneBandThreshold) continue;
        for (int d = -3; d <= 3; ++d) {
            const Coord q = it.getCoord().offsetBy(d, 0, 0);
            float v = 0;
            if (accFull.probeValue(q, v)) {
                ASSERT_TRUE(accBand.isValueOn(q));
                ASSERT_EQ(accBand.getValue(q), v);
            }
        }
    }
}

TEST(CtReader, ThreadCountDoesNotChangeTheGrid) {
    PhantomParams p = testing_support::presetParams("long-bone", 40, 36, 20, Vec3d(0.7, 0.7, 1.4));
    Phantom phantom(p);
    CtGrid::Ptr one, two;
    {
        testing_support::ThreadLimit limit(1);
        one = testing_support::loadPhantom(phantom);
    }
    {
        testing_support::ThreadLimit limit(2);
        two = testing_support::loadPhantom(phantom);
    }
    EXPECT_EQ(testing_support::countDifferences(*one, *two), 0u);
}

TEST(CtReader, MissingFileAndUnknownFormatAreClear) {
    TempDir dir;
    try {
        loadCt(dir.file("nope.nii"));
        FAIL();
    } catch (const IoError& e) {
        EXPECT_NE(std::string(e.what()).find("nope.nii"), std::string::npos);
    }
    std::ofstream(dir.file("junk.bin")) << "this is not a CT";
    try {
        loadCt(dir.file("junk.bin"));
        FAIL();
    } catch (const InvalidInput& e) {
        EXPECT_NE(std::string(e.what()).find("unrecognised CT format"), std::string::npos);
    }
}

TEST(CtReader, AbsurdHeaderIsRefusedBeforeAllocating) {
    TempDir dir;
    const std::string path = dir.file("huge.nii");
    Phantom phantom(smallLongBone());
    writeCtVolume(path, CtFormat::Nifti, phantom);
    // Patch dim[1..3] (int16 at offsets 42, 44, 46) to 30000 each: 2.7e13 voxels.
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    const std::int16_t big = 30000;
    for (int off : {42, 44, 46}) {
        f.seekp(off);
        f.write(reinterpret_cast<const char*>(&big), 2);
    }
    f.close();
    try {
        loadCt(path);
        FAIL();
    } catch (const std::exception& e) {
        const std::string what = e.what();
        EXPECT_TRUE(what.find("huge.nii") != std::string::npos) << what;
    }
}

}  // namespace
