// SPDX-License-Identifier: Apache-2.0
// Enhanced CT (multi-frame) DICOM: one file holding every slice as a frame, its geometry in the
// functional groups (PS3.3 C.7.6.16). Each frame is placed by its own position, so a multi-frame
// file gives the volume a classic one-file-per-slice series of the same scan gives.
#include "engine/core/errors.h"
#include "engine/io/ct_volume.h"
#include "engine/io/ct_writer.h"
#include "engine/phantom/phantom.h"
#include "tests/support/dicom_tags.h"
#include "tests/support/test_support.h"

#include <gdcmAttribute.h>
#include <gdcmImageWriter.h>
#include <gdcmReader.h>
#include <gdcmSequenceOfFragments.h>
#include <gdcmSequenceOfItems.h>
#include <gdcmUIDGenerator.h>
#include <gdcmWriter.h>
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

using namespace engine;
using testing_support::dicomText;
using testing_support::editDicom;
using testing_support::TempDir;

namespace {

constexpr int kNx = 40, kNy = 36, kNz = 24;

/// The tiny long-bone phantom on an oblique grid with anisotropic voxels and an odd origin.
class ObliqueSource final : public SliceSource {
public:
    ObliqueSource() : mPhantom(testing_support::presetParams("long-bone", kNx, kNy, kNz, Vec3d(1.0))) {
        mHeader = mPhantom.header();
        mHeader.geometry.spacing = Vec3d(0.8, 0.7, 1.25);
        mHeader.geometry.origin = Vec3d(-12.5, 30.25, 101.0);
        mHeader.geometry.direction = openvdb::math::rotation<openvdb::Mat3d>(Vec3d(1, 2, 3).unit(), 0.35);
    }
    const CtHeader& header() const override { return mHeader; }
    void readSlice(std::int64_t k, float* out) override { mPhantom.readSlice(k, out); }

private:
    Phantom mPhantom;
    CtHeader mHeader;
};

/// Every slice of a source.
std::vector<std::vector<float>> slicesOf(SliceSource& s) {
    const auto& d = s.header().geometry.dims;
    std::vector<std::vector<float>> out(std::size_t(d[2]), std::vector<float>(std::size_t(d[0] * d[1])));
    for (std::int64_t k = 0; k < d[2]; ++k) s.readSlice(k, out[std::size_t(k)].data());
    return out;
}

void expectSameGeometry(const VolumeGeometry& a, const VolumeGeometry& b, const std::string& what) {
    for (int i = 0; i < 3; ++i) {
        EXPECT_EQ(a.dims[i], b.dims[i]) << what;
        EXPECT_NEAR(a.spacing[i], b.spacing[i], 1e-6) << what;
        EXPECT_NEAR(a.origin[i], b.origin[i], 1e-6) << what;
        for (int j = 0; j < 3; ++j) EXPECT_NEAR(a.direction(i, j), b.direction(i, j), 1e-6) << what;
    }
}

bool hasNote(const CtHeader& h, const std::string& words) {
    for (const auto& n : h.notes)
        if (n.find(words) != std::string::npos) return true;
    return false;
}

std::string multiFrameFile(const std::string& folder) { return folder + "/enhanced_ct.dcm"; }

/// A one-item sequence (group, element) holding `e`.
gdcm::DataElement groupOf(std::uint16_t group, std::uint16_t element, const gdcm::DataElement& e) {
    gdcm::SmartPointer<gdcm::SequenceOfItems> sq = new gdcm::SequenceOfItems;
    sq->SetLengthToUndefined();
    gdcm::Item item;
    item.SetVLToUndefined();
    item.GetNestedDataSet().Insert(e);
    sq->AddItem(item);
    gdcm::DataElement de(gdcm::Tag(group, element));
    de.SetVR(gdcm::VR::SQ);
    de.SetValue(*sq);
    de.SetVLToUndefined();
    return de;
}

/// Applies `edit` to frame `f`'s (0-based) own functional groups.
void editFrame(const std::string& file, int f, const std::function<void(gdcm::DataSet&)>& edit) {
    editDicom(file, [&](gdcm::DataSet& ds) {
        const gdcm::Tag perFrame(0x5200, 0x9230);
        gdcm::DataElement de = ds.GetDataElement(perFrame);
        gdcm::SmartPointer<gdcm::SequenceOfItems> sq = de.GetValueAsSQ();
        ASSERT_TRUE(sq && sq->GetNumberOfItems() > std::size_t(f));
        edit(sq->GetItem(std::size_t(f) + 1).GetNestedDataSet());
        de.SetValue(*sq);
        de.SetVLToUndefined();
        ds.Replace(de);
    });
}

/// The message opening `folder` (and, with `readSlices`, reading every slice) fails with; ""
/// if it does not fail.
std::string failureOf(const std::string& folder, bool readSlices = false) {
    try {
        auto src = openCtSource(folder, CtLoadParams());
        if (readSlices) slicesOf(*src);
    } catch (const InvalidInput& e) {
        return e.what();
    } catch (const IoError& e) {
        return e.what();
    }
    return "";
}

class EnhancedCtRoundTrip : public ::testing::TestWithParam<std::tuple<DicomCompression, bool>> {};

/// The oblique phantom, a folder for the files, and the options of one Enhanced CT file.
class EnhancedCt : public ::testing::Test {
protected:
    EnhancedCt() { w.dicomMultiFrame = true; }
    TempDir dir;
    ObliqueSource source;
    CtWriteOptions w;
};

}  // namespace

