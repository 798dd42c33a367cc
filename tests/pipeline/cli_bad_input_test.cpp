// SPDX-License-Identifier: Apache-2.0
// End-to-end: the ctfix binary on malformed inputs: message naming the file or parameter,
// exit code 3 (2 for usage), and no output left behind.
#include "engine/io/ct_volume.h"
#include "engine/io/ct_writer.h"
#include "engine/phantom/phantom.h"
#include "tests/support/dicom_tags.h"
#include "tests/support/test_support.h"

#include <gdcmAttribute.h>
#include <gdcmReader.h>
#include <gdcmWriter.h>
#include <gtest/gtest.h>
#include <nifti/nifti2_io.h>

#include <filesystem>
#include <fstream>
#include <limits>

using namespace engine;
using testing_support::runCtfix;
using testing_support::TempDir;

namespace fs = std::filesystem;

namespace {

PhantomParams tiny() { return testing_support::presetParams("long-bone", 40, 36, 24, Vec3d(1.0)); }

void writeTiny(const std::string& path, CtFormat format) {
    Phantom phantom(tiny());
    writeCtVolume(path, format, phantom);
}

/// Runs `ctfix mesh` on `ct` into a fresh folder; checks code, message and that the folder is
/// still empty.
void expectRefused(const std::string& ct, const std::string& extra, int code,
                   const std::string& messagePart) {
    TempDir out;
    std::string err;
    const int rc = runCtfix("mesh --ct '" + ct + "' --threshold 775 --out " + out.file("m.stl") +
                                " --stages " + out.file("s.vdb") + " -q " + extra,
                            nullptr, &err);
    EXPECT_EQ(rc, code) << err;
    EXPECT_NE(err.find(messagePart), std::string::npos) << "message was: " << err;
    EXPECT_EQ(testing_support::entriesIn(out.path()), 0u) << "output left behind";
}

void setDicomString(const std::string& file, std::uint16_t group, std::uint16_t element,
                    const std::string& value) {
    testing_support::setDicomTag(file, group, element, value, gdcm::VR::CS);
}

TEST(CliBadInput, TruncatedNifti) {
    TempDir dir;
    const std::string p = dir.file("t.nii");
    writeTiny(p, CtFormat::Nifti);
    fs::resize_file(p, fs::file_size(p) / 2);
    expectRefused(p, "", 3, "t.nii");
    expectRefused(p, "", 3, "truncated");
}

TEST(CliBadInput, TruncatedCompressedNifti) {
    TempDir dir;
    const std::string p = dir.file("t.nii.gz");
    writeTiny(p, CtFormat::Nifti);
    fs::resize_file(p, fs::file_size(p) * 2 / 3);
    expectRefused(p, "", 3, "t.nii.gz");
}

TEST(CliBadInput, WrongMagic) {
    TempDir dir;
    const std::string p = dir.file("w.nii");
    writeTiny(p, CtFormat::Nifti);
    std::fstream f(p, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(344);
    f.write("abc", 4);
    f.close();
    expectRefused(p, "", 3, "w.nii");
    std::ofstream(dir.file("x.mha")) << "not a metaimage\n";
    expectRefused(dir.file("x.mha"), "", 3, "x.mha");
}

TEST(CliBadInput, HeaderSizeDoesNotMatchData) {
    TempDir dir;
    const std::string p = dir.file("s.nrrd");
    writeTiny(p, CtFormat::Nrrd);
    fs::resize_file(p, fs::file_size(p) - 200);
    expectRefused(p, "", 3, "s.nrrd");
    const std::string m = dir.file("s.mha");
    writeTiny(m, CtFormat::MetaImage);
    fs::resize_file(m, fs::file_size(m) - 200);
    expectRefused(m, "", 3, "s.mha");
}

/// A float NIfTI of `nz` slices of 8×8 voxels at 1000 HU, with voxel 77 set to `odd`.
std::string writeFloatNifti(const std::string& p, int nz, float odd) {
    const int64_t dims[8] = {3, 8, 8, nz, 1, 1, 1, 1};
    nifti_image* nim = nifti_make_new_nim(dims, DT_FLOAT32, 1);
    auto* v = static_cast<float*>(nim->data);
    for (int i = 0; i < 64 * nz; ++i) v[i] = 1000.0f;
    if (64 * nz > 77) v[77] = odd;
    free(nim->fname);
    free(nim->iname);
    nim->fname = strdup(p.c_str());
    nim->iname = strdup(p.c_str());
    nim->nifti_type = NIFTI_FTYPE_NIFTI1_1;
    nifti_image_write(nim);
    nifti_image_free(nim);
    return p;
}

TEST(CliBadInput, NanAndInfVoxels) {
    TempDir dir;
    expectRefused(writeFloatNifti(dir.file("nan.nii"), 8, std::nanf("")), "", 3, "not a finite number");
    expectRefused(writeFloatNifti(dir.file("inf.nii"), 8, std::numeric_limits<float>::infinity()), "", 3,
                  "not a finite number");
    expectRefused(writeFloatNifti(dir.file("ninf.nii"), 8, -std::numeric_limits<float>::infinity()), "", 3,
                  "not a finite number");
}

TEST(CliBadInput, OneSliceVolume) {
    TempDir dir;
    expectRefused(writeFloatNifti(dir.file("one.nii"), 1, 1000.0f), "", 3, "one.nii");
}

TEST(CliBadInput, ZeroOrNegativeSpacing) {
    TempDir dir;
    const std::string p = dir.file("z.nii");
    const int64_t dims[8] = {3, 8, 8, 8, 1, 1, 1, 1};
    nifti_image* nim = nifti_make_new_nim(dims, DT_INT16, 1);
    nim->dx = nim->pixdim[1] = 0.0;
    nim->sform_code = nim->qform_code = 0;
    free(nim->fname);
    free(nim->iname);
    nim->fname = strdup(p.c_str());
    nim->iname = strdup(p.c_str());
    nim->nifti_type = NIFTI_FTYPE_NIFTI1_1;
    nifti_image_write(nim);
    nifti_image_free(nim);
    expectRefused(p, "", 3, "spacing must be positive");
}

TEST(CliBadInput, NonCtDicomSeries) {
    TempDir dir;
    const std::string d = dir.file("mr");
    writeTiny(d, CtFormat::Dicom);
    for (const auto& e : fs::directory_iterator(d)) setDicomString(e.path().string(), 0x0008, 0x0060, "MR");
    expectRefused(d, "", 3, "no CT series");
}

/// Empties the Series and Study Instance UIDs of every file in `folder`, as anonymisers and
/// research exports can leave them.
void emptyUids(const std::string& folder) {
    for (const auto& e : fs::directory_iterator(folder)) {
        gdcm::Reader r;
        r.SetFileName(e.path().c_str());
        ASSERT_TRUE(r.Read());
        for (const gdcm::Tag& t : {gdcm::Tag(0x0020, 0x000e), gdcm::Tag(0x0020, 0x000d)}) {
            gdcm::DataElement de(t);
            de.SetVR(gdcm::VR::UI);
            de.SetByteValue("", 0);
            r.GetFile().GetDataSet().Replace(de);
        }
        gdcm::Writer w;
        w.SetFile(r.GetFile());
        w.SetFileName(e.path().c_str());
        ASSERT_TRUE(w.Write());
    }
}

TEST(CliDicom, ASeriesWithEmptyUidsLoadsAsTheSameGrid) {
    TempDir dir;
    const std::string plain = dir.file("plain"), anonymous = dir.file("anonymous");
    writeTiny(plain, CtFormat::Dicom);
    writeTiny(anonymous, CtFormat::Dicom);
    emptyUids(anonymous);
    const CtGrid::Ptr a = loadCt(plain), b = loadCt(anonymous);
    EXPECT_EQ(testing_support::countDifferences(*a, *b), 0u);
    EXPECT_EQ(a->transform(), b->transform());
    // Another series in the same folder, also without UIDs but of another size and spacing:
    // told apart, the larger CT series loaded, the other named in the notes.
    Phantom other(testing_support::presetParams("long-bone", 30, 30, 12, Vec3d(1.5)));
    const std::string second = dir.file("second");
    writeCtVolume(second, CtFormat::Dicom, other);
    emptyUids(second);
    for (const auto& e : fs::directory_iterator(second))
        fs::copy_file(e.path(), anonymous + "/other_" + e.path().filename().string());
    EXPECT_EQ(testing_support::countDifferences(*a, *loadCt(anonymous)), 0u);
    std::string out, err;
    ASSERT_EQ(runCtfix("info '" + anonymous + "'", &out, &err), 0) << err;
    EXPECT_NE(out.find("no SeriesInstanceUID"), std::string::npos) << out;
    EXPECT_NE(out.find("ignored series"), std::string::npos) << out;
    EXPECT_NE(out.find("stored as:    uint16"), std::string::npos) << out;  // the writer stores uint16 with a rescale
}

// `ctfix phantom --dicom-multi-frame` writes one Enhanced CT file; `ctfix info` reads it as the
// volume the one-file-per-slice series gives, and says how it was read. Without --format dicom
// the flag is a usage error.
TEST(CliDicom, AnEnhancedCtFileFromPhantomReadsAsTheClassicSeries) {
    TempDir dir;
    const std::string classic = dir.file("classic"), multi = dir.file("multi");
    const std::string common = "phantom --size 40,36,24 --spacing 0.9 --format dicom --shuffle-names --out ";
    std::string out, err;
    ASSERT_EQ(runCtfix(common + "'" + classic + "'", &out, &err), 0) << err;
    ASSERT_EQ(runCtfix(common + "'" + multi + "' --dicom-multi-frame --dicom-compression jpeg-lossless", &out, &err), 0)
        << err;
    EXPECT_TRUE(fs::exists(multi + "/enhanced_ct.dcm"));
    EXPECT_EQ(std::distance(fs::directory_iterator(multi), fs::directory_iterator()), 1);
    const CtGrid::Ptr a = loadCt(classic), b = loadCt(multi);
    EXPECT_EQ(testing_support::countDifferences(*a, *b), 0u);
    EXPECT_EQ(a->transform(), b->transform());
    ASSERT_EQ(runCtfix("info '" + multi + "'", &out, &err), 0) << err;
    EXPECT_NE(out.find("(1 file)"), std::string::npos) << out;
    EXPECT_NE(out.find("24 slices read as the frames of 1 multi-frame file"), std::string::npos) << out;
    EXPECT_EQ(runCtfix("phantom --size 8,8,4 --dicom-multi-frame --out '" + dir.file("x.nii") + "'", nullptr, &err), 2);
    EXPECT_NE(err.find("--dicom-multi-frame needs --format dicom"), std::string::npos) << err;
    EXPECT_FALSE(fs::exists(dir.file("x.nii")));
}

TEST(CliBadInput, MixedDicomSeries) {
    TempDir dir;
    const std::string d = dir.file("mixed");
    writeTiny(d, CtFormat::Dicom);
    // A slice of another size with the same series UID.
    PhantomParams other = testing_support::presetParams("long-bone", 30, 36, 2, Vec3d(1.0));
    Phantom ph(other);
    const std::string d2 = dir.file("other");
    writeCtVolume(d2, CtFormat::Dicom, ph);
    gdcm::Reader r;
    r.SetFileName((d + "/slice_0.dcm").c_str());
    ASSERT_TRUE(r.Read());
    gdcm::Attribute<0x0020, 0x000e> uid;
    uid.SetFromDataSet(r.GetFile().GetDataSet());
    setDicomString(d2 + "/slice_0.dcm", 0x0020, 0x000e, std::string(uid.GetValue()));
    fs::copy_file(d2 + "/slice_0.dcm", d + "/intruder.dcm");
    expectRefused(d, "", 3, "mixed");
}

TEST(CliBadInput, DicomSliceWithAnotherOrientationOrSpacing) {
    TempDir dir;
    const std::string d = dir.file("tilted");
    writeTiny(d, CtFormat::Dicom);
    setDicomString(d + "/slice_5.dcm", 0x0020, 0x0037, "1\\0\\0\\0\\0.8\\0.6");
    expectRefused(d, "", 3, "orientation");
    const std::string e = dir.file("spacing");
    writeTiny(e, CtFormat::Dicom);
    setDicomString(e + "/slice_5.dcm", 0x0028, 0x0030, "0.5\\0.5");
    expectRefused(e, "", 3, "spacing");
}

TEST(CliBadInput, DicomMissingAndDuplicatedSlice) {
    TempDir dir;
    const std::string d = dir.file("gap");
    writeTiny(d, CtFormat::Dicom);
    fs::remove(d + "/slice_10.dcm");
    expectRefused(d, "", 3, "missing slice");
    const std::string e = dir.file("dup");
    writeTiny(e, CtFormat::Dicom);
    fs::copy_file(e + "/slice_3.dcm", e + "/copy_of_3.dcm");
    expectRefused(e, "", 3, "duplicate slice");
}

TEST(CliBadInput, ThresholdAboveTheMaximum) {
    TempDir dir;
    const std::string p = dir.file("p.nii");
    writeTiny(p, CtFormat::Nifti);
    TempDir out;
    std::string err;
    const int rc = runCtfix("mesh --ct " + p + " --threshold 9000 --out " + out.file("m.stl") + " -q",
                            nullptr, &err);
    EXPECT_EQ(rc, 3);
    EXPECT_NE(err.find("--threshold 9000"), std::string::npos) << err;
    EXPECT_EQ(testing_support::entriesIn(out.path()), 0u);
}

/// Every byte-level corruption of a valid file — a flipped bit, a random byte, a cut — is either
/// read (exit 0) or refused (exit 3) with nothing left behind: never a crash, an internal error
/// or a hang. Seeded, so a failure names a reproducible case.
TEST(CliBadInput, CorruptedFilesAreReadOrRefusedNeverCrash) {
    TempDir dir;
    std::vector<std::pair<std::string, std::string>> files;  // original, extension
    for (const auto& [format, ext] : std::vector<std::pair<CtFormat, std::string>>{
             {CtFormat::Nifti, ".nii"}, {CtFormat::Nrrd, ".nrrd"}, {CtFormat::MetaImage, ".mha"}}) {
        const std::string p = dir.file("orig" + ext);
        writeTiny(p, format);
        files.emplace_back(p, ext);
    }
    writeTiny(dir.file("origdcm"), CtFormat::Dicom);
    files.emplace_back(dir.file("origdcm/slice_7.dcm"), ".dcm");
    std::uint64_t state = 12345;
    const auto next = [&] {
        state = state * 6364136223846793005ull + 1442695040888963407ull;
        return state >> 33;
    };
    int run = 0;
    for (const auto& [orig, ext] : files) {
        std::ifstream in(orig, std::ios::binary);
        const std::string bytes{std::istreambuf_iterator<char>(in), {}};
        for (int trial = 0; trial < 24; ++trial, ++run) {
            std::string bad = bytes;
            const std::size_t header = std::min<std::size_t>(bad.size(), 1024);  // headers are where parsers break
            const int kind = trial % 3;
            if (kind == 0) {
                bad[next() % header] ^= char(1u << (next() % 8));
            } else if (kind == 1) {
                for (int k = 0; k < 4; ++k) bad[next() % header] = char(next() & 0xff);
            } else {
                bad.resize(next() % bad.size());
            }
            std::string target;
            if (ext == ".dcm") {  // the corrupted slice inside a copy of the series
                target = dir.file("dcm" + std::to_string(run));
                fs::copy(dir.file("origdcm"), target);
                std::ofstream(target + "/slice_7.dcm", std::ios::binary | std::ios::trunc) << bad;
            } else {
                target = dir.file("bad" + std::to_string(run) + ext);
                std::ofstream(target, std::ios::binary) << bad;
            }
            TempDir out;
            std::string err;
            const int rc = runCtfix("mesh --ct '" + target + "' --threshold 775 --out " + out.file("m.stl") + " -q",
                                    nullptr, &err);
            EXPECT_TRUE(rc == 0 || rc == 3) << target << " (" << kind << "): exit " << rc << ": " << err;
            if (rc != 0) {
                EXPECT_EQ(testing_support::entriesIn(out.path()), 0u) << target;
            }
            if (rc == 3) {
                EXPECT_NE(err.find("ctfix: error: "), std::string::npos) << err;
            }
        }
    }
}

TEST(CliBadInput, UsageErrorsExitWithTwo) {
    std::string err;
    EXPECT_EQ(runCtfix("mesh --threshold 700 --out x.stl", nullptr, &err), 2);
    EXPECT_NE(err.find("--ct"), std::string::npos) << err;
    EXPECT_EQ(runCtfix("mesh --ct a.nii --threshold abc --out x.stl", nullptr, &err), 2);
    EXPECT_EQ(runCtfix("frobnicate", nullptr, &err), 2);
    EXPECT_NE(err.find("unknown command 'frobnicate'"), std::string::npos) << err;
    EXPECT_NE(err.find("extract"), std::string::npos) << err;
    EXPECT_EQ(runCtfix("--help", nullptr, &err), 0);
}

TEST(CliBadInput, ExistingOutputsAndInputsAreNeverOverwritten) {
    TempDir dir;
    const std::string p = dir.file("p.nii");
    writeTiny(p, CtFormat::Nifti);
    std::ofstream(dir.file("m.stl")) << "keep me";
    std::string err;
    EXPECT_EQ(runCtfix("mesh --ct " + p + " --threshold 775 --out " + dir.file("m.stl") + " -q", nullptr, &err), 3);
    EXPECT_NE(err.find("already exists"), std::string::npos) << err;
    std::ifstream in(dir.file("m.stl"));
    std::string content;
    std::getline(in, content);
    EXPECT_EQ(content, "keep me");
    // Even with --force, an input is never an output.
    EXPECT_EQ(runCtfix("mesh --ct " + p + " --threshold 775 --out " + dir.file("m.stl") + " --stages " + p +
                           " --force -q",
                       nullptr, &err),
              3);
    EXPECT_NE(err.find("input"), std::string::npos) << err;
    EXPECT_EQ(runCtfix("mesh --ct " + p + " --threshold 775 --out " + dir.file("m.stl") + " --force -q"), 0);
}

TEST(Cli, MeshIsByteIdenticalWithOneAndTwoThreads) {
    TempDir dir;
    const std::string p = dir.file("p.nii.gz");
    writeTiny(p, CtFormat::Nifti);
    ASSERT_EQ(runCtfix("mesh --ct " + p + " --threshold 775 --out " + dir.file("a.stl") + " --threads 1 -q"), 0);
    ASSERT_EQ(runCtfix("mesh --ct " + p + " --threshold 775 --out " + dir.file("b.stl") + " --threads 2 -q"), 0);
    const auto slurp = [](const std::string& f) {
        std::ifstream in(f, std::ios::binary);
        return std::string(std::istreambuf_iterator<char>(in), {});
    };
    const std::string a = slurp(dir.file("a.stl")), b = slurp(dir.file("b.stl"));
    EXPECT_GT(a.size(), 84u);
    EXPECT_EQ(a, b);
}

}  // namespace
