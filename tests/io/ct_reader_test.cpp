// SPDX-License-Identifier: Apache-2.0
#include "engine/core/errors.h"
#include "engine/core/volume_info.h"
#include "engine/io/ct_volume.h"
#include "engine/io/ct_writer.h"
#include "engine/io/detail/readers.h"
#include "engine/phantom/phantom.h"
#include "tests/support/test_support.h"

#include <gtest/gtest.h>
#include <nifti/nifti2_io.h>
#include <nlohmann/json.hpp>
#include <zlib.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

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

// ---------------------------------------------------------------------------------------------
// MetaImage: our own reader (engine/io/metaimage_io.cpp) on files written by ITK and by hand.

/// Stored value of voxel `v` (linear index) for a MetaImage element type: distinct, exact in
/// float, and within the type's range.
double mhaValue(const std::string& type, std::size_t v) {
    if (type == "MET_UCHAR") return double(v % 251);
    if (type == "MET_CHAR") return double(v % 251) - 125.0;
    if (type == "MET_USHORT" || type == "MET_UINT") return double(v * 3);
    if (type == "MET_SHORT" || type == "MET_INT") return double(v * 3) - 1000.0;
    if (type == "MET_FLOAT") return double(v) * 0.25 - 100.0;
    return double(v) * 0.125 - 7.5;  // MET_DOUBLE
}

template <typename T>
void appendValue(std::string& out, double value, bool msb) {
    const T t = T(value);
    char b[sizeof(T)];
    std::memcpy(b, &t, sizeof(T));
    if (msb) std::reverse(b, b + sizeof(T));  // the test machine is little-endian (x86-64)
    out.append(b, sizeof(T));
}

/// The voxel bytes of a volume of `count` voxels of `type` (mhaValue), in either byte order.
std::string mhaVoxelBytes(const std::string& type, std::size_t count, bool msb) {
    std::string out;
    for (std::size_t v = 0; v < count; ++v) {
        const double x = mhaValue(type, v);
        if (type == "MET_UCHAR") appendValue<std::uint8_t>(out, x, msb);
        else if (type == "MET_CHAR") appendValue<std::int8_t>(out, x, msb);
        else if (type == "MET_USHORT") appendValue<std::uint16_t>(out, x, msb);
        else if (type == "MET_SHORT") appendValue<std::int16_t>(out, x, msb);
        else if (type == "MET_UINT") appendValue<std::uint32_t>(out, x, msb);
        else if (type == "MET_INT") appendValue<std::int32_t>(out, x, msb);
        else if (type == "MET_FLOAT") appendValue<float>(out, x, msb);
        else appendValue<double>(out, x, msb);
    }
    return out;
}

/// Our stored type name for a MetaImage element type.
const char* storedTypeName(const std::string& type) {
    if (type == "MET_UCHAR") return "uint8";
    if (type == "MET_CHAR") return "int8";
    if (type == "MET_USHORT") return "uint16";
    if (type == "MET_SHORT") return "int16";
    if (type == "MET_UINT") return "uint32";
    if (type == "MET_INT") return "int32";
    if (type == "MET_FLOAT") return "float32";
    return "float64";
}

enum class Compression { None, Zlib, Gzip };

std::string compressBytes(const std::string& raw, Compression c) {
    z_stream z{};
    // windowBits 15: a zlib stream as MetaIO writes it; 15 + 16: a gzip stream.
    EXPECT_EQ(deflateInit2(&z, 6, Z_DEFLATED, c == Compression::Gzip ? 31 : 15, 8, Z_DEFAULT_STRATEGY), Z_OK);
    std::string out(deflateBound(&z, uLong(raw.size())) + 64, '\0');
    z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(raw.data()));
    z.avail_in = uInt(raw.size());
    z.next_out = reinterpret_cast<Bytef*>(&out[0]);
    z.avail_out = uInt(out.size());
    EXPECT_EQ(deflate(&z, Z_FINISH), Z_STREAM_END);
    out.resize(z.total_out);
    deflateEnd(&z);
    return out;
}

void writeBytes(const std::string& path, const std::string& bytes) {
    std::ofstream(path, std::ios::binary | std::ios::trunc).write(bytes.data(), std::streamsize(bytes.size()));
}