// Written as one Enhanced CT file (frames in random order when shuffled), uncompressed, JPEG
// lossless and JPEG 2000: the geometry written, and the values a classic series of the same
// volume gives, voxel for voxel.
TEST_P(EnhancedCtRoundTrip, GivesTheGeometryAndTheValuesOfTheClassicSeries) {
    const auto [compression, shuffled] = GetParam();
    TempDir dir;
    ObliqueSource source;
    const std::string classic = dir.file("classic"), multi = dir.file("multi");
    writeCtVolume(classic, CtFormat::Dicom, source);
    CtWriteOptions w;
    w.dicomMultiFrame = true;
    w.dicomCompression = compression;
    w.shuffleDicomNames = shuffled;
    w.seed = 7;
    writeCtVolume(multi, CtFormat::Dicom, source, w);
    ASSERT_TRUE(std::filesystem::exists(multiFrameFile(multi)));

    auto reference = openCtSource(classic, CtLoadParams());
    auto read = openCtSource(multi, CtLoadParams());
    expectSameGeometry(read->header().geometry, source.header().geometry, "against the written geometry");
    expectSameGeometry(read->header().geometry, reference->header().geometry, "against the classic series");
    EXPECT_EQ(read->header().fileCount, 1);
    EXPECT_EQ(read->header().storedType, "uint16");
    EXPECT_TRUE(hasNote(read->header(), "frames of 1 multi-frame file")) << read->header().notes.size();
    EXPECT_NE(read->header().orientationSource.find("functional groups"), std::string::npos);
    const auto a = slicesOf(*reference), b = slicesOf(*read);
    std::size_t differing = 0;
    for (std::size_t k = 0; k < a.size(); ++k) differing += a[k] != b[k];
    EXPECT_EQ(differing, 0u) << "slices that differ from the classic series";
}

INSTANTIATE_TEST_SUITE_P(CompressionsAndOrders, EnhancedCtRoundTrip,
                         ::testing::Combine(::testing::Values(DicomCompression::None, DicomCompression::JpegLossless,
                                                              DicomCompression::Jpeg2000Lossless),
                                            ::testing::Bool()));

// GDCM's own writer of Enhanced CT (its functional groups, not ours) read back with the geometry
// it was given: another implementation's reading of the same standard.
TEST_F(EnhancedCt, AFileFromGdcmsImageWriterIsReadWithItsGeometry) {
    const VolumeGeometry& g = source.header().geometry;
    std::vector<std::int16_t> stored(std::size_t(kNx * kNy * kNz));
    std::vector<float> slice(std::size_t(kNx * kNy));
    for (int k = 0; k < kNz; ++k) {
        source.readSlice(k, slice.data());
        for (std::size_t v = 0; v < slice.size(); ++v)
            stored[std::size_t(k) * slice.size() + v] = std::int16_t(std::lround(slice[v]));
    }
    gdcm::ImageWriter writer;
    gdcm::Image& image = writer.GetImage();
    image.SetNumberOfDimensions(3);
    image.SetDimension(0, kNx);
    image.SetDimension(1, kNy);
    image.SetDimension(2, kNz);
    image.SetPixelFormat(gdcm::PixelFormat(gdcm::PixelFormat::INT16));
    image.SetPhotometricInterpretation(gdcm::PhotometricInterpretation::MONOCHROME2);
    for (unsigned a = 0; a < 3; ++a) {
        image.SetSpacing(a, g.spacing[a]);
        image.SetOrigin(a, g.origin[a]);
    }
    const double cosines[6] = {g.direction(0, 0), g.direction(1, 0), g.direction(2, 0),
                               g.direction(0, 1), g.direction(1, 1), g.direction(2, 1)};
    image.SetDirectionCosines(cosines);
    gdcm::DataElement pixels(gdcm::Tag(0x7fe0, 0x0010));
    pixels.SetByteValue(reinterpret_cast<const char*>(stored.data()), std::uint32_t(stored.size() * 2));
    image.SetDataElement(pixels);
    gdcm::DataSet& ds = writer.GetFile().GetDataSet();
    gdcm::UIDGenerator uids;
    ds.Replace(dicomText(0x0008, 0x0016, gdcm::VR::UI, "1.2.840.10008.5.1.4.1.1.2.1"));
    ds.Replace(dicomText(0x0008, 0x0060, gdcm::VR::CS, "CT"));
    ds.Replace(dicomText(0x0020, 0x000e, gdcm::VR::UI, uids.Generate()));
    const std::string folder = dir.file("gdcm");
    std::filesystem::create_directories(folder);
    writer.SetFileName((folder + "/ct.dcm").c_str());
    ASSERT_TRUE(writer.Write());

    auto read = openCtSource(folder, CtLoadParams());
    expectSameGeometry(read->header().geometry, g, "GDCM's Enhanced CT");
    const auto b = slicesOf(*read);
    std::size_t differing = 0;
    for (int k = 0; k < kNz; ++k)
        for (std::size_t v = 0; v < slice.size(); ++v)
            differing += b[std::size_t(k)][v] != float(stored[std::size_t(k) * slice.size() + v]);
    EXPECT_EQ(differing, 0u);
}

