// SPDX-License-Identifier: Apache-2.0
// DICOM CT series through GDCM: scan a folder, pick the series, sort the slices along the
// slice normal, validate the geometry, and stream decoded slices (any transfer syntax GDCM
// decodes: uncompressed, JPEG lossless, JPEG-LS, JPEG 2000, RLE).
#include "engine/core/atomic_output.h"
#include "engine/core/abort_guard.h"
#include "engine/core/errors.h"
#include "engine/io/detail/readers.h"

#include <gdcmAttribute.h>
#include <gdcmDirectory.h>
#include <gdcmImageChangeTransferSyntax.h>
#include <gdcmBoxRegion.h>
#include <gdcmImageReader.h>
#include <gdcmImageRegionReader.h>
#include <gdcmImageWriter.h>
#include <gdcmScanner.h>
#include <gdcmUIDGenerator.h>
#include <gdcmWriter.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <sstream>

namespace fs = std::filesystem;

namespace engine::detail {

namespace {

const gdcm::Tag kSopClassUid(0x0008, 0x0016);
const gdcm::Tag kModality(0x0008, 0x0060);
const gdcm::Tag kSeriesDescription(0x0008, 0x103e);
const gdcm::Tag kSeriesUid(0x0020, 0x000e);
const gdcm::Tag kImagePosition(0x0020, 0x0032);
const gdcm::Tag kImageOrientation(0x0020, 0x0037);
const gdcm::Tag kRows(0x0028, 0x0010);
const gdcm::Tag kColumns(0x0028, 0x0011);
const gdcm::Tag kPixelSpacing(0x0028, 0x0030);
const gdcm::Tag kNumberOfFrames(0x0028, 0x0008);
const gdcm::Tag kFrameOfReferenceUid(0x0020, 0x0052);
const gdcm::Tag kSeriesNumber(0x0020, 0x0011);
const gdcm::Tag kBitsAllocated(0x0028, 0x0100);
const gdcm::Tag kPixelRepresentation(0x0028, 0x0103);

std::string trimmed(const char* s) {
    if (!s) return {};
    std::string t(s);
    while (!t.empty() && (t.back() == ' ' || t.back() == '\0')) t.pop_back();
    while (!t.empty() && t.front() == ' ') t.erase(t.begin());
    return t;
}

/// Parse a DICOM multi-value decimal string "a\b\c".
std::vector<double> parseDs(const char* s) {
    std::vector<double> out;
    if (!s) return out;
    std::string item;
    std::istringstream in(s);
    while (std::getline(in, item, '\\')) {
        try {
            out.push_back(std::stod(item));
        } catch (const std::exception&) {
            return {};
        }
    }
    return out;
}

/// A slice's name in messages: its file, and its frame in a multi-frame file.
std::string frameName(const std::string& file, int frame) {
    return frame < 0 ? file : file + " (frame " + std::to_string(frame + 1) + ")";
}

/// A stored rescale (slope, intercept) from an Enhanced CT frame's functional groups.
using Rescale = std::optional<std::pair<double, double>>;

/// One slice of a series: a classic single-frame file, or a frame of a multi-frame file.
struct SliceFile {
    std::string path;
    int frame = -1;   ///< 0-based frame of a multi-frame file; -1: a single-frame file
    Rescale rescale;  ///< the frame's own rescale (multi-frame), else the file's tags
    std::vector<double> iop, ps, ipp;  ///< its ImageOrientationPatient, PixelSpacing, ImagePositionPatient as read
    std::string name() const { return frameName(path, frame); }
    Vec3d position;
    double along = 0.0;  ///< position along the slice normal
    Vec3d shift{0.0};    ///< in-plane offset of its position from the first slice's
};

/// A NumberOfFrames value as a count in 1..65535; 0 if it is not one.
int frameCount(const std::string& text) {
    try {
        std::size_t used = 0;
        const int n = std::stoi(text, &used);
        return used == text.size() && n >= 1 && n <= 65535 ? n : 0;
    } catch (const std::exception&) {
        return 0;
    }
}

const gdcm::Tag kSharedGroups(0x5200, 0x9229);
const gdcm::Tag kPerFrameGroups(0x5200, 0x9230);
const gdcm::Tag kPlanePosition(0x0020, 0x9113);
const gdcm::Tag kPlaneOrientation(0x0020, 0x9116);
const gdcm::Tag kPixelMeasures(0x0028, 0x9110);
const gdcm::Tag kPixelValueTransformation(0x0028, 0x9145);
const gdcm::Tag kRescaleIntercept(0x0028, 0x1052);
const gdcm::Tag kRescaleSlope(0x0028, 0x1053);
const gdcm::Tag kPixelData(0x7fe0, 0x0010);

/// The text of tag `t` in `d` (empty when absent).
std::string textOf(const gdcm::DataSet& d, const gdcm::Tag& t) {
    if (!d.FindDataElement(t)) return {};
    const gdcm::ByteValue* bv = d.GetDataElement(t).GetByteValue();
    return bv ? trimmed(std::string(bv->GetPointer(), bv->GetLength()).c_str()) : std::string();
}

/// The first item of sequence `t` in `d`, if there is one.
std::optional<gdcm::DataSet> firstItem(const gdcm::DataSet& d, const gdcm::Tag& t) {
    if (!d.FindDataElement(t)) return std::nullopt;
    const gdcm::SmartPointer<gdcm::SequenceOfItems> sq = d.GetDataElement(t).GetValueAsSQ();
    if (!sq || sq->GetNumberOfItems() < 1) return std::nullopt;
    return sq->GetItem(1).GetNestedDataSet();
}

/// The frames of a multi-frame file (`count` from its NumberOfFrames), from its functional
/// groups (PS3.3 C.7.6.16): each frame's own group, else the shared one, else the top-level tag.
void appendMultiFrame(const std::string& file, const std::string& count, std::vector<SliceFile>& frames) {
    const int n = frameCount(count);
    if (n == 0)
        throw InvalidInput(file + ": NumberOfFrames (0028,0008) is not a count in 1..65535 ('" + count + "')");
    gdcm::Reader reader;
    reader.SetFileName(file.c_str());
    const AbortGuard guard(file);  // reading the header and parsing its sequences
    if (!reader.ReadUpToTag(kPixelData)) throw IoError(file, "cannot read the multi-frame DICOM header");
    const gdcm::DataSet& ds = reader.GetFile().GetDataSet();
    gdcm::SmartPointer<gdcm::SequenceOfItems> perFrame;
    if (ds.FindDataElement(kPerFrameGroups)) perFrame = ds.GetDataElement(kPerFrameGroups).GetValueAsSQ();
    const std::size_t items = perFrame ? perFrame->GetNumberOfItems() : 0;
    if (items != std::size_t(n))
        throw InvalidInput(file + ": a multi-frame image of " + std::to_string(n) +
                           " frames needs one PerFrameFunctionalGroupsSequence (5200,9230) item per frame, "
                           "it has " + std::to_string(items) +
                           " (expected an Enhanced CT file, or one slice per file)");
    const std::optional<gdcm::DataSet> shared = firstItem(ds, kSharedGroups);
    for (int f = 0; f < n; ++f) {
        const gdcm::DataSet& own = perFrame->GetItem(std::size_t(f) + 1).GetNestedDataSet();
        const auto value = [&](const gdcm::Tag& group, const gdcm::Tag& tag) {
            for (const gdcm::DataSet* d : {&own, shared ? &*shared : nullptr}) {
                if (!d) continue;
                if (const auto g = firstItem(*d, group)) {
                    const std::string v = textOf(*g, tag);
                    if (!v.empty()) return v;
                }
            }
            return textOf(ds, tag);
        };
        SliceFile t;
        t.path = file;
        t.frame = f;
        t.ipp = parseDs(value(kPlanePosition, kImagePosition).c_str());
        t.iop = parseDs(value(kPlaneOrientation, kImageOrientation).c_str());
        t.ps = parseDs(value(kPixelMeasures, kPixelSpacing).c_str());
        // A rescale that is there but cannot be read is refused: defaulting it would shift every HU.
        const auto rescaleTag = [&](const gdcm::Tag& tag, const char* name, double fallback, bool& present) {
            const std::string text = value(kPixelValueTransformation, tag);
            present = present || !text.empty();
            if (text.empty()) return fallback;
            const auto v = parseDs(text.c_str());
            if (v.size() != 1 || !std::isfinite(v[0]))
                throw InvalidInput(t.name() + ": " + name + " is not one number ('" + text + "')");
            return v[0];
        };
        bool present = false;
        const double slope = rescaleTag(kRescaleSlope, "RescaleSlope (0028,1053)", 1.0, present);
        const double intercept = rescaleTag(kRescaleIntercept, "RescaleIntercept (0028,1052)", 0.0, present);
        if (present) t.rescale = std::make_pair(slope, intercept);
        frames.push_back(std::move(t));
    }
}

/// A library's message on one line (GDCM's span several).
std::string oneLine(const char* what) {
    std::string t = what ? what : "";
    std::replace(t.begin(), t.end(), '\n', ' ');
    return trimmed(t.c_str());
}

/// Enhanced CT and Legacy Converted Enhanced CT Image Storage: frames placed by functional groups.
bool enhancedClass(const std::string& sopClass) {
    return sopClass == "1.2.840.10008.5.1.4.1.1.2.1" || sopClass == "1.2.840.10008.5.1.4.1.1.2.2";
}

/// A file whose frames are placed by functional groups: more than one frame, or an enhanced
/// class (which may hold a single frame, its geometry still in the groups).
bool isMultiFrame(const gdcm::Scanner& scanner, const std::string& f) {
    const std::string count = trimmed(scanner.GetValue(f.c_str(), kNumberOfFrames));
    return (!count.empty() && count != "1") || enhancedClass(trimmed(scanner.GetValue(f.c_str(), kSopClassUid)));
}

/// The slices a file holds (its NumberOfFrames where that is a count, else 1).
std::size_t framesIn(const gdcm::Scanner& scanner, const std::string& f) {
    return std::size_t(std::max(1, frameCount(trimmed(scanner.GetValue(f.c_str(), kNumberOfFrames)))));
}

std::string filesAndSlices(std::size_t files, std::size_t slices) {
    std::string t = std::to_string(files) + (files == 1 ? " file" : " files");
    if (slices != files) t += ", " + std::to_string(slices) + " slices";
    return t;
}

/// GDCM's region reader, with the state of its stream: its raw read does not say when the
/// pixel data ends before the frame asked for.
class FrameReader final : public gdcm::ImageRegionReader {
public:
    bool streamGood() const {
        const std::istream* in = GetStreamPtr();
        return in && in->good();
    }
};

class DicomSliceSource final : public SliceSource {
public:
    DicomSliceSource(const std::string& path, const std::string& wantedSeries, std::optional<double> voxelSize) {
        std::error_code ec;
        if (!fs::exists(path, ec)) throw IoError(path, "no such file or folder");
        std::string folder = path, onlySeriesOf;
        if (!fs::is_directory(path, ec)) {
            folder = fs::path(path).parent_path().string();
            if (folder.empty()) folder = ".";
            onlySeriesOf = path;
        }
        mHeader.path = path;
        mHeader.format = CtFormat::Dicom;

        gdcm::Directory dir;
        dir.Load(folder, true);
        if (dir.GetFilenames().empty()) throw InvalidInput(folder + ": folder holds no files (expected a DICOM series)");
        // Only DICOM Part 10 files ("DICM" after the 128-byte preamble; every CT scanner and PACS
        // export writes them). Debian's GDCM is built with assertions, and its path for older
        // preamble-less files aborts the process on malformed input (found by fuzz_dicom).
        std::vector<std::string> files;
        std::size_t skipped = 0;
        for (const auto& f : dir.GetFilenames()) {
            char magic[4] = {0, 0, 0, 0};
            std::ifstream in(f, std::ios::binary);
            in.seekg(128);
            in.read(magic, 4);
            if (in && std::memcmp(magic, "DICM", 4) == 0)
                files.push_back(f);
            else
                ++skipped;
        }
        if (files.empty())
            throw InvalidInput(folder + ": no DICOM Part 10 file (\"DICM\" at byte 128) among its " +
                               std::to_string(skipped) + " files (expected a DICOM series)");
        if (skipped)
            mHeader.notes.push_back(std::to_string(skipped) + " file(s) in " + folder +
                                    " are not DICOM Part 10 files and were ignored");

        gdcm::Scanner scanner;
        for (const auto& t : {kSopClassUid, kModality, kSeriesDescription, kSeriesUid, kImagePosition,
                              kImageOrientation, kRows, kColumns, kPixelSpacing, kNumberOfFrames,
                              kFrameOfReferenceUid, kSeriesNumber, kBitsAllocated, kPixelRepresentation})
            scanner.AddTag(t);
        bool scanned = false;
        {
            const AbortGuard guard(folder);
            scanned = scanner.Scan(files);
        }
        if (!scanned) throw IoError(folder, "cannot scan the folder for DICOM files");

        // Series by SeriesInstanceUID. Anonymisers and research exports can leave it empty (ITK
        // and 3D Slicer still load such series): files without one are grouped by what a series
        // shares instead, its frame of reference, series number, orientation, pixel spacing and
        // size, under a key that names them.
        const auto seriesKey = [&](const std::string& f) {
            const std::string uid = trimmed(scanner.GetValue(f.c_str(), kSeriesUid));
            if (!uid.empty()) return uid;
            const auto get = [&](const gdcm::Tag& t) { return trimmed(scanner.GetValue(f.c_str(), t)); };
            return "(no SeriesInstanceUID: FrameOfReferenceUID '" + get(kFrameOfReferenceUid) + "', SeriesNumber '" +
                   get(kSeriesNumber) + "', orientation '" + get(kImageOrientation) + "', spacing '" + get(kPixelSpacing) +
                   "', " + get(kColumns) + " x " + get(kRows) + ")";
        };
        std::map<std::string, std::vector<std::string>> bySeries;
        std::map<std::string, std::string> modalityOf;
        std::map<std::string, std::size_t> slicesOf;  // a multi-frame file counts its frames
        std::size_t dicomFiles = 0;
        for (const auto& f : files) {
            if (!scanner.IsKey(f.c_str())) continue;
            ++dicomFiles;
            const std::string uid = seriesKey(f);
            bySeries[uid].push_back(f);
            modalityOf[uid] = trimmed(scanner.GetValue(f.c_str(), kModality));
            slicesOf[uid] += framesIn(scanner, f);
        }
        if (dicomFiles == 0)
            throw InvalidInput(folder + ": no DICOM files found (" + std::to_string(files.size()) +
                               " other files)");

        std::string chosen;
        if (!onlySeriesOf.empty()) {
            if (!scanner.IsKey(onlySeriesOf.c_str()))
                throw InvalidInput(onlySeriesOf + ": not a DICOM file");
            chosen = seriesKey(onlySeriesOf);
        } else if (!wantedSeries.empty()) {
            if (!bySeries.count(wantedSeries)) {
                std::string list;
                for (const auto& [uid, f] : bySeries)
                    list += "\n  " + uid + " (" + modalityOf[uid] + ", " + filesAndSlices(f.size(), slicesOf[uid]) + ")";
                throw InvalidInput(folder + ": no series with --series " + wantedSeries +
                                   "; series found:" + list);
            }
            chosen = wantedSeries;
        } else {
            std::size_t best = 0;
            std::string found;
            for (const auto& [uid, f] : bySeries) {
                found += " " + (modalityOf[uid].empty() ? std::string("?") : modalityOf[uid]) + "(" +
                         std::to_string(f.size()) + ")";
                if (modalityOf[uid] == "CT" && slicesOf[uid] > best) {  // the most slices
                    best = slicesOf[uid];
                    chosen = uid;
                }
            }
            if (best == 0)
                throw InvalidInput(folder + ": no CT series (modality CT) found; series found:" +
                                   found);
            for (const auto& [uid, f] : bySeries)
                if (uid != chosen)
                    mHeader.notes.push_back("ignored series " + uid + " (" + modalityOf[uid] + ", " +
                                            filesAndSlices(f.size(), slicesOf[uid]) + "); use --series");
        }
        if (modalityOf[chosen] != "CT")
            mHeader.notes.push_back("series modality is '" + modalityOf[chosen] + "', not CT");
        mHeader.seriesUid = chosen;
        if (!chosen.empty() && chosen.front() == '(')
            mHeader.notes.push_back("the series has no SeriesInstanceUID: its files were grouped by frame of reference, "
                                    "series number, orientation, pixel spacing and size");

        // The frames of the series, each with its orientation, pixel spacing and position: one
        // per classic CT file, and every frame of a multi-frame (Enhanced CT) file, from its
        // functional groups. All must agree on size, spacing and orientation.
        const auto& members = bySeries[chosen];
        const std::string& first = members.front();
        const std::string rows = trimmed(scanner.GetValue(first.c_str(), kRows));
        const std::string cols = trimmed(scanner.GetValue(first.c_str(), kColumns));
        for (const auto& f : members) {
            if (trimmed(scanner.GetValue(f.c_str(), kRows)) != rows ||
                trimmed(scanner.GetValue(f.c_str(), kColumns)) != cols)
                throw InvalidInput(folder + ": mixed image sizes in series " + chosen + " (" + f +
                                   " differs from " + first + ")");
            if (isMultiFrame(scanner, f)) {
                const std::string count = trimmed(scanner.GetValue(f.c_str(), kNumberOfFrames));
                try {
                    appendMultiFrame(f, count.empty() ? "1" : count, mSlices);
                } catch (const InvalidInput&) {
                    throw;
                } catch (const IoError&) {
                    throw;
                } catch (const std::exception& e) {  // GDCM's own, on a damaged header or sequence
                    throw IoError(f, "cannot read the multi-frame DICOM header (" + oneLine(e.what()) + ")");
                }
                ++mMultiFrameFiles;
                continue;
            }
            SliceFile t;
            t.path = f;
            t.iop = parseDs(scanner.GetValue(f.c_str(), kImageOrientation));
            t.ps = parseDs(scanner.GetValue(f.c_str(), kPixelSpacing));
            t.ipp = parseDs(scanner.GetValue(f.c_str(), kImagePosition));
            mSlices.push_back(std::move(t));
        }
        const SliceFile& f0 = mSlices.front();
        const std::vector<double> iop = f0.iop, ps = f0.ps;
        if (iop.size() != 6) throw InvalidInput(f0.name() + ": missing or bad ImageOrientationPatient");
        if (ps.size() != 2) throw InvalidInput(f0.name() + ": missing or bad PixelSpacing");
        mHeader.description = trimmed(scanner.GetValue(first.c_str(), kSeriesDescription));
        const Vec3d rowDir(iop[0], iop[1], iop[2]), colDir(iop[3], iop[4], iop[5]);
        const Vec3d normal = rowDir.cross(colDir);
        if (std::abs(normal.length() - 1.0) > 1e-3)
            throw InvalidInput(f0.name() + ": ImageOrientationPatient is not two orthonormal vectors");
        for (auto& t : mSlices) {
            bool same = t.iop.size() == 6 && t.ps.size() == 2;
            for (std::size_t i = 0; same && i < 6; ++i) same = std::abs(t.iop[i] - iop[i]) < 1e-4;
            if (!same)
                throw InvalidInput(folder + ": mixed orientations in series " + chosen + " (" + t.name() +
                                   " differs from " + f0.name() + ")");
            if (std::abs(t.ps[0] - ps[0]) > 1e-4 || std::abs(t.ps[1] - ps[1]) > 1e-4)
                throw InvalidInput(folder + ": mixed pixel spacing in series " + chosen + " (" + t.name() +
                                   " differs from " + f0.name() + ")");
            if (t.ipp.size() != 3)
                throw InvalidInput(t.name() + ": missing or bad ImagePositionPatient" +
                                   (t.frame >= 0 ? " (expected in PlanePositionSequence (0020,9113) of its per-frame functional group)"
                                                 : ""));
            t.position = Vec3d(t.ipp[0], t.ipp[1], t.ipp[2]);
            t.along = t.position.dot(normal);
        }
        if (mSlices.size() < 2)
            throw InvalidInput(folder + ": series " + chosen +
                               " has only one slice; a volume needs at least 2");
        std::sort(mSlices.begin(), mSlices.end(),
                  [](const SliceFile& a, const SliceFile& b) { return a.along < b.along; });
        std::vector<double> gaps;
        for (std::size_t i = 1; i < mSlices.size(); ++i) {
            const double gap = mSlices[i].along - mSlices[i - 1].along;
            if (gap < 1e-3) {
                throw InvalidInput(folder + ": duplicate slice position " +
                                   formatNumber(mSlices[i].along) + " mm (" + mSlices[i - 1].name() +
                                   " and " + mSlices[i].name() + ")");
            }
            gaps.push_back(gap);
        }
        // Each slice's in-plane offset from the first: non-zero when the slices do not stack along
        // their normal (gantry tilt, a sheared series).
        double farthestShift = 0.0;
        for (auto& sl : mSlices) {
            const Vec3d d = sl.position - mSlices.front().position;
            sl.shift = d - normal * d.dot(normal);
            farthestShift = std::max(farthestShift, sl.shift.length());
        }
        // Tilted when some slice lies off the stack by more than a twentieth of a pixel (IPP
        // rounding stays far below); the angle from the last slice's offset over the stack.
        const bool tilted = farthestShift > 0.05 * std::min(ps[0], ps[1]);
        const double largestShift =
            mSlices.back().shift.length() / std::max(1e-9, mSlices.back().along - mSlices.front().along);
        std::vector<double> sorted = gaps;
        std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
        const double spacing = sorted[sorted.size() / 2];
        bool uniform = true;
        double smallestGap = spacing, largestGap = spacing;
        for (std::size_t i = 0; i < gaps.size(); ++i) {
            smallestGap = std::min(smallestGap, gaps[i]);
            largestGap = std::max(largestGap, gaps[i]);
            if (std::abs(gaps[i] - spacing) <= 0.01 * spacing + 1e-3) continue;
            uniform = false;
            const double ratio = gaps[i] / spacing;
            const auto usual = [&](std::size_t g) { return std::abs(gaps[g] - spacing) <= 0.01 * spacing + 1e-3; };
            // A lone gap of a whole number of spacings between usual ones is a slice that is not
            // there, not a change of spacing (that is a run of equal gaps): interpolating across it
            // would invent the anatomy in between.
            const bool alone = (i == 0 || usual(i - 1)) && (i + 1 == gaps.size() || usual(i + 1));
            if (alone && ratio > 1.5 && std::abs(ratio - std::round(ratio)) < 0.05) {
                std::ostringstream msg;
                msg << folder << ": missing slice(s): gap of " << gaps[i] << " mm between " << mSlices[i].along
                    << " and " << mSlices[i + 1].along << " mm along the normal, expected " << spacing << " mm";
                throw InvalidInput(msg.str());
            }
        }

        VolumeGeometry& g = mHeader.geometry;
        const auto dimension = [&](const std::string& text, const char* tag) {
            try {
                std::size_t used = 0;
                const long long v = std::stoll(text, &used);
                if (v > 0 && v <= 65535) return std::int64_t(v);
            } catch (const std::exception&) {
            }
            throw InvalidInput(mHeader.path + ": DICOM " + tag + " is missing or not a size in 1..65535 ('" + text + "')");
        };
        g.dims[0] = dimension(cols, "Columns (0028,0011)");
        g.dims[1] = dimension(rows, "Rows (0028,0010)");
        g.dims[2] = std::int64_t(mSlices.size());
        // PixelSpacing is (row spacing, column spacing): between rows = along j, columns = i.
        g.spacing = Vec3d(ps[1], ps[0], spacing);
        mPixel = Vec3d(ps[1], ps[0], 0.0);
        mRow = rowDir;
        mCol = colDir;
        if (tilted || !uniform) {
            // A regular stack along the normal, every h mm (the cubic voxel size the load will
            // use, so that it resamples no further along k): each of its slices is the linear
            // interpolation, along the normal, of the two real slices around it, each sampled
            // bilinearly where the stack's column meets it.
            // An invalid --voxel-size is left to the load to refuse, naming the option.
            const bool given = voxelSize && std::isfinite(*voxelSize) && *voxelSize > 0.0;
            const double h = given ? *voxelSize : std::min({ps[0], ps[1], smallestGap});
            mStep = h;
            const double length = mSlices.back().along - mSlices.front().along;
            g.spacing[2] = h;
            const double slices = std::floor(length / h + 1e-4) + 1;
            if (!(slices <= 65535.0))
                throw InvalidInput(folder + ": resampling the series onto a regular stack every " + formatNumber(h) +
                                   " mm would give " + formatNumber(slices) + " slices (more than 65535); give a larger --voxel-size");
            g.dims[2] = std::int64_t(slices);
            std::ostringstream note;
            note << "slices resampled onto a regular stack every " << formatNumber(h) << " mm along their normal (";
            if (tilted) {
                char angle[32];
                std::snprintf(angle, sizeof angle, "%.1f", std::atan(largestShift) * 180.0 / M_PI);
                note << "gantry tilt of " << angle << "°: the slices do not stack along their normal";
            }
            if (tilted && !uniform) note << "; ";
            if (!uniform)
                note << "the slice spacing varies from " << formatNumber(smallestGap) << " to " << formatNumber(largestGap)
                     << " mm";
            note << "), linearly between the two nearest slices along the normal, bilinearly within them";
            mHeader.notes.push_back(note.str());
        }
        g.origin = mSlices.front().position;
        for (int r = 0; r < 3; ++r) {
            g.direction(r, 0) = rowDir[r];
            g.direction(r, 1) = colDir[r];
            g.direction(r, 2) = normal[r];
        }
        mHeader.orientationSource = mMultiFrameFiles ? "the per-frame functional groups' ImageOrientationPatient/ImagePositionPatient"
                                                     : "ImageOrientationPatient/ImagePositionPatient";
        if (mStep > 0.0) mHeader.orientationSource += ", resampled onto a regular stack";
        {
            // What the pixels are stored as, from the first slice's tags (readSlice checks each).
            const std::string bits = trimmed(scanner.GetValue(first.c_str(), kBitsAllocated));
            const bool isSigned = trimmed(scanner.GetValue(first.c_str(), kPixelRepresentation)) == "1";
            if (bits == "8") mHeader.storedType = isSigned ? "int8" : "uint8";
            if (bits == "16") mHeader.storedType = isSigned ? "int16" : "uint16";
            if (bits == "32") mHeader.storedType = isSigned ? "int32" : "uint32";
        }
        {
            std::vector<std::string> files;
            for (const auto& sl : mSlices) files.push_back(sl.path);
            std::sort(files.begin(), files.end());
            mHeader.fileCount = std::int64_t(std::unique(files.begin(), files.end()) - files.begin());
        }
        if (mMultiFrameFiles)
            mHeader.notes.push_back(std::to_string(mSlices.size()) + " slices read as the frames of " +
                                    std::to_string(mMultiFrameFiles) +
                                    " multi-frame file(s), positioned by their per-frame functional groups");
        g.validate(folder);
    }