std::string joinLines(const std::vector<std::string>& lines, const std::string& eol = "\n") {
    std::string s;
    for (const std::string& l : lines) s += l + eol;
    return s;
}

/// Every slice of `path` through openCtSource, in order.
std::vector<float> readAllSlices(const std::string& path) {
    auto src = openCtSource(path, {});
    const auto& d = src->header().geometry.dims;
    std::vector<float> all(std::size_t(d[0] * d[1] * d[2]));
    for (std::int64_t k = 0; k < d[2]; ++k) src->readSlice(k, all.data() + std::size_t(k * d[0] * d[1]));
    return all;
}

/// The message of the InvalidInput or IoError that `f` throws ("" and a failure if none).
template <typename F>
std::string refusal(F&& f) {
    try {
        f();
    } catch (const InvalidInput& e) {
        return e.what();
    } catch (const IoError& e) {
        return e.what();
    }
    ADD_FAILURE() << "no InvalidInput or IoError was thrown";
    return "";
}

TEST(CtReader, MetaImageWrittenByItkReadsBackVoxelIdenticalWithItsGeometry) {
    TempDir dir;
    Phantom phantom(smallLongBone(20.0));
    const std::string path = dir.file("itk.mha");
    writeCtVolume(path, CtFormat::MetaImage, phantom);
    const std::string bytes = testing_support::readBytes(path);
    ASSERT_NE(bytes.find("CompressedData = True"), std::string::npos) << "ITK's writer compresses";
    ASSERT_NE(bytes.find("ElementDataFile = LOCAL"), std::string::npos);

    // ITK's writer puts the direction of axis a in row a of TransformMatrix (row-major).
    const auto& g = phantom.header().geometry;
    const std::size_t tm = bytes.find("TransformMatrix = ");
    ASSERT_NE(tm, std::string::npos);
    std::istringstream row(bytes.substr(tm + 18, bytes.find('\n', tm) - tm - 18));
    for (int a = 0; a < 3; ++a)
        for (int r = 0; r < 3; ++r) {
            double m = 0;
            ASSERT_TRUE(row >> m);
            EXPECT_NEAR(m, g.direction(r, a), 1e-6) << "row " << a << " column " << r;
        }
    ASSERT_GT(std::abs(g.direction(1, 2) - g.direction(2, 1)), 0.5) << "the test needs a non-symmetric direction";

    const CtHeader hdr = readCtHeader(path);
    EXPECT_EQ(hdr.format, CtFormat::MetaImage);
    EXPECT_EQ(hdr.storedType, "int16");
    EXPECT_EQ(hdr.orientationSource, "TransformMatrix");
    for (int a = 0; a < 3; ++a) {  // ITK writes 17 significant digits: the doubles round-trip
        EXPECT_EQ(hdr.geometry.dims[a], g.dims[a]);
        EXPECT_DOUBLE_EQ(hdr.geometry.spacing[a], g.spacing[a]);
        EXPECT_DOUBLE_EQ(hdr.geometry.origin[a], g.origin[a]);
        for (int r = 0; r < 3; ++r) EXPECT_DOUBLE_EQ(hdr.geometry.direction(r, a), g.direction(r, a));
    }

    // Voxels: the phantom's values rounded to int16, slice by slice; then out of order (the
    // stream restarts) and the same slice twice.
    auto src = openCtSource(path, {});
    const std::int64_t plane = g.dims[0] * g.dims[1];
    std::vector<float> got(static_cast<std::size_t>(plane)), want(static_cast<std::size_t>(plane));
    const auto expectSlice = [&](std::int64_t k) {
        src->readSlice(k, got.data());
        phantom.readSlice(k, want.data());
        std::size_t diff = 0;
        for (std::int64_t v = 0; v < plane; ++v)
            if (got[std::size_t(v)] != float(detail::huToInt16(want[std::size_t(v)]))) ++diff;
        EXPECT_EQ(diff, 0u) << "slice " << k;
    };
    for (std::int64_t k = 0; k < g.dims[2]; ++k) expectSlice(k);
    for (std::int64_t k : {std::int64_t(7), std::int64_t(2), std::int64_t(2), g.dims[2] - 1, std::int64_t(0)})
        expectSlice(k);
}