// A frame may carry its own rescale (PixelValueTransformation in its per-frame group): that
// frame's values follow it, the others keep the shared one.
TEST_F(EnhancedCt, AFramesOwnRescaleIsUsedForThatFrameOnly) {
    const std::string folder = dir.file("multi");
    writeCtVolume(folder, CtFormat::Dicom, source, w);
    const auto before = slicesOf(*openCtSource(folder, CtLoadParams()));
    editFrame(multiFrameFile(folder), 3, [](gdcm::DataSet& own) {
        own.Insert(groupOf(0x0028, 0x9145, dicomText(0x0028, 0x1052, gdcm::VR::DS, "-1000")));
    });
    const auto after = slicesOf(*openCtSource(folder, CtLoadParams()));
    // Shared intercept −1024, frame 3's own −1000 (slope 1 by default): +24 HU on that frame.
    for (int k = 0; k < kNz; ++k) {
        std::size_t wrong = 0;
        for (std::size_t v = 0; v < before[std::size_t(k)].size(); ++v)
            wrong += after[std::size_t(k)][v] != before[std::size_t(k)][v] + (k == 3 ? 24.0f : 0.0f);
        EXPECT_EQ(wrong, 0u) << "slice " << k;
    }
}

// What cannot be placed is refused with the file, the frame and what was expected.
TEST_F(EnhancedCt, FramesThatCannotBePlacedAreRefusedNamingFileAndFrame) {
    const auto fresh = [&](const std::string& name) {
        const std::string folder = dir.file(name);
        writeCtVolume(folder, CtFormat::Dicom, source, w);
        return folder;
    };
    {
        const std::string folder = fresh("no-per-frame");
        editDicom(multiFrameFile(folder), [](gdcm::DataSet& ds) { ds.Remove(gdcm::Tag(0x5200, 0x9230)); });
        const std::string m = failureOf(folder);
        EXPECT_NE(m.find(multiFrameFile(folder)), std::string::npos) << m;
        EXPECT_NE(m.find("PerFrameFunctionalGroupsSequence (5200,9230)"), std::string::npos) << m;
    }
    {
        const std::string folder = fresh("turned-frame");
        editFrame(multiFrameFile(folder), 5, [](gdcm::DataSet& own) {
            own.Insert(groupOf(0x0020, 0x9116, dicomText(0x0020, 0x0037, gdcm::VR::DS, "0\\1\\0\\1\\0\\0")));
        });
        const std::string m = failureOf(folder);
        EXPECT_NE(m.find("mixed orientations"), std::string::npos) << m;
        EXPECT_NE(m.find("(frame 6)"), std::string::npos) << m;
    }
    {
        const std::string folder = fresh("repeated-position");
        const Vec3d p = source.header().geometry.indexToWorld(Vec3d(0, 0, 1));
        editFrame(multiFrameFile(folder), 2, [&](gdcm::DataSet& own) {
            std::ostringstream t;
            t.precision(12);
            t << p[0] << "\\" << p[1] << "\\" << p[2];
            own.Replace(groupOf(0x0020, 0x9113, dicomText(0x0020, 0x0032, gdcm::VR::DS, t.str())));
        });
        const std::string m = failureOf(folder);
        EXPECT_NE(m.find("duplicate slice position"), std::string::npos) << m;
        EXPECT_NE(m.find("(frame 2)"), std::string::npos) << m;
        EXPECT_NE(m.find("(frame 3)"), std::string::npos) << m;
    }
    {
        const std::string folder = fresh("bad-count");
        editDicom(multiFrameFile(folder), [](gdcm::DataSet& ds) {
            ds.Replace(dicomText(0x0028, 0x0008, gdcm::VR::IS, "12x"));
        });
        const std::string m = failureOf(folder);
        EXPECT_NE(m.find("NumberOfFrames (0028,0008)"), std::string::npos) << m;
        EXPECT_NE(m.find("'12x'"), std::string::npos) << m;
    }
}