    const CtHeader& header() const override { return mHeader; }

    void readSlice(std::int64_t k, float* out) override {
        if (mStep <= 0.0) {
            readFileSlice(std::size_t(k), out);
            return;
        }
        // The regular stack: between the real slices a and a + 1 around z.
        const double z = mSlices.front().along + double(k) * mStep;
        std::size_t a = 0;
        while (a + 2 < mSlices.size() && mSlices[a + 1].along <= z + 1e-9) ++a;
        const double span = mSlices[a + 1].along - mSlices[a].along;
        const double w = std::clamp((z - mSlices[a].along) / span, 0.0, 1.0);
        const auto& d = mHeader.geometry.dims;
        const std::size_t count = std::size_t(d[0] * d[1]);
        std::fill(out, out + count, 0.0f);
        for (const std::size_t r : {a, a + 1}) {
            const double weight = r == a ? 1.0 - w : w;
            if (weight <= 0.0) continue;
            const std::vector<float>& pixels = cachedSlice(r);
            // Where the stack's column (i, j) meets slice r: its in-plane offset, in pixels.
            const double du = mSlices[r].shift.dot(mRow) / mPixel[0], dv = mSlices[r].shift.dot(mCol) / mPixel[1];
            for (std::int64_t j = 0; j < d[1]; ++j)
                for (std::int64_t i = 0; i < d[0]; ++i)
                    out[std::size_t(j * d[0] + i)] += float(weight * bilinear(pixels, double(i) - du, double(j) - dv));
        }
    }

private:
    /// Slice `r` of the files, decoded (the last two are kept: the stack reads them in order).
    const std::vector<float>& cachedSlice(std::size_t r) {
        for (auto& c : mCache)
            if (c.first == r) return c.second;
        auto& slot = mCache[mNextSlot];
        mNextSlot = 1 - mNextSlot;
        const auto& d = mHeader.geometry.dims;
        slot.second.resize(std::size_t(d[0] * d[1]));
        slot.first = std::size_t(-1);
        readFileSlice(r, slot.second.data());
        slot.first = r;
        return slot.second;
    }

