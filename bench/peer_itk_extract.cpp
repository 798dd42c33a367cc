// SPDX-License-Identifier: Apache-2.0
// Peer recipe for `ctfix extract` with ITK (issue 7 (b)): what a user would otherwise write in
// C++ to get an outer bone surface without inner walls: read the CT, BinaryThresholdImageFilter
// (>= threshold -> 1), BinaryMorphologicalClosingImageFilter with a ball of radius δ/2 (bridges
// openings narrower than δ), BinaryFillholeImageFilter (removes the canal). The ITK counterpart
// of scripts/peer_scipy_extract.py: same volume, threshold and δ, same JSON keys. ITK has no fast
// iso-surface, so meshing is not included: ctfix's ratio against this time is a lower bound.
// ITK only (no engine code); GCC only (Debian's ITK 5.2 headers stop under clang, see
// engine/io/detail/itk_compiler_fix.h). Built on request: scripts/build.sh release peer_itk_extract
//
// Usage: peer_itk_extract [--threads N] <volume.nii[.gz]> <threshold_hu> <hole_diameter_mm>
// Exit codes as ctfix's: 0 success, 2 usage error, 3 bad input, 1 internal error.
#include <itkBinaryFillholeImageFilter.h>
#include <itkBinaryMorphologicalClosingImageFilter.h>
#include <itkBinaryThresholdImageFilter.h>
#include <itkFlatStructuringElement.h>
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkMultiThreaderBase.h>
#include <itkNiftiImageIO.h>
#include <itkVersion.h>

#include <sys/resource.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <limits>
#include <new>
#include <sstream>
#include <string>
#include <vector>

