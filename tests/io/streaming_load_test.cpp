// SPDX-License-Identifier: Apache-2.0
// Issue 7: the streaming loader (buildCtGrid / loadCt: slice by slice, a window of slices, never
// the dense volume) against a non-streaming reference written the slow, obvious way: the whole
// volume in one dense array, the keep policy and the trilinear resampling of docs/design.md
// ("Coordinates and the CT grid") as plain loops over it. The grids must agree exactly: the
// same active voxels, bit-identical values, the same transform and volume index box.
#include "engine/core/volume_info.h"
#include "engine/io/ct_volume.h"
#include "engine/io/ct_writer.h"
#include "engine/phantom/phantom.h"
#include "tests/support/test_support.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

using namespace engine;
using testing_support::TempDir;

namespace {

// ---------------------------------------------------------------------------------------------
// The reference: dense arrays and loops.

/// A whole volume in memory, i fastest, then j, then k.
struct DenseVolume {
    std::int64_t n[3] = {0, 0, 0};
    std::vector<float> v;

    std::size_t index(std::int64_t i, std::int64_t j, std::int64_t k) const {
        return std::size_t((k * n[1] + j) * n[0] + i);
    }
    float at(std::int64_t i, std::int64_t j, std::int64_t k) const { return v[index(i, j, k)]; }
    std::size_t size() const { return v.size(); }
};

DenseVolume allocate(const std::int64_t dims[3]) {
    DenseVolume d;
    for (int a = 0; a < 3; ++a) d.n[a] = dims[a];
    d.v.assign(std::size_t(dims[0] * dims[1] * dims[2]), 0.0f);
    return d;
}

/// Every slice of `source`, in order, into one array (the non-streaming read).
DenseVolume readDense(SliceSource& source) {
    DenseVolume d = allocate(source.header().geometry.dims);
    for (std::int64_t k = 0; k < d.n[2]; ++k) source.readSlice(k, d.v.data() + d.index(0, 0, k));
    return d;
}

/// The phantom's voxels through its point sampler (sampleHu), not through readSlice.
DenseVolume sampleDense(const Phantom& phantom) {
    DenseVolume d = allocate(phantom.header().geometry.dims);
    for (std::int64_t k = 0; k < d.n[2]; ++k)
        for (std::int64_t j = 0; j < d.n[1]; ++j)
            for (std::int64_t i = 0; i < d.n[0]; ++i) d.v[d.index(i, j, k)] = phantom.sampleHu(i, j, k);
    return d;
}

/// Where output sample `i` of an axis falls in the input (docs/design.md): at input index
/// i·h/s, snapped onto an input sample within 1e-4 voxel; at or past the last sample, the last.
struct AxisPosition {
    std::int64_t i0 = 0, i1 = 0;  ///< the two input samples around the position
    float f = 0.0f;               ///< weight of i1
};

AxisPosition axisPosition(std::int64_t i, double h, double s, std::int64_t inputCount) {
    double x = double(i) * h / s;
    if (std::abs(x - std::round(x)) < 1e-4) x = std::round(x);
    AxisPosition p;
    p.i0 = std::int64_t(std::floor(x));
    p.f = float(x - double(p.i0));
    if (p.i0 >= inputCount - 1) {
        p.i0 = inputCount - 1;
        p.f = 0.0f;
    }
    p.i1 = std::min(p.i0 + 1, inputCount - 1);
    return p;
}

/// Output samples per axis (docs/design.md): floor((n−1)·s/h)+1, with the same 1e-4 voxel
/// tolerance as the positions (so a float header spacing does not lose the last sample).
std::int64_t outputCount(std::int64_t n, double s, double h) {
    return std::int64_t(std::floor(double(n - 1) * s / h + 1e-4)) + 1;
}

float lerp(float a, float b, float t) { return a + (b - a) * t; }

/// The input resampled onto cubic voxels of `h` mm: trilinear interpolation in float, along i,
/// then j, then k. Every output voxel is computed, also where the grid has the same number of
/// samples as the input.
DenseVolume resampleDense(const DenseVolume& in, const VolumeGeometry& g, double h) {
    std::int64_t dims[3];
    for (int a = 0; a < 3; ++a) dims[a] = outputCount(in.n[a], g.spacing[a], h);
    DenseVolume out = allocate(dims);
    for (std::int64_t k = 0; k < dims[2]; ++k) {
        const AxisPosition z = axisPosition(k, h, g.spacing[2], in.n[2]);
        for (std::int64_t j = 0; j < dims[1]; ++j) {
            const AxisPosition y = axisPosition(j, h, g.spacing[1], in.n[1]);
            for (std::int64_t i = 0; i < dims[0]; ++i) {
                const AxisPosition x = axisPosition(i, h, g.spacing[0], in.n[0]);
                float plane[2];
                for (int c = 0; c < 2; ++c) {
                    const std::int64_t kk = c == 0 ? z.i0 : z.i1;
                    const float row0 = lerp(in.at(x.i0, y.i0, kk), in.at(x.i1, y.i0, kk), x.f);
                    const float row1 = lerp(in.at(x.i0, y.i1, kk), in.at(x.i1, y.i1, kk), x.f);
                    plane[c] = lerp(row0, row1, y.f);
                }
                out.v[out.index(i, j, k)] = lerp(plane[0], plane[1], z.f);
            }
        }
    }
    return out;
}

/// The same in double precision as a weighted sum of the eight corners: checks that the float
/// reference is trilinear interpolation and not just the loader's arithmetic repeated.
double trilinearDouble(const DenseVolume& in, const VolumeGeometry& g, double h, std::int64_t i,
                       std::int64_t j, std::int64_t k) {
    const AxisPosition p[3] = {axisPosition(i, h, g.spacing[0], in.n[0]),
                               axisPosition(j, h, g.spacing[1], in.n[1]),
                               axisPosition(k, h, g.spacing[2], in.n[2])};
    double sum = 0.0;
    for (int c = 0; c < 8; ++c) {
        double w = 1.0;
        std::int64_t ijk[3];
        for (int a = 0; a < 3; ++a) {
            const bool upper = (c >> a) & 1;
            ijk[a] = upper ? p[a].i1 : p[a].i0;
            w *= upper ? double(p[a].f) : 1.0 - double(p[a].f);
        }
        sum += w * double(in.at(ijk[0], ijk[1], ijk[2]));
    }
    return sum;
}

/// Keep policy 1: ρ ≥ airCutoff.
std::vector<std::uint8_t> keepNonAir(const DenseVolume& d, float airCutoff) {
    std::vector<std::uint8_t> keep(d.size(), 0);
    for (std::size_t v = 0; v < d.size(); ++v) keep[v] = d.v[v] >= airCutoff;
    return keep;
}

/// Keep policy 2: every voxel within Chebyshev distance b (a (2b+1)³ cube, clipped to the
/// volume) of a voxel with ρ ≥ ρ0, bone voxels included. Scattered from each bone voxel.
std::vector<std::uint8_t> keepBoneBand(const DenseVolume& d, float rho0, int b) {
    std::vector<std::uint8_t> keep(d.size(), 0);
    for (std::int64_t k = 0; k < d.n[2]; ++k)
        for (std::int64_t j = 0; j < d.n[1]; ++j)
            for (std::int64_t i = 0; i < d.n[0]; ++i) {
                if (!(d.at(i, j, k) >= rho0)) continue;
                for (std::int64_t kk = std::max<std::int64_t>(0, k - b); kk <= std::min(d.n[2] - 1, k + b); ++kk)
                    for (std::int64_t jj = std::max<std::int64_t>(0, j - b); jj <= std::min(d.n[1] - 1, j + b); ++jj)
                        for (std::int64_t ii = std::max<std::int64_t>(0, i - b); ii <= std::min(d.n[0] - 1, i + b);
                             ++ii)
                            keep[d.index(ii, jj, kk)] = 1;
            }
    return keep;
}

std::vector<std::uint8_t> keepByPolicy(const DenseVolume& d, const CtLoadParams& params) {
    return params.boneBandThreshold ? keepBoneBand(d, *params.boneBandThreshold, params.bandVoxels)
                                    : keepNonAir(d, params.airCutoff);
}

/// What the loader must produce, computed without streaming.
struct Reference {
    VolumeGeometry input;       ///< the source's header geometry
    double h = 0.0;             ///< output voxel size
    DenseVolume values;         ///< the resampled volume (all voxels)
    std::vector<std::uint8_t> keep;
    std::size_t kept = 0;
};

Reference makeReference(const DenseVolume& input, const VolumeGeometry& g, const CtLoadParams& params) {
    Reference r;
    r.input = g;
    r.h = params.voxelSize ? *params.voxelSize : std::min({g.spacing[0], g.spacing[1], g.spacing[2]});
    r.values = resampleDense(input, g, r.h);
    r.keep = keepByPolicy(r.values, params);
    r.kept = std::size_t(std::count(r.keep.begin(), r.keep.end(), std::uint8_t(1)));
    return r;
}

std::uint32_t bits(float f) {
    std::uint32_t u;
    std::memcpy(&u, &f, sizeof u);
    return u;
}

float floatMeta(const CtGrid& ct, const char* key) {
    const auto m = ct.getMetadata<openvdb::FloatMetadata>(key);
    return m ? m->value() : std::numeric_limits<float>::quiet_NaN();
}

std::string stringMeta(const CtGrid& ct, const char* key) {
    const auto m = ct.getMetadata<openvdb::StringMetadata>(key);
    return m ? m->value() : std::string("<missing>");
}

/// The streamed grid against the reference: active set, values (bit for bit), transform,
/// volume box, background, keep-policy and range metadata.
void expectMatchesReference(const CtGrid& ct, const Reference& ref, const CtLoadParams& params,
                            const std::string& what) {
    SCOPED_TRACE(what);
    const DenseVolume& d = ref.values;
    // Volume box: the whole resampled volume, from index 0.
    ASSERT_TRUE(hasVolumeIndexBox(ct));
    EXPECT_EQ(volumeIndexBox(ct),
              CoordBBox(Coord(0), Coord(int(d.n[0] - 1), int(d.n[1] - 1), int(d.n[2] - 1))));
    // Transform: index (i,j,k) sits at origin + direction · h·(i,j,k) (the input's voxel 0 and
    // axes, cubic voxels of h).
    for (int c = 0; c < 9; ++c) {
        const Vec3d ijk = c == 8 ? Vec3d(double(d.n[0] / 2), double(d.n[1] / 3), double(d.n[2] / 4))
                                 : Vec3d(c & 1 ? double(d.n[0] - 1) : 0.0, c & 2 ? double(d.n[1] - 1) : 0.0,
                                         c & 4 ? double(d.n[2] - 1) : 0.0);
        const Vec3d expected = ref.input.origin + ref.input.direction * (ijk * ref.h);
        EXPECT_LT((ct.transform().indexToWorld(ijk) - expected).length(), 1e-9) << "index " << ijk;
    }
    EXPECT_NEAR(uniformVoxelSize(ct, "test"), ref.h, 1e-12);
    EXPECT_EQ(ct.background(), kBackgroundHu);
    EXPECT_EQ(ct.getName(), "ct");
    EXPECT_EQ(stringMeta(ct, "keep_policy"), params.boneBandThreshold ? "bone band" : "non-air");
    // The range of the whole resampled volume, kept or not.
    EXPECT_EQ(floatMeta(ct, "ct_min_hu"), *std::min_element(d.v.begin(), d.v.end()));
    EXPECT_EQ(floatMeta(ct, "ct_max_hu"), *std::max_element(d.v.begin(), d.v.end()));

    // Active voxels: only leaves (no tiles), each one kept by the reference with the
    // reference's value bit for bit; as many as the reference keeps (so the sets are equal).
    EXPECT_EQ(ct.tree().activeTileCount(), 0u);
    std::size_t active = 0, outside = 0, notKept = 0, wrongValue = 0;
    std::ostringstream firstDiffs;
    int shown = 0;
    for (auto it = ct.cbeginValueOn(); it; ++it) {
        ++active;
        const Coord p = it.getCoord();
        if (p.x() < 0 || p.y() < 0 || p.z() < 0 || p.x() >= d.n[0] || p.y() >= d.n[1] || p.z() >= d.n[2]) {
            ++outside;
            continue;
        }
        const std::size_t v = d.index(p.x(), p.y(), p.z());
        if (!ref.keep[v]) {
            ++notKept;
            if (shown++ < 5) firstDiffs << " active but not kept: " << p << " = " << *it << ";";
        } else if (bits(*it) != bits(d.v[v])) {
            ++wrongValue;
            if (shown++ < 5)
                firstDiffs << " value at " << p << ": " << *it << " (reference " << d.v[v] << ");";
        }
    }
    if (active < ref.kept) {  // name a few kept voxels the grid lacks
        auto acc = ct.getConstAccessor();
        for (std::int64_t k = 0; k < d.n[2] && shown < 10; ++k)
            for (std::int64_t j = 0; j < d.n[1] && shown < 10; ++j)
                for (std::int64_t i = 0; i < d.n[0] && shown < 10; ++i)
                    if (ref.keep[d.index(i, j, k)] && !acc.isValueOn(Coord(int(i), int(j), int(k))) && shown++ < 10)
                        firstDiffs << " kept but inactive: " << Coord(int(i), int(j), int(k)) << ";";
    }
    EXPECT_EQ(outside, 0u);
    EXPECT_EQ(notKept, 0u) << firstDiffs.str();
    EXPECT_EQ(wrongValue, 0u) << firstDiffs.str();
    EXPECT_EQ(active, ref.kept) << firstDiffs.str();
}

// ---------------------------------------------------------------------------------------------
// Inputs.

CtLoadParams airPolicy(float cutoff = -500.0f) {
    CtLoadParams params;
    params.airCutoff = cutoff;
    return params;
}

CtLoadParams bandPolicy(float rho0, int b = 3) {
    CtLoadParams params;
    params.boneBandThreshold = rho0;
    params.bandVoxels = b;
    return params;
}

/// Passes a source through and records which slices the loader asks for.
class RecordingSource final : public SliceSource {
public:
    explicit RecordingSource(SliceSource& inner) : mInner(inner) {}
    const CtHeader& header() const override { return mInner.header(); }
    void readSlice(std::int64_t k, float* out) override {
        calls.push_back(k);
        mInner.readSlice(k, out);
    }
    std::vector<std::int64_t> calls;

private:
    SliceSource& mInner;
};

/// A linear ramp ρ = i + 3 j + 7 k HU on an axis-aligned grid of the given spacing: trilinear
/// interpolation reproduces it exactly, so a resampled voxel at input index (x, y, z) must hold
/// x + 3 y + 7 z, whatever the arithmetic order.
class RampSource final : public SliceSource {
public:
    RampSource(std::int64_t nx, std::int64_t ny, std::int64_t nz, const Vec3d& spacing) {
        mHeader.path = "ramp";
        mHeader.storedType = "float32";
        mHeader.geometry.dims[0] = nx;
        mHeader.geometry.dims[1] = ny;
        mHeader.geometry.dims[2] = nz;
        mHeader.geometry.spacing = spacing;
        mHeader.geometry.origin = Vec3d(-10.0, 20.0, 5.0);
    }
    const CtHeader& header() const override { return mHeader; }
    void readSlice(std::int64_t k, float* out) override {
        const auto& d = mHeader.geometry.dims;
        for (std::int64_t j = 0; j < d[1]; ++j)
            for (std::int64_t i = 0; i < d[0]; ++i) out[j * d[0] + i] = float(value(double(i), double(j), double(k)));
    }
    static double value(double x, double y, double z) { return x + 3.0 * y + 7.0 * z; }

private:
    CtHeader mHeader;
};

/// Streams a ramp onto cubic voxels of h = the finest spacing and checks every voxel against
/// the ramp at its input position (index · h / spacing). Returns the number of wrong voxels.
std::size_t rampErrors(std::int64_t nx, std::int64_t ny, std::int64_t nz, const Vec3d& spacing,
                       std::optional<double> voxelSize, std::string* first) {
    RampSource ramp(nx, ny, nz, spacing);
    CtLoadParams params = airPolicy(-1e9f);  // keep every voxel
    params.voxelSize = voxelSize;
    const CtGrid::Ptr ct = buildCtGrid(ramp, params);
    const double h = voxelSize ? *voxelSize : std::min({spacing[0], spacing[1], spacing[2]});
    const std::int64_t n[3] = {outputCount(nx, spacing[0], h), outputCount(ny, spacing[1], h),
                               outputCount(nz, spacing[2], h)};
    std::size_t wrong = 0;
    auto acc = ct->getConstAccessor();
    for (std::int64_t k = 0; k < n[2]; ++k)
        for (std::int64_t j = 0; j < n[1]; ++j)
            for (std::int64_t i = 0; i < n[0]; ++i) {
                const double expected = RampSource::value(std::min(double(i) * h / spacing[0], double(nx - 1)),
                                                          std::min(double(j) * h / spacing[1], double(ny - 1)),
                                                          std::min(double(k) * h / spacing[2], double(nz - 1)));
                float got = 0.0f;
                const bool on = acc.probeValue(Coord(int(i), int(j), int(k)), got);
                if (!on || std::abs(double(got) - expected) > 1e-3 * std::max(1.0, std::abs(expected))) {
                    if (wrong++ == 0 && first) {
                        std::ostringstream msg;
                        msg << "voxel (" << i << ", " << j << ", " << k << "): " << (on ? std::to_string(got) : "inactive")
                            << ", expected " << expected;
                        *first = msg.str();
                    }
                }
            }
    return wrong;
}

/// The loader streams: slices 0, 1, …, n−1, each once.
void expectReadInOrderOnce(const RecordingSource& rec, const std::string& what) {
    const std::int64_t n = rec.header().geometry.dims[2];
    std::vector<std::int64_t> expected;
    for (std::int64_t k = 0; k < n; ++k) expected.push_back(k);
    EXPECT_EQ(rec.calls, expected) << what << ": " << rec.calls.size() << " reads for " << n << " slices"
                                   << (rec.calls.empty() ? "" : ", last " + std::to_string(rec.calls.back()));
}

/// A long bone in a body (air around it), oblique, ~64×64×48 voxels.
PhantomParams phantomParams(std::int64_t nx, std::int64_t ny, std::int64_t nz, const Vec3d& spacing,
                            double obliqueDeg = 9.0) {
    PhantomParams p = testing_support::presetParams("long-bone", nx, ny, nz, spacing);
    p.obliqueDeg = obliqueDeg;
    return p;
}

/// Loads `path` streaming (loadCt), and the reference from the same file's slices read into a
/// dense array through a separate source; compares them and returns the streamed grid.
CtGrid::Ptr checkFile(const std::string& path, const CtLoadParams& params, const std::string& what,
                      Reference* refOut = nullptr) {
    const CtGrid::Ptr ct = loadCt(path, params);
    auto source = openCtSource(path, params);
    const DenseVolume input = readDense(*source);
    Reference ref = makeReference(input, source->header().geometry, params);
    expectMatchesReference(*ct, ref, params, what);
    // And through buildCtGrid on a recorded source: the same grid, read as a stream.
    auto again = openCtSource(path, params);
    RecordingSource rec(*again);
    const CtGrid::Ptr streamed = buildCtGrid(rec, params);
    expectReadInOrderOnce(rec, what);
    EXPECT_EQ(testing_support::countDifferences(*streamed, *ct), 0u) << what;
    if (refOut) *refOut = std::move(ref);
    return ct;
}

/// Loads the phantom streaming (buildCtGrid) and compares it with the reference built from its
/// point sampler.
void checkPhantom(Phantom& phantom, const DenseVolume& sampled, const CtLoadParams& params,
                  const std::string& what) {
    RecordingSource rec(phantom);
    const CtGrid::Ptr ct = buildCtGrid(rec, params);
    expectReadInOrderOnce(rec, what);
    expectMatchesReference(*ct, makeReference(sampled, phantom.header().geometry, params), params, what);
}

// ---------------------------------------------------------------------------------------------

// (1) Isotropic NIfTI, keep policy 1 (air cutoff).
TEST(StreamingLoad, IsotropicNiftiAirCutoffMatchesDenseReference) {
    TempDir dir;
    Phantom phantom(phantomParams(64, 64, 48, Vec3d(0.8)));
    const std::string path = dir.file("iso.nii.gz");
    writeCtVolume(path, CtFormat::Nifti, phantom);
    for (const float cutoff : {-500.0f, 0.0f, 700.0f}) {
        Reference ref;
        checkFile(path, airPolicy(cutoff), "air cutoff " + std::to_string(cutoff), &ref);
        // The policy keeps a real subset: some air is dropped, some voxels are kept.
        EXPECT_GT(ref.kept, 0u);
        EXPECT_LT(ref.kept, ref.values.size());
    }
    // The same phantom without a file: the streamed grid against the phantom's point sampler.
    const DenseVolume sampled = sampleDense(phantom);
    checkPhantom(phantom, sampled, airPolicy(), "phantom, air cutoff");
}

// (2) Isotropic, keep policy 2 (bone band); bandVoxels = 3 as everywhere, and 1 and 9 (a band
// wider than a leaf: the window reaches into the slab before the previous one). The second
// size is no multiple of 8 on any axis (partial leaves, a short last slab).
TEST(StreamingLoad, IsotropicBoneBandMatchesDenseChebyshevBand) {
    TempDir dir;
    struct Size {
        std::int64_t nx, ny, nz;
    };
    for (const Size s : {Size{64, 64, 48}, Size{61, 53, 45}}) {
        Phantom phantom(phantomParams(s.nx, s.ny, s.nz, Vec3d(0.8)));
        const float rho0 = testing_support::suggestedThreshold(phantom.params());
        const std::string path = dir.file("iso" + std::to_string(s.nz) + ".nii.gz");
        writeCtVolume(path, CtFormat::Nifti, phantom);
        const DenseVolume sampled = sampleDense(phantom);
        for (const int b : {3, 1, 9}) {
            const std::string what = std::to_string(s.nx) + "x" + std::to_string(s.ny) + "x" +
                                     std::to_string(s.nz) + ", band " + std::to_string(b);
            Reference ref;
            const CtLoadParams params = bandPolicy(rho0, b);
            checkFile(path, params, what + ", nifti", &ref);
            checkPhantom(phantom, sampled, params, what + ", phantom");
            // The band is more than the bone and less than the volume, and it keeps voxels
            // below the air cutoff too (the band does not look at air).
            std::size_t bone = 0, lowKept = 0;
            for (std::size_t v = 0; v < ref.values.size(); ++v) {
                bone += ref.values.v[v] >= rho0;
                lowKept += ref.keep[v] && ref.values.v[v] < -500.0f;
            }
            EXPECT_GT(bone, 0u) << what;
            EXPECT_GT(ref.kept, bone) << what;
            EXPECT_LT(ref.kept, ref.values.size()) << what;
            if (b == 9) {
                EXPECT_GT(lowKept, 0u) << what;
            }
        }
    }
}

// (3) Anisotropic spacing: the resampling path, with both keep policies, from the phantom
// (double spacings) and through NIfTI (float spacings: the 1e-4 snapping matters).
TEST(StreamingLoad, AnisotropicSpacingMatchesDenseTrilinearResampling) {
    TempDir dir;
    struct Case {
        const char* name;
        std::int64_t nx, ny, nz;
        Vec3d spacing;
        std::optional<double> voxelSize;
    };
    const Case cases[] = {
        {"0.7x0.7x1.5", 64, 64, 24, Vec3d(0.7, 0.7, 1.5), std::nullopt},  // → 64×64×50
        {"0.9x0.7x1.5", 50, 64, 24, Vec3d(0.9, 0.7, 1.5), std::nullopt},  // in-plane too → 64×64×50
        {"0.7x0.7x1.5 at 1.1 mm", 64, 64, 24, Vec3d(0.7, 0.7, 1.5), 1.1},  // coarser: slices skipped
    };
    for (const Case& c : cases) {
        Phantom phantom(phantomParams(c.nx, c.ny, c.nz, c.spacing));
        const float rho0 = testing_support::suggestedThreshold(phantom.params());
        const std::string path = dir.file(std::string("aniso") + std::to_string(&c - cases) + ".nii.gz");
        writeCtVolume(path, CtFormat::Nifti, phantom);
        const DenseVolume sampled = sampleDense(phantom);
        for (CtLoadParams params : {airPolicy(), bandPolicy(rho0)}) {
            params.voxelSize = c.voxelSize;
            const std::string what = std::string(c.name) + (params.boneBandThreshold ? ", band" : ", air");
            checkPhantom(phantom, sampled, params, what + ", phantom");
            Reference ref;
            checkFile(path, params, what + ", nifti", &ref);
            // The reference is trilinear interpolation: the float values agree with the
            // eight-corner weighted sum in double; and most output slices lie between inputs.
            auto source = openCtSource(path, params);
            const DenseVolume input = readDense(*source);
            double worst = 0.0;
            std::int64_t between = 0;
            for (std::int64_t k = 0; k < ref.values.n[2]; ++k) {
                between += axisPosition(k, ref.h, ref.input.spacing[2], input.n[2]).f > 0.0f;
                for (std::int64_t j = 0; j < ref.values.n[1]; j += 3)
                    for (std::int64_t i = 0; i < ref.values.n[0]; i += 3)
                        worst = std::max(worst, std::abs(double(ref.values.at(i, j, k)) -
                                                         trilinearDouble(input, ref.input, ref.h, i, j, k)));
            }
            EXPECT_LT(worst, 2e-3) << what;
            EXPECT_GT(between, ref.values.n[2] / 2) << what;
            EXPECT_NE(ref.values.n[2], input.n[2]) << what;
        }
        // A linear ramp on the same sampling comes out as the ramp at every output position.
        std::string first;
        EXPECT_EQ(rampErrors(c.nx, c.ny, c.nz, c.spacing, c.voxelSize, &first), 0u) << c.name << ": " << first;
    }
}

// (4) The same volume through NIfTI (.nii.gz), NRRD, MetaImage and a DICOM series: each load
// matches the reference built from that file's own slices; all formats hold the same voxels;
// and the grids agree across formats: the same active voxels, bit-identical values where the
// headers give bit-identical spacings, else within float rounding (NIfTI stores its sform as
// float, DICOM's slice spacing comes from ImagePositionPatient differences).
TEST(StreamingLoad, SameVolumeThroughEveryFormatMatchesReference) {
    TempDir dir;
    PhantomParams pp = phantomParams(64, 64, 24, Vec3d(0.7, 0.7, 1.5), 12.0);
    // The DICOM writer stores uint16 with RescaleIntercept −1024 (as scanners do), so HU below
    // −1024 would be clamped there and only there; keep the noisy air above that.
    pp.airHu = -950.0f;
    Phantom phantom(pp);
    const float rho0 = testing_support::suggestedThreshold(phantom.params());
    struct Format {
        const char* file;
        CtFormat format;
    };
    const Format formats[] = {{"v.nii.gz", CtFormat::Nifti},
                              {"v.nrrd", CtFormat::Nrrd},
                              {"v.mha", CtFormat::MetaImage},
                              {"dicom", CtFormat::Dicom}};
    CtWriteOptions w;
    w.shuffleDicomNames = true;
    const VolumeGeometry& truth = phantom.header().geometry;
    struct Loaded {
        std::string file;
        VolumeGeometry geometry;
        DenseVolume input;
        CtGrid::Ptr grid[2];  // air, band
    };
    std::vector<Loaded> loaded;
    for (const Format& f : formats) {
        Loaded l;
        l.file = f.file;
        const std::string path = dir.file(f.file);
        writeCtVolume(path, f.format, phantom, w);
        auto source = openCtSource(path, {});
        EXPECT_EQ(source->header().format, f.format);
        l.geometry = source->header().geometry;
        l.input = readDense(*source);
        for (int a = 0; a < 3; ++a) {
            EXPECT_EQ(l.geometry.dims[a], truth.dims[a]) << f.file;
            EXPECT_NEAR(l.geometry.spacing[a], truth.spacing[a], 1e-5) << f.file;
            EXPECT_NEAR(l.geometry.origin[a], truth.origin[a], 1e-4) << f.file;
        }
        int p = 0;
        for (const CtLoadParams& params : {airPolicy(), bandPolicy(rho0)}) {
            const std::string what = std::string(f.file) + (params.boneBandThreshold ? ", band" : ", air");
            l.grid[p] = checkFile(path, params, what);
            EXPECT_EQ(volumeIndexBox(*l.grid[p]).dim(), Coord(64, 64, 50)) << what;
            ++p;
        }
        loaded.push_back(std::move(l));
    }
    // The values depend on the stored voxels and the spacings only (origin and direction go
    // into the transform).
    const auto sameSpacing = [](const VolumeGeometry& a, const VolumeGeometry& b) { return a.spacing == b.spacing; };
    std::size_t bitIdenticalPairs = 0;
    for (std::size_t x = 0; x < loaded.size(); ++x)
        for (std::size_t y = x + 1; y < loaded.size(); ++y) {
            const Loaded &a = loaded[x], &b = loaded[y];
            const std::string pair = a.file + " vs " + b.file;
            EXPECT_TRUE(a.input.v == b.input.v) << pair << ": stored voxels differ";
            const bool exact = sameSpacing(a.geometry, b.geometry);
            bitIdenticalPairs += exact;
            for (int p = 0; p < 2; ++p) {
                const CtGrid &ga = *a.grid[p], &gb = *b.grid[p];
                EXPECT_EQ(volumeIndexBox(ga), volumeIndexBox(gb)) << pair;
                EXPECT_EQ(ga.activeVoxelCount(), gb.activeVoxelCount()) << pair;
                std::size_t missing = 0, differ = 0;
                double worst = 0.0;
                auto accB = gb.getConstAccessor();
                for (auto it = ga.cbeginValueOn(); it; ++it) {
                    float v = 0.0f;
                    if (!accB.probeValue(it.getCoord(), v)) {
                        ++missing;
                        continue;
                    }
                    differ += bits(v) != bits(*it);
                    worst = std::max(worst, double(std::abs(v - *it)));
                }
                EXPECT_EQ(missing, 0u) << pair;
                if (exact) {
                    EXPECT_EQ(differ, 0u) << pair << " (the same header spacing)";
                }
                EXPECT_LT(worst, 1e-3) << pair;
                for (const Vec3d ijk : {Vec3d(0, 0, 0), Vec3d(63, 63, 49), Vec3d(10, 50, 25)})
                    EXPECT_LT((ga.transform().indexToWorld(ijk) - gb.transform().indexToWorld(ijk)).length(), 1e-4)
                        << pair << " " << ijk;
            }
        }
    EXPECT_GE(bitIdenticalPairs, 1u) << "NRRD and MetaImage carry the same double spacing";
}

// (3b) Nearly isotropic spacing, where the cubic grid has as many samples per axis as the input
// (0.71 mm slices on 0.7 mm voxels: 47 gaps of 0.71 mm give floor(47.67) + 1 = 48 samples).
// The output slices are 0.7 mm apart, so they must still be interpolated: output slice 47 lies
// at input index 46.34.
TEST(StreamingLoad, NearlyIsotropicSpacingIsResampledToo) {
    // The smallest case: 3 slices 1.4 mm apart on 1 mm voxels (2 gaps of 1.4 mm: 3 samples at
    // 0, 1, 2 mm, i.e. input indices 0, 0.714, 1.43).
    std::string first;
    EXPECT_EQ(rampErrors(4, 4, 3, Vec3d(1.0, 1.0, 1.4), std::nullopt, &first), 0u) << "1 x 1 x 1.4 mm: " << first;
    EXPECT_EQ(rampErrors(4, 4, 3, Vec3d(1.0), 0.9, &first), 0u) << "1 mm at --voxel-size 0.9: " << first;

    Phantom phantom(phantomParams(64, 64, 48, Vec3d(0.7, 0.7, 0.71)));
    const DenseVolume sampled = sampleDense(phantom);
    const float rho0 = testing_support::suggestedThreshold(phantom.params());
    for (const CtLoadParams& params : {airPolicy(), bandPolicy(rho0)}) {
        const Reference ref = makeReference(sampled, phantom.header().geometry, params);
        ASSERT_EQ(ref.values.n[2], 48);  // the case: as many output samples as input slices
        checkPhantom(phantom, sampled, params, params.boneBandThreshold ? "band" : "air");
    }
}

}  // namespace