struct MhaCase {
    const char* name;
    const char* type;
    bool msb;
    Compression compression;
    bool detached;        ///< .mhd + data file in a subfolder
    bool compressedSize;  ///< write CompressedDataSize
};

void PrintTo(const MhaCase& c, std::ostream* os) { *os << c.name; }

class CtReaderMetaImage : public ::testing::TestWithParam<MhaCase> {};

TEST_P(CtReaderMetaImage, HandWrittenFileReadsBackExactly) {
    const MhaCase c = GetParam();
    const int nx = 7, ny = 5, nz = 37;  // more slices than one raw slab (16)
    const std::size_t count = std::size_t(nx * ny * nz);
    TempDir dir;
    std::string data = mhaVoxelBytes(c.type, count, c.msb);
    if (c.compression != Compression::None) data = compressBytes(data, c.compression);
    std::vector<std::string> lines = {
        "ObjectType = Image",
        "NDims = 3",
        "BinaryData = true",  // values are case-insensitive
        std::string("BinaryDataByteOrderMSB = ") + (c.msb ? "True" : "False"),
        std::string("CompressedData = ") + (c.compression != Compression::None ? "True" : "False"),
        "TransformMatrix = 1 0 0 0 1 0 0 -0 1",
        "Position = 10 -20 30.5",  // a synonym of Offset
        "CenterOaRtftoion = 0 0 0",  // unknown fields (the one that crashed MetaIO) are ignored
        "CenterOfRotation = 0 0 0",
        "AnatomicalOrientation = RAI",
        "Comment = hand-written test volume",
        "ElementSpacing = 0.5 0.75 1.25",
        "DimSize = 7 5 37",
        std::string("ElementType = ") + c.type,
    };
    if (c.compressedSize) lines.insert(lines.begin() + 5, "CompressedDataSize = " + std::to_string(data.size()));
    std::string path;
    if (c.detached) {
        std::filesystem::create_directories(dir.file("data"));
        writeBytes(dir.file("data/v.raw"), data);
        lines.push_back("ElementDataFile = data/v.raw");  // relative to the header's folder
        path = dir.file("v.mhd");
        writeBytes(path, joinLines(lines, "\r\n"));  // CRLF line ends
    } else {
        lines.push_back("ElementDataFile = LOCAL");
        path = dir.file("v.mha");
        writeBytes(path, joinLines(lines) + data);
    }

    const CtHeader hdr = readCtHeader(path);
    const char* expectedType = storedTypeName(c.type);
    EXPECT_EQ(hdr.storedType, expectedType);
    EXPECT_EQ(hdr.geometry.dims[0], nx);
    EXPECT_EQ(hdr.geometry.dims[1], ny);
    EXPECT_EQ(hdr.geometry.dims[2], nz);
    EXPECT_EQ(hdr.geometry.spacing, Vec3d(0.5, 0.75, 1.25));
    EXPECT_EQ(hdr.geometry.origin, Vec3d(10, -20, 30.5));
    EXPECT_EQ(hdr.geometry.direction, openvdb::Mat3d::identity());

    const std::vector<float> all = readAllSlices(path);
    std::size_t diff = 0;
    for (std::size_t v = 0; v < count; ++v)
        if (all[v] != float(mhaValue(c.type, v))) ++diff;
    EXPECT_EQ(diff, 0u) << c.name;
}