    /// A slice's value at pixel position (u, v), bilinear; air (−1000 HU) outside the image.
    double bilinear(const std::vector<float>& p, double u, double v) const {
        const auto& d = mHeader.geometry.dims;
        const double fu = std::floor(u + 1e-9), fv = std::floor(v + 1e-9);
        const double tu = std::max(0.0, u - fu), tv = std::max(0.0, v - fv);
        const auto at = [&](std::int64_t x, std::int64_t y) {
            return x < 0 || y < 0 || x >= d[0] || y >= d[1] ? -1000.0 : double(p[std::size_t(y * d[0] + x)]);
        };
        const auto x = std::int64_t(fu), y = std::int64_t(fv);
        double value = (1 - tu) * (1 - tv) * at(x, y);
        if (tu > 0) value += tu * (1 - tv) * at(x + 1, y);
        if (tv > 0) value += (1 - tu) * tv * at(x, y + 1);
        if (tu > 0 && tv > 0) value += tu * tv * at(x + 1, y + 1);
        return value;
    }

    void readFileSlice(std::size_t k, float* out) {
        const SliceFile& s = mSlices.at(k);
        const AbortGuard guard(s.name());  // reading and decoding
        if (s.frame >= 0) {
            readFrame(s, out);
            return;
        }
        gdcm::ImageReader reader;
        reader.SetFileName(s.path.c_str());
        if (!reader.Read()) throw IoError(s.path, "cannot read DICOM image (corrupt or truncated)");
        const gdcm::Image& image = reader.GetImage();
        checkImage(image, s.name());
        std::vector<char> buffer(image.GetBufferLength());
        if (!image.GetBuffer(buffer.data()))
            throw IoError(s.path, "cannot decode pixel data (unsupported or corrupt compression)");
        toHu(image, buffer, image.GetSlope(), image.GetIntercept(), s.name(), out);
    }