namespace {

/// Slice `k` of a source as a volume of one slice (its own position).
class OneSlice final : public SliceSource {
public:
    OneSlice(SliceSource& inner, int k) : mInner(inner), mK(k) {
        mHeader = inner.header();
        mHeader.geometry.origin = inner.header().geometry.indexToWorld(Vec3d(0, 0, k));
        mHeader.geometry.dims[2] = 1;
    }
    const CtHeader& header() const override { return mHeader; }
    void readSlice(std::int64_t, float* out) override { mInner.readSlice(mK, out); }

private:
    SliceSource& mInner;
    int mK;
    CtHeader mHeader;
};

/// The text of tag (group, element) of `file`.
std::string tagText(const std::string& file, std::uint16_t group, std::uint16_t element) {
    gdcm::Reader r;
    r.SetFileName(file.c_str());
    EXPECT_TRUE(r.Read()) << file;
    const gdcm::DataSet& ds = r.GetFile().GetDataSet();
    if (!ds.FindDataElement(gdcm::Tag(group, element))) return "";
    const gdcm::ByteValue* bv = ds.GetDataElement(gdcm::Tag(group, element)).GetByteValue();
    return bv ? std::string(bv->GetPointer(), bv->GetLength()) : "";
}

}  // namespace

// An Enhanced CT file may hold one frame, and a series may be several such files: each is read
// by its class (its geometry is in the functional groups), and the slices stack as one volume.
TEST_F(EnhancedCt, ASeriesOfSingleFrameEnhancedFilesStacksAsOneVolume) {
    const std::string folder = dir.file("series");
    std::filesystem::create_directories(folder);
    std::string series, frame;
    for (int k = 0; k < 3; ++k) {
        OneSlice one(source, k);
        const std::string part = dir.file("part" + std::to_string(k));
        writeCtVolume(part, CtFormat::Dicom, one, w);
        const std::string file = folder + "/slice" + std::to_string(k) + ".dcm";
        std::filesystem::copy_file(multiFrameFile(part), file);
        if (k == 0) {
            series = tagText(file, 0x0020, 0x000e);
            frame = tagText(file, 0x0020, 0x0052);
        }
        editDicom(file, [&](gdcm::DataSet& ds) {
            ds.Replace(dicomText(0x0020, 0x000e, gdcm::VR::UI, series));
            ds.Replace(dicomText(0x0020, 0x0052, gdcm::VR::UI, frame));
            if (k == 1) ds.Remove(gdcm::Tag(0x0028, 0x0008));  // NumberOfFrames may be absent for one frame
        });
    }
    auto read = openCtSource(folder, CtLoadParams());
    VolumeGeometry want = source.header().geometry;
    want.dims[2] = 3;
    expectSameGeometry(read->header().geometry, want, "three one-frame files");
    EXPECT_EQ(read->header().fileCount, 3);
    const auto b = slicesOf(*read);
    writeCtVolume(dir.file("classic"), CtFormat::Dicom, source);
    const auto a = slicesOf(*openCtSource(dir.file("classic"), CtLoadParams()));
    for (int k = 0; k < 3; ++k) EXPECT_TRUE(b[std::size_t(k)] == a[std::size_t(k)]) << "slice " << k;
}

// The largest CT series by slices, not by files: an Enhanced CT volume (one file of 24 frames)
// beside a 2-file localizer of the same modality is the one loaded.
TEST_F(EnhancedCt, TheSeriesWithTheMostSlicesIsChosenNotTheMostFiles) {
    const std::string folder = dir.file("mixed");
    writeCtVolume(folder, CtFormat::Dicom, source, w);
    Phantom localizer(testing_support::presetParams("long-bone", 30, 30, 2, Vec3d(1.5)));
    const std::string other = dir.file("localizer");
    writeCtVolume(other, CtFormat::Dicom, localizer);
    for (const auto& e : std::filesystem::directory_iterator(other))
        std::filesystem::copy_file(e.path(), folder + "/loc_" + e.path().filename().string());
    auto read = openCtSource(folder, CtLoadParams());
    EXPECT_EQ(read->header().geometry.dims[2], kNz);
    EXPECT_TRUE(hasNote(read->header(), "2 files); use --series"));
}