INSTANTIATE_TEST_SUITE_P(
    Variants, CtReaderMetaImage,
    ::testing::Values(MhaCase{"raw_int16", "MET_SHORT", false, Compression::None, false, false},
                      MhaCase{"raw_int16_msb", "MET_SHORT", true, Compression::None, false, false},
                      MhaCase{"raw_uint8", "MET_UCHAR", false, Compression::None, false, false},
                      MhaCase{"raw_int8", "MET_CHAR", false, Compression::None, false, false},
                      MhaCase{"raw_uint16_msb", "MET_USHORT", true, Compression::None, false, false},
                      MhaCase{"raw_uint32", "MET_UINT", false, Compression::None, false, false},
                      MhaCase{"raw_int32_msb", "MET_INT", true, Compression::None, false, false},
                      MhaCase{"raw_float32", "MET_FLOAT", false, Compression::None, false, false},
                      MhaCase{"raw_float32_msb", "MET_FLOAT", true, Compression::None, false, false},
                      MhaCase{"raw_float64_msb", "MET_DOUBLE", true, Compression::None, false, false},
                      MhaCase{"detached_raw_int16", "MET_SHORT", false, Compression::None, true, false},
                      MhaCase{"detached_raw_float32_msb", "MET_FLOAT", true, Compression::None, true, false},
                      MhaCase{"zlib_int16_with_size", "MET_SHORT", false, Compression::Zlib, false, true},
                      MhaCase{"zlib_float64_msb_no_size", "MET_DOUBLE", true, Compression::Zlib, false, false},
                      MhaCase{"gzip_int16", "MET_SHORT", false, Compression::Gzip, false, true},
                      MhaCase{"detached_zlib_uint16", "MET_USHORT", false, Compression::Zlib, true, true}),
    [](const ::testing::TestParamInfo<MhaCase>& info) { return std::string(info.param.name); });

TEST(CtReader, MetaImageTransformMatrixRowsAreAxisDirections) {
    // Rows of TransformMatrix: axis i points to P, j to I (-S), k to R (-L). Not symmetric, so a
    // transposed reading would put the axes elsewhere. (ITK's MetaImageIO reads this file with
    // the same axis directions: checked once by hand with itk::MetaImageIO::GetDirection.)
    TempDir dir;
    const std::string path = dir.file("tm.mha");
    const int n = 6;
    writeBytes(path, joinLines({"ObjectType = Image", "NDims = 3", "DimSize = 6 6 6", "ElementType = MET_SHORT",
                                "ElementSpacing = 0.8 0.8 0.8", "Offset = 10 -20 30.5",
                                "TransformMatrix = 0 1 0 0 0 -1 -1 0 0", "ElementDataFile = LOCAL"}) +
                         mhaVoxelBytes("MET_SHORT", n * n * n, false));
    const CtHeader hdr = readCtHeader(path);
    const openvdb::Mat3d& d = hdr.geometry.direction;
    EXPECT_EQ(Vec3d(d(0, 0), d(1, 0), d(2, 0)), Vec3d(0, 1, 0));
    EXPECT_EQ(Vec3d(d(0, 1), d(1, 1), d(2, 1)), Vec3d(0, 0, -1));
    EXPECT_EQ(Vec3d(d(0, 2), d(1, 2), d(2, 2)), Vec3d(-1, 0, 0));
    // In the grid: voxel (i, j, k) holds the stored value at i + 6 j + 36 k and sits at
    // origin + 0.8 (i P - j S - k L).
    CtLoadParams all;
    all.airCutoff = -1e9f;
    const CtGrid::Ptr ct = loadCt(path, all);
    auto acc = ct->getConstAccessor();
    for (const Coord ijk : {Coord(0, 0, 0), Coord(5, 0, 0), Coord(1, 4, 2), Coord(5, 5, 5)}) {
        EXPECT_EQ(acc.getValue(ijk), float(mhaValue("MET_SHORT", std::size_t(ijk.x() + n * ijk.y() + n * n * ijk.z()))));
        const Vec3d world = ct->transform().indexToWorld(ijk);
        const Vec3d expected = Vec3d(10, -20, 30.5) + 0.8 * Vec3d(-ijk.z(), ijk.x(), -ijk.y());
        EXPECT_LT((world - expected).length(), 1e-9) << ijk;
    }
}