    /// One frame of a multi-frame file, decoded on its own (GDCM's region reader: the file's
    /// header is read once, each frame's pixels when asked for).
    void readFrame(const SliceFile& s, float* out) {
        std::vector<char> buffer;
        try {
            if (!mFrameReader || mFrameReaderPath != s.path) {
                mFrameReader.reset();
                auto reader = std::make_unique<FrameReader>();
                reader->SetFileName(s.path.c_str());
                if (!reader->ReadInformation()) throw IoError(s.path, "cannot read the multi-frame DICOM image");
                mFrameReader = std::move(reader);
                mFrameReaderPath = s.path;
            }
            checkImage(mFrameReader->GetImage(), s.name());
            const auto& d = mHeader.geometry.dims;
            gdcm::BoxRegion box;
            box.SetDomain(0, unsigned(d[0] - 1), 0, unsigned(d[1] - 1), unsigned(s.frame), unsigned(s.frame));
            mFrameReader->SetRegion(box);
            buffer.resize(mFrameReader->ComputeBufferLength());
            if (buffer.empty()) throw IoError(s.name(), "the frame has no pixels");
            if (mWholePath == s.path) {
                wholeFrame(s, buffer);
            } else if (!mFrameReader->ReadIntoBuffer(buffer.data(), buffer.size())) {
                // GDCM decodes a frame on its own only from one fragment; DICOM lets a frame
                // span several (PS3.5 A.4). Then the whole image is decoded once and kept.
                if (!mFrameReader->GetFile().GetHeader().GetDataSetTransferSyntax().IsEncapsulated())
                    throw IoError(s.name(), "cannot read the frame's pixel data");
                gdcm::ImageReader whole;
                whole.SetFileName(s.path.c_str());
                if (!whole.Read()) throw IoError(s.path, "cannot read the multi-frame DICOM image");
                mWhole.assign(whole.GetImage().GetBufferLength(), 0);
                if (mWhole.empty() || !whole.GetImage().GetBuffer(mWhole.data())) {
                    mWhole.clear();
                    throw IoError(s.name(), "cannot decode the frame's pixel data (unsupported or corrupt compression)");
                }
                mWholePath = s.path;
                wholeFrame(s, buffer);
            }
            if (mWholePath != s.path && !mFrameReader->streamGood())
                throw IoError(s.name(), "the pixel data ends before this frame (a truncated file, or NumberOfFrames "
                                        "larger than the frames stored)");
        } catch (const InvalidInput&) {
            mFrameReader.reset();
            throw;
        } catch (const IoError&) {
            mFrameReader.reset();
            throw;
        } catch (const std::exception& e) {  // GDCM's own, e.g. on a damaged fragment table
            mFrameReader.reset();
            throw IoError(s.name(), "cannot read the frame's pixel data (" + oneLine(e.what()) + ")");
        }
        const gdcm::Image& image = mFrameReader->GetImage();
        const auto rescale = s.rescale.value_or(std::make_pair(image.GetSlope(), image.GetIntercept()));
        toHu(image, buffer, rescale.first, rescale.second, s.name(), out);
    }

