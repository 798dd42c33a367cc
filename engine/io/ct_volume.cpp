// SPDX-License-Identifier: Apache-2.0
// CT volumes: format detection, the streaming slice → sparse grid builder (with resampling onto
// cubic voxels and the keep policies), VDB input.
#include "engine/io/ct_volume.h"
#include "engine/io/vdb_io.h"

#include "engine/core/errors.h"
#include "engine/core/volume_info.h"
#include "engine/io/ct_writer.h"
#include "engine/io/detail/readers.h"

#include <openvdb/io/File.h>
#include <tbb/blocked_range.h>
#include <xmmintrin.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_pipeline.h>

#include <algorithm>
#include <limits>
#include <cctype>
#include <cmath>
#include <cstring>
#include <deque>
#include <memory>
#include <mutex>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace fs = std::filesystem;

namespace engine {

const char* toString(CtFormat format) {
    switch (format) {
        case CtFormat::Dicom: return "dicom";
        case CtFormat::Nifti: return "nifti";
        case CtFormat::Nrrd: return "nrrd";
        case CtFormat::MetaImage: return "metaimage";
        case CtFormat::Vdb: return "vdb";
    }
    return "unknown";
}

Vec3d VolumeGeometry::indexToWorld(const Vec3d& ijk) const {
    return origin + direction * Vec3d(ijk[0] * spacing[0], ijk[1] * spacing[1], ijk[2] * spacing[2]);
}

void VolumeGeometry::validate(const std::string& where) const {
    for (int a = 0; a < 3; ++a) {
        if (dims[a] < 1) {
            std::ostringstream msg;
            msg << where << ": volume size must be positive, got " << dims[0] << " x " << dims[1]
                << " x " << dims[2] << " voxels";
            throw InvalidInput(msg.str());
        }
        if (!std::isfinite(spacing[a]) || !(spacing[a] > 0.0)) {
            std::ostringstream msg;
            msg << where << ": voxel spacing must be positive and finite, got (" << spacing[0]
                << ", " << spacing[1] << ", " << spacing[2] << ") mm";
            throw InvalidInput(msg.str());
        }
        // CT voxels are 0.1–10 mm; outside 1 µm … 1 m the header is broken (or not in mm).
        if (spacing[a] < 1e-3 || spacing[a] > 1e3) {
            std::ostringstream msg;
            msg << where << ": voxel spacing (" << spacing[0] << ", " << spacing[1] << ", " << spacing[2]
                << ") mm is outside 0.001 … 1000 mm; is the header broken, or not in millimetres?";
            throw InvalidInput(msg.str());
        }
        if (!std::isfinite(origin[a]) || std::abs(origin[a]) > 1e7)
            throw InvalidInput(where + ": volume origin is not finite or absurdly far (over 10 km)");
    }
    for (int a = 0; a < 3; ++a) {
        for (int b = a; b < 3; ++b) {
            double dot = 0.0;
            for (int r = 0; r < 3; ++r) dot += direction(r, a) * direction(r, b);
            const double expected = (a == b) ? 1.0 : 0.0;
            if (!std::isfinite(dot) || std::abs(dot - expected) > 1e-3) {
                throw InvalidInput(where +
                                   ": orientation (direction cosines) is not orthonormal; "
                                   "sheared or degenerate volumes are not supported");
            }
        }
    }
}

VolumeGeometry resampledGeometry(const VolumeGeometry& geometry, double voxelSize) {
    VolumeGeometry out = geometry;
    for (int a = 0; a < 3; ++a) {
        const double extent = double(geometry.dims[a] - 1) * geometry.spacing[a];
        out.dims[a] = std::int64_t(std::floor(extent / voxelSize + 1e-4)) + 1;
        out.spacing[a] = voxelSize;
    }
    return out;
}

openvdb::math::Transform::Ptr makeTransform(const VolumeGeometry& cubic) {
    // OpenVDB multiplies row vectors: world = index · M, so row a of M is the world vector of
    // index axis a (direction column a times the spacing) and row 3 the translation.
    openvdb::Mat4d m = openvdb::Mat4d::identity();
    for (int a = 0; a < 3; ++a)
        for (int r = 0; r < 3; ++r) m(a, r) = cubic.direction(r, a) * cubic.spacing[a];
    for (int r = 0; r < 3; ++r) m(3, r) = cubic.origin[r];
    try {
        return openvdb::math::Transform::createLinearTransform(m);
    } catch (const openvdb::Exception& e) {  // a geometry validate() let through: still bad input
        throw InvalidInput(std::string("the volume's geometry cannot be represented (") + e.what() + ")");
    }
}

CtFormat formatFromPath(const std::string& path) {
    std::string lower = path;
    std::transform(lower.begin(), lower.end(), lower.begin(),
                   [](unsigned char c) { return char(std::tolower(c)); });
    const auto endsWith = [&](const char* suffix) {
        const std::size_t n = std::strlen(suffix);
        return lower.size() >= n && lower.compare(lower.size() - n, n, suffix) == 0;
    };
    if (endsWith(".nii") || endsWith(".nii.gz") || endsWith(".hdr") || endsWith(".img"))
        return CtFormat::Nifti;
    if (endsWith(".nrrd") || endsWith(".nhdr")) return CtFormat::Nrrd;
    if (endsWith(".mha") || endsWith(".mhd")) return CtFormat::MetaImage;
    if (endsWith(".vdb")) return CtFormat::Vdb;
    return CtFormat::Dicom;
}

namespace {

/// Sniff a file's format from its first bytes when the extension says nothing.
std::optional<CtFormat> sniffFormat(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    char buf[352] = {};
    in.read(buf, sizeof buf);
    const auto n = in.gcount();
    if (n >= 132 && std::memcmp(buf + 128, "DICM", 4) == 0) return CtFormat::Dicom;
    if (n >= 348 && (std::memcmp(buf + 344, "n+1", 4) == 0 || std::memcmp(buf + 344, "ni1", 4) == 0))
        return CtFormat::Nifti;
    if (n >= 8 && (std::memcmp(buf + 4, "n+2", 3) == 0 || std::memcmp(buf + 4, "ni2", 3) == 0))
        return CtFormat::Nifti;
    if (n >= 4 && std::memcmp(buf, "NRRD", 4) == 0) return CtFormat::Nrrd;
    if (n >= 10 && std::memcmp(buf, "ObjectType", 10) == 0) return CtFormat::MetaImage;
    if (n >= 4 && std::memcmp(buf, "\x20\x42\x44\x56", 4) == 0) return CtFormat::Vdb;
    return std::nullopt;
}

CtFormat detectFormat(const std::string& path) {
    std::error_code ec;
    if (!fs::exists(path, ec)) throw IoError(path, "no such file or folder");
    if (fs::is_directory(path, ec)) return CtFormat::Dicom;
    const CtFormat byName = formatFromPath(path);
    if (byName != CtFormat::Dicom) return byName;
    if (auto sniffed = sniffFormat(path)) return *sniffed;
    throw InvalidInput(path +
                       ": unrecognised CT format (expected a DICOM folder or file, .nii, .nii.gz, "
                       ".nrrd, .nhdr, .mha, .mhd or .vdb)");
}

CtGrid::Ptr readVdbCtGrid(const std::string& path) {
    openvdb::GridBase::Ptr base;
    std::string names;
    for (const auto& grid : readVdb(path)) {
        names += " '" + grid->getName() + "'";
        if (!base && grid->getName() == "ct") base = grid;
    }
    if (!base)
        throw InvalidInput(path + ": no grid named 'ct' (found:" + (names.empty() ? " none" : names) +
                           ")");
    auto ct = openvdb::gridPtrCast<CtGrid>(base);
    if (!ct)
        throw InvalidInput(path + ": grid 'ct' must be a float grid, got " + base->valueType());
    if (!ct->transform().isLinear())
        throw InvalidInput(path + ": grid 'ct' has a non-linear (frustum) transform");
    if (!hasVolumeIndexBox(*ct)) {
        const CoordBBox box = ct->evalActiveVoxelBoundingBox();
        if (box.empty()) throw InvalidInput(path + ": grid 'ct' has no active voxels");
        setVolumeIndexBox(*ct, box);
    }
    return ct;
}

/// The geometry of `box` in `grid`'s index space.
VolumeGeometry geometryOfGrid(const openvdb::GridBase& grid, const CoordBBox& box) {
    VolumeGeometry g;
    const openvdb::Mat3d lin = indexToWorldLinear(grid.transform());
    for (int a = 0; a < 3; ++a) {
        g.dims[a] = box.dim()[a];
        const Vec3d col(lin(0, a), lin(1, a), lin(2, a));
        g.spacing[a] = col.length();
        for (int r = 0; r < 3; ++r) g.direction(r, a) = col[r] / g.spacing[a];
    }
    g.origin = grid.transform().indexToWorld(box.min());
    return g;
}

/// Streams slices out of a VDB "ct" grid (used to convert .vdb to the other formats).
std::unique_ptr<SliceSource> vdbSliceSource(const std::string& path) {
    auto src = std::make_unique<GridSliceSource>(readVdbCtGrid(path), CoordBBox(), path);
    return src;
}

void checkDenseSize(const VolumeGeometry& g, const CtLoadParams& params, const std::string& path) {
    // Guard against absurd headers before anything is allocated: the product must not overflow
    // and the dense float size must stay below the configured bound.
    long double voxels = 1.0L;
    for (int a = 0; a < 3; ++a) voxels *= (long double)g.dims[a];
    const long double bytes = voxels * 4.0L;
    if (bytes > (long double)params.maxDenseBytes) {
        std::ostringstream msg;
        msg << path << ": volume of " << g.dims[0] << " x " << g.dims[1] << " x " << g.dims[2]
            << " voxels (" << double(bytes / (1024.0L * 1024.0L * 1024.0L))
            << " GiB as dense float) exceeds the limit of "
            << double(params.maxDenseBytes) / (1024.0 * 1024.0 * 1024.0) << " GiB";
        throw InvalidInput(msg.str());
    }
}

double chooseVoxelSize(const VolumeGeometry& g, const CtLoadParams& params, const std::string& path) {
    const double smallest = std::min({g.spacing[0], g.spacing[1], g.spacing[2]});
    if (!params.voxelSize) return smallest;
    const double h = *params.voxelSize;
    if (!std::isfinite(h) || !(h > 0.0)) {
        std::ostringstream msg;
        msg << "--voxel-size must be a positive number of mm, got " << h;
        throw InvalidInput(msg.str());
    }
    if (h < smallest / 8.0) {
        std::ostringstream msg;
        msg << "--voxel-size " << h << " mm is more than 8x finer than the finest spacing of "
            << path << " (" << smallest << " mm)";
        throw InvalidInput(msg.str());
    }
    return h;
}

/// One resampled output slice kept in the streaming window.
struct WindowSlice {
    std::int64_t k = 0;
    std::vector<float> values;
    std::vector<std::uint8_t> boneNear;  ///< band mode: bone within b voxels in-plane
    bool anyBone = false;                ///< band mode: boneNear has a voxel set
    float lowest = 0.0f, highest = 0.0f; ///< range of `values`
    std::vector<std::uint8_t> bone, scratch;  ///< band mode: working buffers, reused
};

/// In-plane Chebyshev dilation of `bone` by `b` voxels (separable running maximum).
void dilate2d(const std::vector<std::uint8_t>& bone, std::int64_t nx, std::int64_t ny, int b,
              std::vector<std::uint8_t>& out, std::vector<std::uint8_t>& rows) {
    // Along i: within each row, the last bone position seen decides the window [i−b, i+b].
    rows.assign(bone.size(), 0);  // scratch kept by the caller: no fresh pages per slice
    for (std::int64_t j = 0; j < ny; ++j) {
        const std::uint8_t* in = &bone[j * nx];
        if (!std::memchr(in, 1, std::size_t(nx))) continue;  // no bone in the row: it stays 0
        std::uint8_t* o = &rows[j * nx];
        std::int64_t last = -(std::int64_t(b) + 1) * 2;  // last bone position seen
        for (std::int64_t i = 0; i < nx + b; ++i) {
            if (i < nx && in[i]) last = i;
            const std::int64_t target = i - b;  // window [target-b, target+b] ends at i
            if (target >= 0 && target < nx) o[target] = (last >= target - b) ? 1 : 0;
        }
    }
    // Along j, row by row (contiguous): per column, the last row with bone seen so far.
    out.assign(bone.size(), 0);
    std::vector<std::int64_t> lastRow(std::size_t(nx), -(std::int64_t(b) + 1) * 2);
    std::int64_t* __restrict last = lastRow.data();
    for (std::int64_t j = 0; j < ny + b; ++j) {
        if (j < ny) {
            const std::uint8_t* __restrict in = &rows[j * nx];
            for (std::int64_t i = 0; i < nx; ++i) last[i] = in[i] ? j : last[i];
        }
        const std::int64_t target = j - b;
        if (target < 0 || target >= ny) continue;
        std::uint8_t* __restrict o = &out[target * nx];
        for (std::int64_t i = 0; i < nx; ++i) o[i] = last[i] >= target - b ? 1 : 0;
    }
}

}  // namespace

std::unique_ptr<SliceSource> openCtSource(const std::string& path, const CtLoadParams& params) {
    const CtFormat format = detectFormat(path);
    std::unique_ptr<SliceSource> src;
    switch (format) {
        case CtFormat::Dicom: src = detail::openDicomSource(path, params.seriesUid, params.voxelSize); break;
        case CtFormat::Nifti: src = detail::openNiftiSource(path); break;
        case CtFormat::Nrrd: src = detail::openItkSource(path, format); break;
        case CtFormat::MetaImage: src = detail::openMetaImageSource(path); break;
        case CtFormat::Vdb: src = vdbSliceSource(path); break;
    }
    src->header().geometry.validate(path);
    checkDenseSize(src->header().geometry, params, path);
    return src;
}

CtHeader readCtHeader(const std::string& path, const CtLoadParams& params) {
    return openCtSource(path, params)->header();
}

CtGrid::Ptr buildCtGrid(SliceSource& source, const CtLoadParams& params, Progress& progress) {
    ProgressScope scope(progress, "load");
    const CtHeader& hdr = source.header();
    const VolumeGeometry& in = hdr.geometry;
    in.validate(hdr.path);
    checkDenseSize(in, params, hdr.path);
    if (params.bandVoxels < 1 || params.bandVoxels > 16) {
        throw InvalidInput("load: band width must be 1..16 voxels, got " +
                           std::to_string(params.bandVoxels));
    }
    const double h = chooseVoxelSize(in, params, hdr.path);
    const VolumeGeometry out = resampledGeometry(in, h);
    checkDenseSize(out, params, hdr.path);

    const std::int64_t nx = out.dims[0], ny = out.dims[1], nz = out.dims[2];
    const std::int64_t sx = in.dims[0], sy = in.dims[1], sz = in.dims[2];
    const std::int64_t planeIn = sx * sy, planeOut = nx * ny;

    // Trilinear resampling in the source index space: output voxel i sits at source index
    // i·h/s. Tables for the in-plane weights; the two source slices around z are cached.
    struct Tap {
        std::int64_t i0;
        float f;
    };
    const auto taps = [&](std::int64_t n, std::int64_t srcN, double s) {
        std::vector<Tap> t{std::size_t(n)};
        for (std::int64_t i = 0; i < n; ++i) {
            double x = double(i) * h / s;
            // Spacings read from float headers differ from h in the 7th digit: snap positions
            // that fall on a source sample (within 1e-4 voxel) onto it.
            if (std::abs(x - std::round(x)) < 1e-4) x = std::round(x);
            std::int64_t i0 = std::int64_t(std::floor(x));
            double f = x - double(i0);
            if (i0 >= srcN - 1) {
                i0 = srcN - 1;
                f = 0.0;
            }
            t[std::size_t(i)] = {i0, float(f)};
        }
        return t;
    };
    const std::vector<Tap> tx = taps(nx, sx, in.spacing[0]);
    const std::vector<Tap> ty = taps(ny, sy, in.spacing[1]);
    const std::vector<Tap> tz = taps(nz, sz, in.spacing[2]);
    // A plain copy only where every output sample is the source sample of the same index: equal
    // counts alone are not enough (a spacing slightly off h keeps the counts but moves every
    // sample; found by StreamingLoad.NearlyIsotropicSpacingIsResampledToo).
    const auto identity = [](const std::vector<Tap>& t, std::int64_t srcN) {
        if (std::int64_t(t.size()) != srcN) return false;
        for (std::size_t i = 0; i < t.size(); ++i)
            if (t[i].i0 != std::int64_t(i) || t[i].f != 0.0f) return false;
        return true;
    };
    const bool inPlaneIdentity = identity(tx, sx) && identity(ty, sy);
    const bool sameSampling = inPlaneIdentity && identity(tz, sz);

    // Two-slot cache of source slices. Requests never go backwards (z increases with the
    // output slice), so evicting the lower slice is always right and the source streams.
    std::vector<float> slot[2] = {std::vector<float>(std::size_t(planeIn)),
                                  std::vector<float>(std::size_t(planeIn))};
    std::int64_t slotK[2] = {-1, -1};
    std::int64_t nextToRead = 0;
    const auto sourceSlice = [&](std::int64_t k) -> const std::vector<float>& {
        for (int s = 0; s < 2; ++s)
            if (slotK[s] == k) return slot[s];
        const int victim = (slotK[0] <= slotK[1]) ? 0 : 1;
        ENGINE_ASSERT(k >= nextToRead, "load: source slices requested out of order");
        while (nextToRead <= k) source.readSlice(nextToRead++, slot[victim].data());
        slotK[victim] = k;
        return slot[victim];
    };
    const auto resampleSlice = [&](std::int64_t kk, std::vector<float>& dst) {
        dst.resize(std::size_t(planeOut));
        if (sameSampling) {  // output slice kk is source slice kk: read it in place (no copy)
            ENGINE_ASSERT(kk == nextToRead, "load: source slices requested out of order");
            source.readSlice(nextToRead++, dst.data());
            return;
        }
        const Tap zt = tz[std::size_t(kk)];
        const std::vector<float>& lower = sourceSlice(zt.i0);
        const std::vector<float>& upper = zt.f > 0.0f ? sourceSlice(zt.i0 + 1) : lower;
        const float fz = zt.f;
        if (inPlaneIdentity) {
            // Only z is resampled (the usual case: in-plane spacing = h, slices farther apart).
            // The same arithmetic as the general case with weights 0 in-plane (kept, so that
            // e.g. −0 becomes +0 exactly as there), but contiguous, so it vectorises.
            const auto same = [](float a) {
                const float ab = a + (a - a) * 0.0f;
                return ab + (ab - ab) * 0.0f;
            };
            tbb::parallel_for(tbb::blocked_range<std::int64_t>(0, ny, 64), [&](const tbb::blocked_range<std::int64_t>& rows) {
                const std::int64_t n = nx, stride = sx;  // locals: the loops below vectorise
                const float w = fz;
                for (std::int64_t j = rows.begin(); j != rows.end(); ++j) {
                    const float* __restrict lo = lower.data() + j * stride;
                    const float* __restrict up = upper.data() + j * stride;
                    float* __restrict o = dst.data() + j * n;
                    if (w > 0.0f) {
                        for (std::int64_t i = 0; i < n; ++i) {
                            const float l = same(lo[i]);
                            o[i] = l + (same(up[i]) - l) * w;
                        }
                    } else {
                        for (std::int64_t i = 0; i < n; ++i) o[i] = same(lo[i]);
                    }
                }
            });
            return;
        }
        tbb::parallel_for(std::int64_t(0), ny, [&](std::int64_t j) {
            const Tap yt = ty[std::size_t(j)];
            const std::int64_t j1 = yt.f > 0.0f ? yt.i0 + 1 : yt.i0;
            for (std::int64_t i = 0; i < nx; ++i) {
                const Tap xt = tx[std::size_t(i)];
                const std::int64_t i1 = xt.f > 0.0f ? xt.i0 + 1 : xt.i0;
                const auto bilinear = [&](const std::vector<float>& src) {
                    const float a = src[yt.i0 * sx + xt.i0], b = src[yt.i0 * sx + i1];
                    const float c = src[j1 * sx + xt.i0], d = src[j1 * sx + i1];
                    const float ab = a + (b - a) * xt.f, cd = c + (d - c) * xt.f;
                    return ab + (cd - ab) * yt.f;
                };
                const float lo = bilinear(lower);
                dst[j * nx + i] = fz > 0.0f ? lo + (bilinear(upper) - lo) * fz : lo;
            }
        });
    };

    auto ct = CtGrid::create(kBackgroundHu);
    ct->setName("ct");
    ct->setTransform(makeTransform(out));
    setVolumeIndexBox(*ct, CoordBBox(Coord(0), Coord(int(nx - 1), int(ny - 1), int(nz - 1))));
    ct->insertMeta("units", openvdb::StringMetadata("HU"));
    ct->insertMeta("space", openvdb::StringMetadata("LPS"));
    ct->insertMeta("source_path", openvdb::StringMetadata(hdr.path));
    ct->insertMeta("source_format", openvdb::StringMetadata(toString(hdr.format)));
    ct->insertMeta("source_spacing_mm", openvdb::Vec3DMetadata(in.spacing));
    const bool band = params.boneBandThreshold.has_value();
    const float rho0 = band ? *params.boneBandThreshold : 0.0f;
    const int b = band ? params.bandVoxels : 0;
    if (band) {
        ct->insertMeta("keep_policy", openvdb::StringMetadata("bone band"));
        ct->insertMeta("bone_band_threshold_hu", openvdb::FloatMetadata(rho0));
        ct->insertMeta("band_voxels", openvdb::Int32Metadata(b));
    } else {
        ct->insertMeta("keep_policy", openvdb::StringMetadata("non-air"));
        ct->insertMeta("air_cutoff_hu", openvdb::FloatMetadata(params.airCutoff));
    }

    using LeafT = CtTree::LeafNodeType;
    constexpr int kLeaf = int(LeafT::DIM);
    const std::int64_t blocksX = (nx + kLeaf - 1) / kLeaf, blocksY = (ny + kLeaf - 1) / kLeaf;
    // The slices of the window, by pointer into `pool`, which owns every slice made (so that
    // nothing leaks when a stage throws). A slice leaving the window is reused: per-slice
    // vectors of a few hundred KB each would be fresh pages every time.
    std::deque<WindowSlice*> window;
    std::vector<std::unique_ptr<WindowSlice>> pool;
    std::vector<WindowSlice*> spare;
    std::mutex spareMutex;
    std::vector<std::vector<std::uint8_t>> keep{std::size_t(kLeaf)};

    // Emit the leaf-thick slab of output slices [s, s+8): every 8x8x8 block with a kept voxel
    // becomes a leaf node; leaves are built in parallel and added in a fixed order.
    const auto emitSlab = [&](std::int64_t s) {
        const std::int64_t e = std::min(s + kLeaf, nz);
        const auto sliceAt = [&](std::int64_t k) -> const WindowSlice& {
            return *window[std::size_t(k - window.front()->k)];
        };
        if (band) {  // no bone within b slices of the slab: nothing is kept, no leaf to build
            bool any = false;
            for (std::int64_t kk = std::max<std::int64_t>(0, s - b); kk <= std::min(nz - 1, e - 1 + b) && !any; ++kk)
                any = sliceAt(kk).anyBone;
            if (!any) return;
        }
        // The keep flags of the slab's slices, side by side (each writes its own buffer).
        tbb::parallel_for(s, e, [&](std::int64_t k) {
            auto& kp = keep[std::size_t(k - s)];
            const auto& vals = sliceAt(k).values;
            kp.assign(std::size_t(planeOut), 0);
            if (band) {
                for (std::int64_t kk = std::max<std::int64_t>(0, k - b);
                     kk <= std::min(nz - 1, k + b); ++kk) {
                    if (!sliceAt(kk).anyBone) continue;  // an all-air slice adds nothing
                    // Raw pointers: through the vectors, every byte store could alias the
                    // vectors' own pointers (unsigned char), and the loop would not vectorise.
                    // The count as a local too: a byte store may alias a captured reference.
                    const std::uint8_t* __restrict near = sliceAt(kk).boneNear.data();
                    std::uint8_t* __restrict out = kp.data();
                    const std::int64_t n = planeOut;
                    for (std::int64_t v = 0; v < n; ++v) out[v] |= near[v];
                }
            } else {
                const float cutoff = params.airCutoff;
                const float* __restrict in = vals.data();
                std::uint8_t* __restrict out = kp.data();
                const std::int64_t n = planeOut;
                for (std::int64_t v = 0; v < n; ++v) out[v] = in[v] >= cutoff;
            }
        });
        std::vector<std::vector<LeafT*>> rows{std::size_t(blocksY)};
        tbb::parallel_for(std::int64_t(0), blocksY, [&](std::int64_t by) {
            for (std::int64_t bx = 0; bx < blocksX; ++bx) {
                LeafT* leaf = nullptr;
                const Coord origin(int(bx * kLeaf), int(by * kLeaf), int(s));
                for (std::int64_t k = s; k < e; ++k) {
                    const auto& vals = sliceAt(k).values;
                    const auto& kp = keep[std::size_t(k - s)];
                    const std::int64_t i0 = bx * kLeaf, i1 = std::min(nx, i0 + kLeaf);
                    for (std::int64_t j = by * kLeaf; j < std::min(ny, (by + 1) * kLeaf); ++j) {
                        const std::uint8_t* row = kp.data() + j * nx;
                        if (i1 - i0 == kLeaf) {  // eight keep flags at once: most rows keep nothing
                            std::uint64_t any;
                            std::memcpy(&any, row + i0, sizeof any);
                            if (!any) continue;
                        }
                        for (std::int64_t i = i0; i < i1; ++i) {
                            if (!row[i]) continue;
                            if (!leaf) leaf = new LeafT(origin, kBackgroundHu, false);
                            leaf->setValueOn(Coord(int(i), int(j), int(k)), vals[j * nx + i]);
                        }
                    }
                }
                if (leaf) rows[std::size_t(by)].push_back(leaf);
            }
        });
        for (auto& row : rows)
            for (LeafT* leaf : row) ct->tree().addLeaf(leaf);
    };

    // Three stages over the output slices, overlapped (oneTBB pipeline): (1) in order, read
    // and resample the slice (the source streams: one reader); (2) any order, its range, bone
    // and in-plane band; (3) in order, into the window, and every slab that is complete becomes
    // leaves. The result is that of doing them one slice at a time.
    std::int64_t nextSlab = 0, nextSlice = 0;
    float lowest = std::numeric_limits<float>::infinity(), highest = -lowest;
    const auto produce = [&](tbb::flow_control& flow) -> WindowSlice* {
        if (nextSlice >= nz || scope.stopRequested()) {
            flow.stop();
            return nullptr;
        }
        WindowSlice* slice = nullptr;
        {
            const std::lock_guard<std::mutex> lock(spareMutex);
            if (!spare.empty()) {
                slice = spare.back();
                spare.pop_back();
            } else {
                pool.push_back(std::make_unique<WindowSlice>());
                slice = pool.back().get();
            }
        }
        slice->k = nextSlice++;
        resampleSlice(slice->k, slice->values);
        return slice;
    };
    const auto examine = [&](WindowSlice* slice) -> WindowSlice* {
        {
            // Range, four lanes at a time. MINPS(a, b) is exactly `a < b ? a : b` (and MAXPS
            // `a > b ? a : b`), but the compiler may not turn the expression into it (signed
            // zeros, NaN), so the scalar loop stayed scalar.
            const float* __restrict vals = slice->values.data();
            const std::int64_t planeOut = nx * ny;  // a local: the loops below vectorise
            float low = std::numeric_limits<float>::infinity(), high = -low;
            __m128 lo = _mm_set1_ps(low), hi = _mm_set1_ps(high);
            std::int64_t v = 0;
            for (; v + 4 <= planeOut; v += 4) {
                const __m128 x = _mm_loadu_ps(vals + v);
                lo = _mm_min_ps(x, lo);
                hi = _mm_max_ps(x, hi);
            }
            alignas(16) float l4[4], h4[4];
            _mm_store_ps(l4, lo);
            _mm_store_ps(h4, hi);
            for (int l = 0; l < 4; ++l) {
                low = l4[l] < low ? l4[l] : low;
                high = h4[l] > high ? h4[l] : high;
            }
            for (; v < planeOut; ++v) {
                low = vals[v] < low ? vals[v] : low;
                high = vals[v] > high ? vals[v] : high;
            }
            slice->lowest = low;
            slice->highest = high;
        }
        if (band) {
            slice->bone.resize(std::size_t(planeOut));
            const float* __restrict vals = slice->values.data();
            std::uint8_t* __restrict isBone = slice->bone.data();
            const std::int64_t n = planeOut;
            const float threshold = rho0;
            for (std::int64_t v = 0; v < n; ++v) isBone[v] = vals[v] >= threshold;
            // A slice without bone (most of a body scan) has an empty band: no dilation.
            slice->anyBone = std::find(slice->bone.begin(), slice->bone.end(), std::uint8_t(1)) != slice->bone.end();
            if (slice->anyBone)
                dilate2d(slice->bone, nx, ny, b, slice->boneNear, slice->scratch);
            else
                slice->boneNear.assign(slice->bone.size(), 0);
        }
        return slice;
    };
    const auto consume = [&](WindowSlice* slice) {
        const std::int64_t kk = slice->k;
        lowest = slice->lowest < lowest ? slice->lowest : lowest;
        highest = slice->highest > highest ? slice->highest : highest;
        window.push_back(slice);
        // A slab is complete once the slices b beyond its end are in the window.
        while (nextSlab < nz && (std::min(nextSlab + kLeaf, nz) - 1 + b <= kk || kk == nz - 1)) {
            emitSlab(nextSlab);
            nextSlab += kLeaf;
            while (!window.empty() && window.front()->k < nextSlab - b) {
                {
                    const std::lock_guard<std::mutex> lock(spareMutex);
                    spare.push_back(window.front());
                }
                window.pop_front();
            }
        }
        scope.setFraction(double(kk + 1) / double(nz));
    };
    tbb::parallel_pipeline(4, tbb::make_filter<void, WindowSlice*>(tbb::filter_mode::serial_in_order, produce) &
                                  tbb::make_filter<WindowSlice*, WindowSlice*>(tbb::filter_mode::parallel, examine) &
                                  tbb::make_filter<WindowSlice*, void>(tbb::filter_mode::serial_in_order, consume));
    scope.throwIfCancelled();
    // The range of the whole (resampled) volume, kept voxels or not: a threshold above it is
    // reported with the range users can act on.
    ct->insertMeta("ct_min_hu", openvdb::FloatMetadata(lowest));
    ct->insertMeta("ct_max_hu", openvdb::FloatMetadata(highest));
    return ct;
}

CtGrid::Ptr loadCt(const std::string& path, const CtLoadParams& params, Progress& progress) {
    auto source = openCtSource(path, params);
    return buildCtGrid(*source, params, progress);
}

GridMemory gridMemory(const CtGrid& ct) {
    GridMemory m;
    m.treeBytes = ct.memUsage();
    m.activeVoxels = ct.activeVoxelCount();
    const CoordBBox box = hasVolumeIndexBox(ct) ? volumeIndexBox(ct) : ct.evalActiveVoxelBoundingBox();
    const std::uint64_t voxels = box.empty() ? 0 : std::uint64_t(box.volume());
    m.denseFloatBytes = voxels * 4;
    m.denseInt16Bytes = voxels * 2;
    return m;
}

GridSliceSource::GridSliceSource(CtGrid::ConstPtr grid, const CoordBBox& box, const std::string& path)
    : mGrid(std::move(grid)), mBox(box.empty() ? volumeIndexBox(*mGrid) : box) {
    mHeader.path = path;
    mHeader.format = CtFormat::Vdb;
    mHeader.geometry = geometryOfGrid(*mGrid, mBox);
    mHeader.storedType = "float32";
    mHeader.orientationSource = "vdb transform";
    mHeader.geometry.validate(path);
}

void GridSliceSource::readSlice(std::int64_t k, float* out) {
    auto acc = mGrid->getConstAccessor();
    const auto& d = mHeader.geometry.dims;
    for (std::int64_t j = 0; j < d[1]; ++j)
        for (std::int64_t i = 0; i < d[0]; ++i)
            out[j * d[0] + i] = acc.getValue(mBox.min() + Coord(int(i), int(j), int(k)));
}

}  // namespace engine