namespace {

constexpr int kExitInternal = 1;
constexpr int kExitUsage = 2;
constexpr int kExitBadInput = 3;

constexpr const char* kUsage =
    "usage: peer_itk_extract [--threads N] <volume.nii[.gz]> <threshold_hu> <hole_diameter_mm>\n"
    "  ITK peer of `ctfix extract`: threshold (>= threshold_hu), binary closing with a ball of\n"
    "  radius hole_diameter_mm/2, fill holes; prints one JSON line (as peer_scipy_extract.py).\n"
    "  --threads N  ITK's global default number of threads (default: ITK's default, all cores)\n";

using CtImage = itk::Image<short, 3>;
using MaskImage = itk::Image<unsigned char, 3>;
using Kernel = itk::FlatStructuringElement<3>;
constexpr unsigned char kOn = 1;

struct UsageError {
    std::string message;
};
struct BadInput {
    std::string message;
};

double parseNumber(const char* text, const char* what) {
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(text, &end);
    if (end == text || *end != '\0' || errno == ERANGE || !std::isfinite(v))
        throw UsageError{std::string(what) + ": not a number: '" + text + "'"};
    return v;
}

/// Shortest text that reads back as the same double (what Python's json.dumps prints).
std::string num(double v) {
    char buf[64];
    const auto r = std::to_chars(buf, buf + sizeof buf, v);
    std::string s(buf, r.ptr);
    if (s.find_first_of(".en") == std::string::npos) s += ".0";  // 3 -> 3.0, like Python floats
    return s;
}

double secondsSince(std::chrono::steady_clock::time_point t) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

/// The structuring element of peer_scipy_extract.py, voxel for voxel. There:
///     ball(radius): r = ceil(radius); offsets x, y, z in [-r, r]; x*x + y*y + z*z <= radius**2
/// with radius = 0.5 * delta / h (h the first voxel spacing; a float, not rounded). We build the
/// same offsets, compared in double as numpy does. ITK's own BinaryBallStructuringElement /
/// FlatStructuringElement::Ball take an integer radius r and hold the voxels within about r + 0.5
/// (an ellipsoid of axes 2r + 1), so they would not match scipy's ball: hence the explicit mask.
Kernel scipyBall(double radius, std::size_t* onCount) {
    const long r = long(std::ceil(radius));
    Kernel k;
    Kernel::RadiusType size;
    size.Fill(static_cast<Kernel::SizeValueType>(r));
    k.SetRadius(size);
    *onCount = 0;
    const double r2 = radius * radius;
    for (unsigned j = 0; j < k.Size(); ++j) {
        const auto o = k.GetOffset(j);
        const double d2 = double(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
        k[j] = d2 <= r2;
        *onCount += k[j] ? 1 : 0;
    }
    return k;
}

int run(int argc, char** argv) {
    std::vector<const char*> pos;
    long threads = 0;
    for (int i = 1; i < argc; ++i) {
        const char* a = argv[i];
        if (std::strcmp(a, "-h") == 0 || std::strcmp(a, "--help") == 0) {
            std::cout << kUsage;
            return 0;
        }
        const char* value = nullptr;
        if (std::strcmp(a, "--threads") == 0) {
            if (i + 1 >= argc) throw UsageError{"--threads needs a value"};
            value = argv[++i];
        } else if (std::strncmp(a, "--threads=", 10) == 0) {
            value = a + 10;
        } else if (a[0] == '-' && a[1] == '-') {
            throw UsageError{std::string("unknown option ") + a};
        } else {
            pos.push_back(a);  // a leading '-' alone is a number (a negative threshold)
            continue;
        }
        char* end = nullptr;
        errno = 0;
        threads = std::strtol(value, &end, 10);
        if (end == value || *end != '\0' || errno == ERANGE || threads < 1 || threads > 1024)
            throw UsageError{std::string("--threads: expected an integer in 1..1024, got '") +
                             value + "'"};
    }
    if (pos.size() != 3)
        throw UsageError{"expected 3 arguments (volume, threshold_hu, hole_diameter_mm), got " +
                         std::to_string(pos.size())};
    const std::string path = pos[0];
    const double threshold = parseNumber(pos[1], "threshold_hu");
    const double delta = parseNumber(pos[2], "hole_diameter_mm");
    if (delta < 0) throw UsageError{"hole_diameter_mm must be >= 0, got " + std::string(pos[2])};

    if (threads > 0)
        itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads(itk::ThreadIdType(threads));

    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) throw BadInput{path + ": no such file"};
    auto io = itk::NiftiImageIO::New();
    if (!io->CanReadFile(path.c_str())) throw BadInput{path + ": not a readable NIfTI file"};

    auto reader = itk::ImageFileReader<CtImage>::New();
    reader->SetImageIO(io);  // explicit: no dependence on ITK's IO factory registration
    reader->SetFileName(path);
    // The CT is released once thresholded (ITK's ordinary memory knob). Not on the later stages:
    // the closing and the fill-hole filters read their input again after their inner pipelines
    // (which would release it), so the mask is released by hand after the closing instead.
    reader->ReleaseDataFlagOn();

    auto thresh = itk::BinaryThresholdImageFilter<CtImage, MaskImage>::New();
    thresh->SetInput(reader->GetOutput());
    // numpy's `volume >= threshold` on int16: the smallest int16 value >= threshold and up.
    const double lower = std::ceil(threshold);
    constexpr double kMin = std::numeric_limits<short>::min();
    constexpr double kMax = std::numeric_limits<short>::max();
    thresh->SetLowerThreshold(short(lower < kMin ? kMin : lower > kMax ? kMax : lower));
    thresh->SetUpperThreshold(std::numeric_limits<short>::max());
    thresh->SetInsideValue(lower > kMax ? 0 : kOn);  // threshold above int16: an empty mask
    thresh->SetOutsideValue(0);

    std::chrono::steady_clock::time_point t0, t;
    std::string steps;
    auto step = [&](const char* name) {
        if (!steps.empty()) steps += ", ";
        steps += std::string("\"") + name + "\": " + num(secondsSince(t));
        t = std::chrono::steady_clock::now();
    };

    t0 = t = std::chrono::steady_clock::now();
    try {
        reader->Update();
    } catch (const itk::ExceptionObject& e) {
        throw BadInput{path + ": " + e.GetDescription()};
    }
    step("read");
    const CtImage* ct = reader->GetOutput();
    const auto size = ct->GetLargestPossibleRegion().GetSize();
    const auto spacing = ct->GetSpacing();
    if (io->GetComponentType() != itk::IOComponentEnum::SHORT)
        std::cerr << "peer_itk_extract: note: " << path << " holds "
                  << itk::ImageIOBase::GetComponentTypeAsString(io->GetComponentType())
                  << ", not int16 (peer_scipy_extract.py requires int16); cast to int16\n";
    if (spacing[0] != spacing[1] || spacing[0] != spacing[2])
        std::cerr << "peer_itk_extract: note: anisotropic spacing; the ball's radius uses the first "
                     "spacing only, as peer_scipy_extract.py does\n";
    const double h = spacing[0];

    // Same radius as peer_scipy_extract.py: ball(0.5 * delta / h), see scipyBall().
    const double radius = 0.5 * delta / h;
    const double largest = double(std::max({size[0], size[1], size[2]}));
    if (!(radius <= largest))
        throw BadInput{"hole_diameter_mm " + std::string(pos[2]) + " is a ball of radius " +
                       num(radius) + " voxels, larger than the volume"};
    std::size_t kernelVoxels = 0;
    const Kernel ball = scipyBall(radius, &kernelVoxels);

    auto closing = itk::BinaryMorphologicalClosingImageFilter<MaskImage, MaskImage, Kernel>::New();
    closing->SetInput(thresh->GetOutput());
    closing->SetKernel(ball);
    closing->SetForegroundValue(kOn);
    // SafeBorder stays on (ITK's default): the volume is padded by the radius before the closing.

    auto fill = itk::BinaryFillholeImageFilter<MaskImage>::New();
    fill->SetInput(closing->GetOutput());
    fill->SetForegroundValue(kOn);
    // FullyConnected stays off (ITK's default): background is face-connected, as in scipy's
    // binary_fill_holes with its default structure.

    t = std::chrono::steady_clock::now();
    thresh->Update();
    step("threshold");
    closing->Update();
    thresh->GetOutput()->ReleaseData();
    step("binary_closing");
    fill->Update();
    step("binary_fill_holes");
    const double total = secondsSince(t0);

    const MaskImage* out = fill->GetOutput();
    const std::size_t n = out->GetBufferedRegion().GetNumberOfPixels();
    const unsigned char* p = out->GetBufferPointer();
    std::size_t filled = 0;
    for (std::size_t i = 0; i < n; ++i) filled += p[i] != 0;

    rusage usage{};
    getrusage(RUSAGE_SELF, &usage);
    const double peakMiB = double(usage.ru_maxrss) / 1024.0;  // Linux: KiB

    std::ostringstream json;
    json << "{\"recipe\": \"ITK BinaryThresholdImageFilter + BinaryMorphologicalClosingImageFilter"
            " + BinaryFillholeImageFilter\", \"itk\": \""
         << itk::Version::GetITKVersion() << "\", \"threads\": "
         << itk::MultiThreaderBase::GetGlobalDefaultNumberOfThreads() << ", \"threader\": \""
         << itk::MultiThreaderBase::ThreaderTypeToString(
                itk::MultiThreaderBase::GetGlobalDefaultThreader())
         << "\", \"closing_radius_voxels\": " << num(radius)
         << ", \"structuring_element_voxels\": " << kernelVoxels << ", \"steps_s\": {" << steps
         << "}, \"total_s\": " << num(total) << ", \"peak_rss_mib\": " << num(peakMiB)
         << ", \"mesh\": \"not included\", \"triangles\": null, \"note\": \"ITK has no fast "
            "iso-surface: total_s excludes meshing, so ctfix's ratio against it is a lower bound\""
         << ", \"dims\": [" << size[0] << ", " << size[1] << ", " << size[2]
         << "], \"voxels\": " << n << ", \"filled_voxels\": " << filled << "}\n";
    std::cout << json.str();
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    try {
        return run(argc, argv);
    } catch (const UsageError& e) {
        std::cerr << "peer_itk_extract: usage error: " << e.message << "\n" << kUsage;
        return kExitUsage;
    } catch (const BadInput& e) {
        std::cerr << "peer_itk_extract: " << e.message << "\n";
        return kExitBadInput;
    } catch (const std::bad_alloc&) {
        std::cerr << "peer_itk_extract: out of memory\n";
        return kExitBadInput;
    } catch (const itk::ExceptionObject& e) {
        std::cerr << "peer_itk_extract: ITK: " << e.GetDescription() << "\n";
        return kExitInternal;
    } catch (const std::exception& e) {
        std::cerr << "peer_itk_extract: internal error: " << e.what() << "\n";
        return kExitInternal;
    }
}