    /// Frame `s.frame` of the whole decoded image `mWhole` into `buffer` (one frame's bytes).
    void wholeFrame(const SliceFile& s, std::vector<char>& buffer) const {
        const std::size_t from = std::size_t(s.frame) * buffer.size();
        if (from + buffer.size() > mWhole.size())
            throw IoError(s.name(), "the decoded pixel data ends before this frame");
        std::memcpy(buffer.data(), mWhole.data() + from, buffer.size());
    }

    /// An image a CT slice can come from: this series' size, one grey sample per pixel.
    void checkImage(const gdcm::Image& image, const std::string& where) const {
        const auto& d = mHeader.geometry.dims;
        if (image.GetNumberOfDimensions() < 2 || image.GetColumns() != unsigned(d[0]) ||
            image.GetRows() != unsigned(d[1]))
            throw InvalidInput(where + ": image size differs from the rest of the series");
        const gdcm::PhotometricInterpretation& pi = image.GetPhotometricInterpretation();
        if (pi != gdcm::PhotometricInterpretation::MONOCHROME2 &&
            pi != gdcm::PhotometricInterpretation::MONOCHROME1)
            throw InvalidInput(where + ": photometric interpretation " + pi.GetString() +
                               " is not a CT image (expected MONOCHROME2)");
        if (image.GetPixelFormat().GetSamplesPerPixel() != 1)
            throw InvalidInput(where + ": more than one sample per pixel; not a CT image");
    }