TEST(CtReader, MetaImageVariantsOfLayout) {
    TempDir dir;
    const std::string voxels = mhaVoxelBytes("MET_SHORT", 7 * 5 * 3, false);
    const std::vector<std::string> common = {"NDims = 3", "DimSize = 7 5 3", "ElementType = MET_SHORT"};
    const auto expectValues = [&](const std::string& path, std::size_t count) {
        const std::vector<float> all = readAllSlices(path);
        ASSERT_EQ(all.size(), count);
        for (std::size_t v = 0; v < count; ++v) ASSERT_EQ(all[v], float(mhaValue("MET_SHORT", v))) << path << " " << v;
    };
    {  // HeaderSize = -1: the data is the end of a detached file
        writeBytes(dir.file("tail.raw"), std::string(100, 'x') + voxels);
        std::vector<std::string> lines = common;
        lines.insert(lines.end(), {"HeaderSize = -1", "ElementDataFile = tail.raw"});
        writeBytes(dir.file("tail.mhd"), joinLines(lines));
        expectValues(dir.file("tail.mhd"), 7 * 5 * 3);
    }
    {  // ElementSize when there is no ElementSpacing; an absolute data file name
        writeBytes(dir.file("abs.raw"), voxels);
        std::vector<std::string> lines = common;
        lines.insert(lines.end(), {"ElementSize = 0.6 0.6 2", "ElementDataFile = " + dir.file("abs.raw")});
        writeBytes(dir.file("abs.mhd"), joinLines(lines));
        EXPECT_EQ(readCtHeader(dir.file("abs.mhd")).geometry.spacing, Vec3d(0.6, 0.6, 2.0));
        expectValues(dir.file("abs.mhd"), 7 * 5 * 3);
    }
    {  // 2-D: one slice
        writeBytes(dir.file("flat.mha"), joinLines({"NDims = 2", "DimSize = 7 5", "ElementType = MET_SHORT",
                                                    "ElementSpacing = 0.5 0.5", "Offset = 1 2",
                                                    "TransformMatrix = 0 1 1 0", "ElementDataFile = LOCAL"}) +
                                             voxels.substr(0, 7 * 5 * 2));
        const CtHeader hdr = readCtHeader(dir.file("flat.mha"));
        EXPECT_EQ(hdr.geometry.dims[2], 1);
        EXPECT_EQ(hdr.geometry.origin, Vec3d(1, 2, 0));
        EXPECT_EQ(hdr.geometry.direction(1, 0), 1.0);
        EXPECT_EQ(hdr.geometry.direction(0, 1), 1.0);
        EXPECT_EQ(hdr.geometry.direction(2, 2), 1.0);
        expectValues(dir.file("flat.mha"), 7 * 5);
    }
}

struct BadMha {
    const char* name;
    std::vector<std::string> lines;  ///< header lines (ElementDataFile included when present)
    std::string message;             ///< part of the expected message
};