// Damage that only shows in the pixel data or the rescale is refused, naming file and frame:
// uncompressed pixel data cut short, and a frame's rescale that is not a number.
TEST_F(EnhancedCt, TruncatedPixelDataAndUnreadableRescaleAreRefused) {
    {
        const std::string folder = dir.file("short");
        writeCtVolume(folder, CtFormat::Dicom, source, w);
        const std::string file = multiFrameFile(folder);
        std::filesystem::resize_file(file, std::filesystem::file_size(file) - std::uintmax_t(kNx * kNy * 2 * 3 / 2));
        const std::string m = failureOf(folder, true);
        EXPECT_NE(m.find(file + " (frame "), std::string::npos) << m;
        EXPECT_NE(m.find("pixel data"), std::string::npos) << m;
    }
    {
        // Compressed, cut inside its last fragments: GDCM's fragment scan stops, the frame is named.
        CtWriteOptions jpeg = w;
        jpeg.dicomCompression = DicomCompression::JpegLossless;
        const std::string folder = dir.file("short-jpeg");
        writeCtVolume(folder, CtFormat::Dicom, source, jpeg);
        const std::string file = multiFrameFile(folder);
        std::filesystem::resize_file(file, std::filesystem::file_size(file) - 3000);
        const std::string m = failureOf(folder, true);
        EXPECT_NE(m.find(file + " (frame "), std::string::npos) << m;
        EXPECT_NE(m.find("pixel data"), std::string::npos) << m;
        EXPECT_EQ(m.find('\n'), std::string::npos) << m;
    }
    {
        const std::string folder = dir.file("rescale");
        writeCtVolume(folder, CtFormat::Dicom, source, w);
        editFrame(multiFrameFile(folder), 4, [](gdcm::DataSet& own) {
            own.Insert(groupOf(0x0028, 0x9145, dicomText(0x0028, 0x1052, gdcm::VR::DS, "-1024\\7")));
        });
        const std::string m = failureOf(folder);
        EXPECT_NE(m.find("(frame 5): RescaleIntercept (0028,1052) is not one number ('-1024\\7')"), std::string::npos) << m;
    }
}

// DICOM lets one frame's compressed stream span several fragments (PS3.5 A.4); GDCM's frame-by-
// frame JPEG decoder takes one fragment per frame. Such a file is read through the whole-image
// decoder instead and gives the same volume.
TEST_F(EnhancedCt, FramesSplitOverSeveralFragmentsAreRead) {
    CtWriteOptions jpeg = w;
    jpeg.dicomCompression = DicomCompression::JpegLossless;
    const std::string whole = dir.file("whole"), split = dir.file("split");
    writeCtVolume(whole, CtFormat::Dicom, source, jpeg);
    writeCtVolume(split, CtFormat::Dicom, source, jpeg);
    editDicom(multiFrameFile(split), [](gdcm::DataSet& ds) {
        gdcm::DataElement pixels = ds.GetDataElement(gdcm::Tag(0x7fe0, 0x0010));
        const gdcm::SequenceOfFragments* in = pixels.GetSequenceOfFragments();
        ASSERT_TRUE(in);
        ASSERT_EQ(in->GetNumberOfFragments(), std::size_t(kNz));
        gdcm::SmartPointer<gdcm::SequenceOfFragments> out = new gdcm::SequenceOfFragments;
        for (std::size_t i = 0; i < in->GetNumberOfFragments(); ++i) {
            const gdcm::ByteValue* bv = in->GetFragment(i).GetByteValue();
            ASSERT_TRUE(bv);
            const std::size_t n = bv->GetLength(), half = (n / 2) & ~std::size_t(1);  // even lengths
            for (const auto& [from, length] : {std::make_pair(std::size_t(0), half), std::make_pair(half, n - half)}) {
                gdcm::Fragment f;
                f.SetByteValue(bv->GetPointer() + from, std::uint32_t(length));
                out->AddFragment(f);
            }
        }
        pixels.SetValue(*out);
        ds.Replace(pixels);
    });
    const auto a = slicesOf(*openCtSource(whole, CtLoadParams()));
    const auto b = slicesOf(*openCtSource(split, CtLoadParams()));
    std::size_t differing = 0;
    for (std::size_t k = 0; k < a.size(); ++k) differing += a[k] != b[k];
    EXPECT_EQ(differing, 0u);
}