    /// Decoded stored values of one slice (`buffer`) to HU in `out`.
    void toHu(const gdcm::Image& image, std::vector<char>& buffer, double slope, double intercept,
              const std::string& where, float* out) {
        const gdcm::PixelFormat pf = image.GetPixelFormat();
        const auto& d = mHeader.geometry.dims;
        const std::int64_t count = d[0] * d[1];
        const unsigned bytes = pf.GetBitsAllocated() / 8;
        if (bytes == 0 || buffer.size() < std::size_t(count) * bytes)
            throw InvalidInput(where + ": pixel data is shorter than rows x columns");
        const bool isSigned = pf.GetPixelRepresentation() == 1;
        const unsigned stored = pf.GetBitsStored();
        std::string type;
        if (bytes == 1) type = isSigned ? "int8" : "uint8";
        if (bytes == 2) type = isSigned ? "int16" : "uint16";
        if (bytes == 4) type = isSigned ? "int32" : "uint32";
        if (type.empty())
            throw InvalidInput(where + ": " + std::to_string(pf.GetBitsAllocated()) +
                               " bits allocated per pixel is not supported");
        if (mHeader.storedType.empty()) mHeader.storedType = type;
        // Bits above BitsStored may hold overlays: mask them, then sign-extend.
        if (bytes == 2 && stored > 0 && stored < 16) {
            auto* v = reinterpret_cast<std::uint16_t*>(buffer.data());
            const std::uint16_t mask = std::uint16_t((1u << stored) - 1u);
            for (std::int64_t i = 0; i < count; ++i) {
                std::uint16_t x = std::uint16_t(v[i] & mask);
                if (isSigned && (x & (1u << (stored - 1)))) x = std::uint16_t(x | ~mask);
                v[i] = x;
            }
        }
        storedToHu(buffer.data(), type, count, slope, intercept, out, where);
    }