TEST(CtReader, MetaImageBadHeadersAreRefusedWithTheirReason) {
    TempDir dir;
    const std::string voxels = mhaVoxelBytes("MET_SHORT", 6 * 6 * 6, false);
    const std::string ok = "DimSize = 6 6 6";
    const std::vector<BadMha> cases = {
        {"no_dimsize", {"NDims = 3", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "MetaImage header has no DimSize field (required)"},
        {"no_ndims", {ok, "ElementType = MET_SHORT", "ElementDataFile = LOCAL"}, "no NDims field"},
        {"no_elementtype", {"NDims = 3", ok, "ElementDataFile = LOCAL"}, "no ElementType field"},
        {"lowercase_key", {"ndims = 3", ok, "ElementType = MET_SHORT", "ElementDataFile = LOCAL"}, "no NDims field"},
        {"no_elementdatafile", {"NDims = 3", ok, "ElementType = MET_SHORT"},
         "not a MetaImage header (no ElementDataFile line in its first 64 KiB)"},
        {"local_not_last", {"NDims = 3", "ElementDataFile = LOCAL", ok, "ElementType = MET_SHORT"},
         "ElementDataFile = LOCAL must be the header's last field"},
        {"detached_not_last", {"NDims = 3", ok, "ElementDataFile = x.raw", "ElementType = MET_SHORT"},
         "follows ElementDataFile, which must be the header's last field"},
        {"unknown_elementtype", {"NDims = 3", ok, "ElementType = MET_LONG_LONG", "ElementDataFile = LOCAL"},
         "ElementType 'MET_LONG_LONG' is not supported"},
        {"dimsize_count", {"NDims = 3", "DimSize = 6 6", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "DimSize must have 3 values (NDims = 3)"},
        {"dimsize_negative", {"NDims = 3", "DimSize = 6 -6 6", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "DimSize must be positive whole numbers"},
        {"dimsize_absurd", {"NDims = 3", "DimSize = 6 3000000000 6", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "is absurd"},
        {"dimsize_overflow",
         {"NDims = 3", "DimSize = 2147483647 2147483647 2147483647", "ElementType = MET_DOUBLE", "ElementDataFile = LOCAL"},
         "more than 2^62 bytes"},
        {"ndims_4", {"NDims = 4", "DimSize = 6 6 6 1", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "NDims must be 2 or 3"},
        {"ndims_negative", {"NDims = -3", ok, "ElementType = MET_SHORT", "ElementDataFile = LOCAL"}, "NDims must be 2 or 3"},
        {"nan_spacing", {"NDims = 3", ok, "ElementSpacing = 1 nan 1", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "ElementSpacing must be finite numbers"},
        {"inf_offset", {"NDims = 3", ok, "Offset = 0 0 inf", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "Offset must be finite numbers"},
        {"matrix_count", {"NDims = 3", ok, "TransformMatrix = 1 0 0 1", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "TransformMatrix must have 9 values"},
        {"matrix_sheared",
         {"NDims = 3", ok, "TransformMatrix = 1 0 0 1 1 0 0 0 1", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "not orthonormal"},
        {"channels", {"NDims = 3", ok, "ElementNumberOfChannels = 3", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "has 3 components per voxel"},
        {"ascii", {"NDims = 3", ok, "BinaryData = False", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "BinaryData = False"},
        {"bad_bool", {"NDims = 3", ok, "CompressedData = maybe", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "CompressedData must be True or False"},
        {"object_type", {"ObjectType = Transform", "NDims = 3", ok, "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "expected Image"},
        {"list", {"NDims = 3", ok, "ElementType = MET_SHORT", "ElementDataFile = LIST"}, "LIST (one file per slice)"},
        {"pattern", {"NDims = 3", ok, "ElementType = MET_SHORT", "ElementDataFile = slice%03d.raw 1 6 1"},
         "printf-style file pattern"},
        {"header_size", {"NDims = 3", ok, "HeaderSize = 12", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "HeaderSize = 12 is not supported"},
        {"header_size_local", {"NDims = 3", ok, "HeaderSize = -1", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "detached data files only"},
        {"contradiction", {"NDims = 3", ok, "Offset = 0 0 0", "Origin = 1 1 1", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "line 4 gives Origin = '1 1 1', but line 3 gave Offset = '0 0 0'"},
        {"not_key_value", {"NDims = 3", "DimSize 6 6 6", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "line 2 is not 'Key = Value'"},
        {"bad_name", {"NDims = 3", "Dim Size = 6 6 6", "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "which is not a field name"},
        {"control", {"NDims = 3", std::string("DimSize = 6 6 6\x01"), "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "line 2 holds control characters"},
        {"long_line", {"NDims = 3", "Comment = " + std::string(5000, 'a'), ok, "ElementType = MET_SHORT", "ElementDataFile = LOCAL"},
         "line 2 is longer than 4096 characters"},
    };
    for (const BadMha& c : cases) {
        const std::string path = dir.file(std::string(c.name) + ".mha");
        const bool local = c.lines.back() == "ElementDataFile = LOCAL";
        writeBytes(path, joinLines(c.lines) + (local ? voxels : ""));
        const std::string what = refusal([&] { loadCt(path); });
        EXPECT_NE(what.find(path), std::string::npos) << c.name << ": " << what;
        EXPECT_NE(what.find(c.message), std::string::npos) << c.name << ": " << what;
    }
    // Far more than 64 KiB of header lines without ElementDataFile.
    std::string longHeader = "NDims = 3\n";
    while (longHeader.size() < 70000) longHeader += "Comment = padding padding padding\n";
    writeBytes(dir.file("endless.mha"), longHeader + "ElementDataFile = LOCAL\n" + voxels);
    EXPECT_NE(refusal([&] { loadCt(dir.file("endless.mha")); }).find("no ElementDataFile line in its first 64 KiB"),
              std::string::npos);
}

TEST(CtReader, MetaImageShortOrCorruptVoxelDataIsRefused) {
    TempDir dir;
    const std::string raw = mhaVoxelBytes("MET_SHORT", 6 * 6 * 6, false);
    const std::string zlib = compressBytes(raw, Compression::Zlib);
    const auto header = [](const std::vector<std::string>& extra, const std::string& dataFile) {
        std::vector<std::string> lines = {"NDims = 3", "DimSize = 6 6 6", "ElementType = MET_SHORT"};
        lines.insert(lines.end(), extra.begin(), extra.end());
        lines.push_back("ElementDataFile = " + dataFile);
        return joinLines(lines);
    };
    const auto expectRefused = [&](const std::string& name, const std::string& bytes, const std::string& part,
                                   bool atHeader) {
        const std::string path = dir.file(name);
        writeBytes(path, bytes);
        if (atHeader) {  // refused before any voxel is read
            const std::string what = refusal([&] { readCtHeader(path); });
            EXPECT_NE(what.find(part), std::string::npos) << name << ": " << what;
            EXPECT_NE(what.find(name), std::string::npos) << name << ": " << what;
        } else {
            EXPECT_NO_THROW(readCtHeader(path)) << name;
            const std::string what = refusal([&] { loadCt(path); });
            EXPECT_NE(what.find(part), std::string::npos) << name << ": " << what;
            EXPECT_NE(what.find(name), std::string::npos) << name << ": " << what;
        }
    };
    expectRefused("short_raw.mha", header({}, "LOCAL") + raw.substr(0, raw.size() - 1),
                  "truncated: the header describes 432 bytes of voxel data, the file has 431 bytes after the header", true);
    writeBytes(dir.file("short.raw"), raw.substr(0, 100));
    expectRefused("short_detached.mhd", header({}, "short.raw"),
                  "truncated: the header describes 432 bytes of voxel data, the file has 100 bytes", true);
    expectRefused("missing_data.mhd", header({}, "nowhere.raw"), "cannot open the MetaImage data file", true);
    const std::string sized = "CompressedDataSize = " + std::to_string(zlib.size());
    expectRefused("short_zlib_sized.mha",
                  header({"CompressedData = True", sized}, "LOCAL") + zlib.substr(0, zlib.size() - 10),
                  "compressed bytes of voxel data", true);
    expectRefused("short_zlib.mha", header({"CompressedData = True"}, "LOCAL") + zlib.substr(0, zlib.size() / 2),
                  "cannot read voxel data (truncated or corrupt)", false);
    expectRefused("no_checksum.mha", header({"CompressedData = True"}, "LOCAL") + zlib.substr(0, zlib.size() - 2),
                  "cannot read voxel data (truncated or corrupt)", false);
    expectRefused("garbage_zlib.mha", header({"CompressedData = True", sized}, "LOCAL") + std::string(zlib.size(), '\x5a'),
                  "cannot read voxel data (truncated or corrupt)", false);
    std::string flipped = zlib;
    flipped[flipped.size() / 2] = char(flipped[flipped.size() / 2] ^ 0x10);
    expectRefused("flipped_zlib.mha", header({"CompressedData = True", sized}, "LOCAL") + flipped,
                  "cannot read voxel data (truncated or corrupt)", false);
    // A stream that ends before the volume does (a shorter volume compressed).
    expectRefused("early_end.mha",
                  header({"CompressedData = True"}, "LOCAL") + compressBytes(raw.substr(0, 300), Compression::Zlib),
                  "the compressed stream ends in slice 4 of 6", false);
    // Far too few compressed bytes for the volume: refused before inflating.
    expectRefused("tiny_zlib.mha",
                  joinLines({"NDims = 3", "DimSize = 512 512 512", "ElementType = MET_SHORT", "CompressedData = True",
                             "ElementDataFile = LOCAL"}) + zlib,
                  "compressed bytes cannot hold the", true);
}

// What a fuzz target checks (tests/fuzz), in the release suite: every file of its corpus is read
// or refused with InvalidInput / IoError. Returns how many were read.
int readOrRefuseCorpus(const std::string& target, const std::string& inputName, int& files) {
    const std::filesystem::path corpus =
        std::filesystem::path(__FILE__).parent_path().parent_path() / "fuzz" / "corpus" / target;
    EXPECT_TRUE(std::filesystem::is_directory(corpus)) << corpus;
    TempDir dir;
    int read = 0;
    files = 0;
    for (const auto& entry : std::filesystem::directory_iterator(corpus)) {
        const std::string path = dir.file(inputName);
        std::filesystem::copy_file(entry.path(), path, std::filesystem::copy_options::overwrite_existing);
        CtLoadParams params;
        params.maxDenseBytes = std::uint64_t(16) << 20;  // as in the fuzz harness
        ++files;
        try {
            loadCt(path, params);
            ++read;
        } catch (const InvalidInput&) {
        } catch (const IoError&) {
        } catch (const std::exception& e) {
            ADD_FAILURE() << entry.path() << ": " << e.what();
        }
    }
    return read;
}

TEST(CtReader, MetaImageFuzzCorpusIsReadOrRefusedCleanly) {
    // Including the input on which ITK's MetaIO corrupted its heap (regression-metaio-bad-free).
    int files = 0;
    const int read = readOrRefuseCorpus("metaimage", "input.mha", files);
    EXPECT_GE(files, 4);
    EXPECT_GE(read, 1) << "small.mha is a valid file";
}

TEST(CtReader, VdbFuzzCorpusIsReadOrRefusedCleanly) {
    int files = 0;
    const int read = readOrRefuseCorpus("vdb", "input.vdb", files);
    EXPECT_GE(files, 3);
    EXPECT_GE(read, 1) << "the seed .vdb is a valid file";
}

TEST(CtReader, AVdbWhoseSizeFieldClaimsGigabytesIsRefusedWithoutAllocatingThem) {
    // A 3 KB file whose damaged length fields made OpenVDB allocate (and zero) 2.2 GB before it
    // failed (found by fuzz_vdb). Now the read runs under an AllocationCap sized to the file.
    const std::filesystem::path file = std::filesystem::path(__FILE__).parent_path().parent_path() / "fuzz" /
                                       "corpus" / "vdb" / "regression-huge-length-field";
    TempDir dir;
    const std::string path = dir.file("damaged.vdb");
    std::filesystem::copy_file(file, path);
    try {
        loadCt(path, CtLoadParams{});
        FAIL() << "a damaged file was read";
    } catch (const IoError& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find("damaged.vdb"), std::string::npos) << what;
        EXPECT_NE(what.find("damaged file: it asks for"), std::string::npos) << what;
    }
}

}  // namespace

namespace {
template <typename T>
void expectStoredToHuIsTheDoubleRule(const char* type, double slope, double intercept) {
    std::vector<T> raw(200000);  // more than one chunk of the parallel conversion
    std::uint32_t state = 12345;
    for (auto& r : raw) {
        state = state * 1664525u + 1013904223u;
        r = T(state >> 8);
    }
    raw[0] = std::numeric_limits<T>::lowest();
    raw[1] = std::numeric_limits<T>::max();
    std::vector<float> out(raw.size());
    engine::detail::storedToHu(raw.data(), type, std::int64_t(raw.size()), slope, intercept, out.data(), "test");
    for (std::size_t v = 0; v < raw.size(); ++v) {
        const float want = float(double(raw[v]) * slope + intercept);
        ASSERT_EQ(std::memcmp(&out[v], &want, sizeof want), 0)
            << type << " slope " << slope << " intercept " << intercept << " voxel " << v << ": " << out[v] << " vs " << want;
    }
}
}  // namespace

// The conversion's fast paths (integer sum for slope 1, chunks side by side) give bit for bit
// the float of the double rule ρ = stored·slope + intercept, for every integer type.
TEST(CtReader, StoredToHuFastPathsEqualTheDoubleRule) {
    for (const double intercept : {0.0, -1024.0, 1024.0, -32768.0, -1024.5, 0.25}) {
        expectStoredToHuIsTheDoubleRule<std::int16_t>("int16", 1.0, intercept);
        expectStoredToHuIsTheDoubleRule<std::uint16_t>("uint16", 1.0, intercept);
        expectStoredToHuIsTheDoubleRule<std::int8_t>("int8", 1.0, intercept);
        expectStoredToHuIsTheDoubleRule<std::uint8_t>("uint8", 1.0, intercept);
        expectStoredToHuIsTheDoubleRule<std::int16_t>("int16", 0.5, intercept);
        expectStoredToHuIsTheDoubleRule<std::int32_t>("int32", 1.0, intercept);
    }
}