    CtHeader mHeader;
    std::vector<SliceFile> mSlices;
    Vec3d mRow{1, 0, 0}, mCol{0, 1, 0}, mPixel{1, 1, 0};  ///< the row and column directions, pixel sizes
    double mStep = 0.0;  ///< > 0: the regular stack's spacing (tilted or irregular series)
    std::array<std::pair<std::size_t, std::vector<float>>, 2> mCache{{{std::size_t(-1), {}}, {std::size_t(-1), {}}}};
    int mNextSlot = 0;
    std::size_t mMultiFrameFiles = 0;
    std::unique_ptr<FrameReader> mFrameReader;  ///< the multi-frame file being read
    std::string mFrameReaderPath;
    std::vector<char> mWhole;  ///< a multi-frame file decoded whole (frames over several fragments)
    std::string mWholePath;
};

template <std::uint16_t G, std::uint16_t E>
void putString(gdcm::DataSet& ds, const std::string& value) {
    gdcm::Attribute<G, E> at;
    at.SetValue(value.c_str());
    ds.Replace(at.GetAsDataElement());
}

/// A decimal string value (DS): at most 16 characters, as precise as fits.
std::string dsText(double v) {
    for (int digits = 12;; --digits) {
        char text[32];
        std::snprintf(text, sizeof text, "%.*g", digits, v);
        if (std::strlen(text) <= 16 || digits <= 6) return text;
    }
}

/// Element `t` holding `text` (backslash-separated values) as value representation `vr`,
/// padded to an even length.
gdcm::DataElement textElement(const gdcm::Tag& t, const gdcm::VR& vr, std::string text) {
    if (text.size() % 2) text += vr == gdcm::VR::UI ? '\0' : ' ';
    gdcm::DataElement de(t);
    de.SetVR(vr);
    de.SetByteValue(text.c_str(), std::uint32_t(text.size()));
    return de;
}

/// Sequence `t` of the given items.
gdcm::DataElement sequenceOf(const gdcm::Tag& t, const std::vector<gdcm::DataSet>& items) {
    gdcm::SmartPointer<gdcm::SequenceOfItems> sq = new gdcm::SequenceOfItems;
    sq->SetLengthToUndefined();
    for (const auto& nested : items) {
        gdcm::Item item;
        item.SetVLToUndefined();
        item.SetNestedDataSet(nested);
        sq->AddItem(item);
    }
    gdcm::DataElement de(t);
    de.SetVR(gdcm::VR::SQ);
    de.SetValue(*sq);
    de.SetVLToUndefined();
    return de;
}

/// A one-item sequence `t` holding `elements`.
gdcm::DataElement groupOf(const gdcm::Tag& t, std::initializer_list<gdcm::DataElement> elements) {
    gdcm::DataSet nested;
    for (const auto& e : elements) nested.Insert(e);
    return sequenceOf(t, {nested});
}

}  // namespace

std::unique_ptr<SliceSource> openDicomSource(const std::string& path, const std::string& seriesUid,
                                             std::optional<double> voxelSize) {
    return std::make_unique<DicomSliceSource>(path, seriesUid, voxelSize);
}

namespace {

/// The transfer syntax a compression option names.
gdcm::TransferSyntax::TSType compressedSyntax(DicomCompression c) {
    return c == DicomCompression::JpegLossless ? gdcm::TransferSyntax::JPEGLosslessProcess14_1
                                               : gdcm::TransferSyntax::JPEG2000Lossless;
}

/// Stored value of one voxel: unsigned 16 bit with RescaleIntercept −1024, as most scanners do.
std::uint16_t storedOf(float hu) {
    return std::uint16_t(std::clamp(detail::huToInt16(hu) + 1024, 0, 65535));
}

/// An uncompressed grey 16-bit image of `frames` frames holding `stored`.
gdcm::SmartPointer<gdcm::Image> imageOf(const VolumeGeometry& g, unsigned frames, const std::vector<std::uint16_t>& stored) {
    gdcm::SmartPointer<gdcm::Image> image = new gdcm::Image;
    image->SetNumberOfDimensions(frames > 1 ? 3 : 2);
    image->SetDimension(0, unsigned(g.dims[0]));
    image->SetDimension(1, unsigned(g.dims[1]));
    if (frames > 1) image->SetDimension(2, frames);
    image->SetPixelFormat(gdcm::PixelFormat(gdcm::PixelFormat::UINT16));
    image->SetPhotometricInterpretation(gdcm::PhotometricInterpretation::MONOCHROME2);
    gdcm::DataElement pixels(kPixelData);
    pixels.SetVR(gdcm::VR::OW);
    pixels.SetByteValue(reinterpret_cast<const char*>(stored.data()), std::uint32_t(stored.size() * 2));
    image->SetDataElement(pixels);
    image->SetTransferSyntax(gdcm::TransferSyntax::ExplicitVRLittleEndian);
    return image;
}

/// The tags every file of the written series shares (patient, study, series, frame of reference).
struct SeriesTags {
    std::string study, series, frame, description;
    void put(gdcm::DataSet& ds, const char* sopClass, const std::string& instance) const {
        putString<0x0008, 0x0016>(ds, sopClass);
        putString<0x0008, 0x0018>(ds, instance);
        putString<0x0008, 0x0060>(ds, "CT");
        putString<0x0008, 0x103e>(ds, description);
        putString<0x0010, 0x0010>(ds, "Phantom^ctfix");
        putString<0x0010, 0x0020>(ds, "CTFIX-PHANTOM");
        putString<0x0020, 0x000d>(ds, study);
        putString<0x0020, 0x000e>(ds, series);
        putString<0x0020, 0x0052>(ds, frame);
        gdcm::Attribute<0x0020, 0x0011> seriesNumber = {1};
        ds.Replace(seriesNumber.GetAsDataElement());
    }
};

/// One Enhanced CT Image Storage file (PS3.3 A.38) holding every slice as a frame: orientation,
/// pixel spacing and rescale in the shared functional groups, each frame's position in its own.
void writeEnhancedCt(const std::string& folder, const std::string& file, SliceSource& source, const CtWriteOptions& options,
                     const SeriesTags& tags, const std::string& instance, ProgressScope& scope) {
    const VolumeGeometry& g = source.header().geometry;
    const auto frames = std::size_t(g.dims[2]);
    const auto count = std::size_t(g.dims[0] * g.dims[1]);
    // Uncompressed pixel data longer than 0xfffffffe bytes has no length DICOM can give it.
    if (double(count) * double(frames) * 2.0 > double(0xfffffffeu))
        throw InvalidInput(folder + ": " + std::to_string(frames) + " frames of " + std::to_string(g.dims[0]) + " x " +
                           std::to_string(g.dims[1]) +
                           " pixels are more than one multi-frame DICOM file holds (4 GiB); write one file per slice");
    // Frame f of the file holds slice sliceOf[f] (in random order when shuffling).
    std::vector<std::size_t> sliceOf(frames), frameOf(frames);
    for (std::size_t k = 0; k < frames; ++k) sliceOf[k] = k;
    if (options.shuffleDicomNames) {
        std::mt19937_64 rng(options.seed);
        std::shuffle(sliceOf.begin(), sliceOf.end(), rng);
    }
    for (std::size_t f = 0; f < frames; ++f) frameOf[sliceOf[f]] = f;
    std::vector<std::uint16_t> stored(count * frames);
    std::vector<float> slice(count);
    for (std::size_t k = 0; k < frames; ++k) {
        scope.throwIfCancelled();
        source.readSlice(std::int64_t(k), slice.data());
        std::uint16_t* to = stored.data() + frameOf[k] * count;
        for (std::size_t v = 0; v < count; ++v) to[v] = storedOf(slice[v]);
        scope.setFraction(0.8 * double(k + 1) / double(frames));
    }
    gdcm::SmartPointer<gdcm::Image> image = imageOf(g, unsigned(frames), stored);
    gdcm::ImageChangeTransferSyntax change;
    const gdcm::Image* out = image;
    if (options.dicomCompression != DicomCompression::None) {
        change.SetTransferSyntax(compressedSyntax(options.dicomCompression));
        change.SetInput(*image);
        if (!change.Change()) throw IoError(folder, "cannot compress the multi-frame DICOM image");
        out = &change.GetOutput();
    }

    gdcm::Writer writer;
    gdcm::DataSet& ds = writer.GetFile().GetDataSet();
    writer.GetFile().GetHeader().SetDataSetTransferSyntax(out->GetTransferSyntax());
    tags.put(ds, "1.2.840.10008.5.1.4.1.1.2.1", instance);  // Enhanced CT Image Storage
    ds.Replace(textElement(gdcm::Tag(0x0008, 0x0008), gdcm::VR::CS, "DERIVED\\PRIMARY\\VOLUME\\NONE"));
    // One stack, its frames indexed by InStackPositionNumber (PS3.3 C.7.6.17), so that readers
    // that order frames by their dimension index (not only by position) find the stack order.
    const std::string organisation = gdcm::UIDGenerator().Generate();
    {
        gdcm::DataSet index;
        gdcm::Attribute<0x0020, 0x9165> pointer;
        pointer.SetValue(gdcm::Tag(0x0020, 0x9057));
        gdcm::Attribute<0x0020, 0x9167> group;
        group.SetValue(gdcm::Tag(0x0020, 0x9111));
        index.Insert(pointer.GetAsDataElement());
        index.Insert(group.GetAsDataElement());
        index.Insert(textElement(gdcm::Tag(0x0020, 0x9164), gdcm::VR::UI, organisation));
        ds.Replace(sequenceOf(gdcm::Tag(0x0020, 0x9222), {index}));
        ds.Replace(groupOf(gdcm::Tag(0x0020, 0x9221), {textElement(gdcm::Tag(0x0020, 0x9164), gdcm::VR::UI, organisation)}));
    }
    gdcm::Attribute<0x0020, 0x0013> instanceNumber = {1};
    ds.Replace(instanceNumber.GetAsDataElement());
    gdcm::Attribute<0x0028, 0x0002> samples = {1};
    ds.Replace(samples.GetAsDataElement());
    ds.Replace(textElement(gdcm::Tag(0x0028, 0x0004), gdcm::VR::CS, "MONOCHROME2"));
    ds.Replace(textElement(kNumberOfFrames, gdcm::VR::IS, std::to_string(frames)));
    gdcm::Attribute<0x0028, 0x0010> rows = {std::uint16_t(g.dims[1])};
    gdcm::Attribute<0x0028, 0x0011> columns = {std::uint16_t(g.dims[0])};
    gdcm::Attribute<0x0028, 0x0100> allocated = {16};
    gdcm::Attribute<0x0028, 0x0101> bits = {16};
    gdcm::Attribute<0x0028, 0x0102> high = {15};
    gdcm::Attribute<0x0028, 0x0103> representation = {0};
    for (const auto& e : {rows.GetAsDataElement(), columns.GetAsDataElement(), allocated.GetAsDataElement(),
                          bits.GetAsDataElement(), high.GetAsDataElement(), representation.GetAsDataElement()})
        ds.Replace(e);

    std::ostringstream orientation;
    for (int c = 0; c < 2; ++c)
        for (int r = 0; r < 3; ++r) orientation << (c || r ? "\\" : "") << dsText(g.direction(r, c));
    gdcm::DataSet shared;
    // PixelSpacing is (row spacing, column spacing): between rows = along j, columns = i.
    shared.Insert(groupOf(kPixelMeasures, {textElement(kPixelSpacing, gdcm::VR::DS,
                                                       dsText(g.spacing[1]) + "\\" + dsText(g.spacing[0])),
                                           textElement(gdcm::Tag(0x0018, 0x0050), gdcm::VR::DS, dsText(g.spacing[2]))}));
    shared.Insert(groupOf(kPlaneOrientation, {textElement(kImageOrientation, gdcm::VR::DS, orientation.str())}));
    shared.Insert(groupOf(kPixelValueTransformation, {textElement(kRescaleIntercept, gdcm::VR::DS, "-1024"),
                                                      textElement(kRescaleSlope, gdcm::VR::DS, "1"),
                                                      textElement(gdcm::Tag(0x0028, 0x1054), gdcm::VR::LO, "HU")}));
    shared.Insert(groupOf(gdcm::Tag(0x0018, 0x9329),
                          {textElement(gdcm::Tag(0x0008, 0x9007), gdcm::VR::CS, "DERIVED\\PRIMARY\\VOLUME\\NONE")}));
    ds.Replace(sequenceOf(kSharedGroups, {shared}));
    std::vector<gdcm::DataSet> perFrame(frames);
    for (std::size_t f = 0; f < frames; ++f) {
        const Vec3d pos = g.indexToWorld(Vec3d(0.0, 0.0, double(sliceOf[f])));
        gdcm::Attribute<0x0020, 0x9057> inStack = {std::uint32_t(sliceOf[f] + 1)};
        // DimensionIndexValues (UL, 1-n values): one, the stack position.
        const std::uint32_t position = std::uint32_t(sliceOf[f] + 1);
        gdcm::DataElement dimensionIndex(gdcm::Tag(0x0020, 0x9157));
        dimensionIndex.SetVR(gdcm::VR::UL);
        dimensionIndex.SetByteValue(reinterpret_cast<const char*>(&position), 4);
        perFrame[f].Insert(groupOf(gdcm::Tag(0x0020, 0x9111),
                                   {textElement(gdcm::Tag(0x0020, 0x9056), gdcm::VR::SH, "1"), inStack.GetAsDataElement(),
                                    dimensionIndex}));
        perFrame[f].Insert(groupOf(kPlanePosition, {textElement(kImagePosition, gdcm::VR::DS,
                                                                dsText(pos[0]) + "\\" + dsText(pos[1]) + "\\" +
                                                                    dsText(pos[2]))}));
    }
    ds.Replace(sequenceOf(kPerFrameGroups, perFrame));
    ds.Replace(out->GetDataElement());
    writer.SetFileName(file.c_str());
    if (!writer.Write()) throw IoError(folder, "cannot write the multi-frame DICOM file");
    scope.setFraction(1.0);
}

}  // namespace

void writeDicom(const std::string& folder, SliceSource& source, const CtWriteOptions& options,
                Progress& progress) {
    const VolumeGeometry& g = source.header().geometry;
    const Vec3d rowDir(g.direction(0, 0), g.direction(1, 0), g.direction(2, 0));
    const Vec3d colDir(g.direction(0, 1), g.direction(1, 1), g.direction(2, 1));
    const Vec3d sliceDir(g.direction(0, 2), g.direction(1, 2), g.direction(2, 2));
    if (rowDir.cross(colDir).dot(sliceDir) < 0.0)
        throw InvalidInput("DICOM writer: the volume is left-handed; DICOM slices stack along "
                           "row x column, so the slice order would flip");

    StagedOutput staged(folder, StagedOutput::Kind::Directory, options.overwrite);
    gdcm::UIDGenerator uids;
    SeriesTags tags;
    tags.study = uids.Generate();
    tags.series = uids.Generate();
    tags.frame = uids.Generate();
    tags.description = source.header().description;
    ProgressScope scope(progress, "write dicom");
    if (options.dicomMultiFrame) {
        writeEnhancedCt(folder, (fs::path(staged.tempPath()) / "enhanced_ct.dcm").string(), source, options, tags,
                        uids.Generate(), scope);
        staged.commit();
        return;
    }
    const std::int64_t count = g.dims[0] * g.dims[1];
    std::vector<float> slice(static_cast<std::size_t>(count));
    std::vector<std::uint16_t> stored(static_cast<std::size_t>(count));
    std::mt19937_64 rng(options.seed);
    std::vector<std::int64_t> order(static_cast<std::size_t>(g.dims[2]));
    for (std::int64_t k = 0; k < g.dims[2]; ++k) order[std::size_t(k)] = k;
    std::shuffle(order.begin(), order.end(), rng);

    for (std::int64_t k = 0; k < g.dims[2]; ++k) {
        scope.throwIfCancelled();
        source.readSlice(k, slice.data());
        for (std::int64_t v = 0; v < count; ++v) stored[std::size_t(v)] = storedOf(slice[std::size_t(v)]);
        gdcm::SmartPointer<gdcm::Image> image = imageOf(g, 1, stored);
        image->SetSpacing(0, g.spacing[0]);
        image->SetSpacing(1, g.spacing[1]);
        image->SetSpacing(2, g.spacing[2]);
        const Vec3d pos = g.indexToWorld(Vec3d(0.0, 0.0, double(k)));
        // Component by component: SetOrigin(const double*) keeps only as many components as
        // the image has dimensions (2), and the slice position needs all three.
        for (unsigned a = 0; a < 3; ++a) image->SetOrigin(a, pos[a]);
        const double cosines[6] = {rowDir[0], rowDir[1], rowDir[2], colDir[0], colDir[1], colDir[2]};
        image->SetDirectionCosines(cosines);
        image->SetIntercept(-1024.0);
        image->SetSlope(1.0);

        gdcm::ImageWriter writer;
        gdcm::ImageChangeTransferSyntax change;
        if (options.dicomCompression != DicomCompression::None) {
            change.SetTransferSyntax(compressedSyntax(options.dicomCompression));
            change.SetInput(*image);
            if (!change.Change()) throw IoError(folder, "cannot compress DICOM slice");
            writer.SetImage(change.GetOutput());
        } else {
            writer.SetImage(*image);
        }
        gdcm::DataSet& ds = writer.GetFile().GetDataSet();
        tags.put(ds, "1.2.840.10008.5.1.4.1.1.2", uids.Generate());  // CT Image Storage
        {
            gdcm::Attribute<0x0020, 0x0013> instance = {int(k + 1)};
            ds.Replace(instance.GetAsDataElement());
            gdcm::Attribute<0x0018, 0x0050> thickness = {g.spacing[2]};
            ds.Replace(thickness.GetAsDataElement());
        }
        std::string name;
        if (options.shuffleDicomNames) {
            std::ostringstream n;
            n << std::hex << (rng() & 0xffffffffULL) << "_" << order[std::size_t(k)];
            name = n.str();
        } else {
            std::ostringstream n;
            n << "slice_" << k << ".dcm";
            name = n.str();
        }
        writer.SetFileName((fs::path(staged.tempPath()) / name).c_str());
        if (!writer.Write()) throw IoError(folder, "cannot write DICOM slice " + name);
        scope.setFraction(double(k + 1) / double(g.dims[2]));
    }
    staged.commit();
}

}  // namespace engine::detail
