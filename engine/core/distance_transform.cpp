// SPDX-License-Identifier: Apache-2.0
#include "engine/core/distance_transform.h"

#include <tbb/parallel_for.h>

#include <cmath>
#include <limits>

namespace engine {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
/// Boxes of at least this many voxels run each pass in parallel.
constexpr std::size_t kParallelVoxels = std::size_t(1) << 18;

/// One 1-D pass: d[i] := min_j (f[j] + (i-j)²) over a line with `n` samples at `stride`.
void envelope(float* line, std::ptrdiff_t stride, int n, std::vector<float>& f, std::vector<int>& v,
              std::vector<float>& z) {
    f.resize(std::size_t(n));
    v.resize(std::size_t(n));
    z.resize(std::size_t(n) + 1);
    int first = -1;
    for (int i = 0; i < n; ++i) {
        f[std::size_t(i)] = line[i * stride];
        if (first < 0 && f[std::size_t(i)] < kInf) first = i;
    }
    if (first < 0) return;  // nothing in the set on this line: stays +inf
    int k = 0;
    v[0] = first;
    z[0] = -kInf;
    z[1] = kInf;
    for (int q = first + 1; q < n; ++q) {
        if (!(f[std::size_t(q)] < kInf)) continue;
        float s;
        for (;;) {
            const int p = v[std::size_t(k)];
            s = ((f[std::size_t(q)] + float(q) * float(q)) - (f[std::size_t(p)] + float(p) * float(p))) /
                (2.0f * float(q - p));
            if (s <= z[std::size_t(k)] && k > 0) {
                --k;
                continue;
            }
            break;
        }
        ++k;
        v[std::size_t(k)] = q;
        z[std::size_t(k)] = s;
        z[std::size_t(k) + 1] = kInf;
    }
    k = 0;
    for (int i = 0; i < n; ++i) {
        while (z[std::size_t(k) + 1] < float(i)) ++k;
        const int p = v[std::size_t(k)];
        const float d = float(i - p);
        line[i * stride] = d * d + f[std::size_t(p)];
    }
}

}  // namespace

DenseField squaredDistanceToSet(const CoordBBox& box, const std::function<bool(const Coord&)>& inSet) {
    DenseField out;
    out.box = box;
    if (box.empty()) return out;
    const Coord dim = box.dim();
    const int nx = dim.x(), ny = dim.y(), nz = dim.z();
    out.values.assign(std::size_t(nx) * std::size_t(ny) * std::size_t(nz), kInf);
    float* data = out.values.data();
    // fn(i) for i in [0, n): in parallel for a large box, else in order on this thread (the hole
    // filling's boxes are small and many, and run in parallel themselves).
    const bool parallel = out.values.size() >= kParallelVoxels;
    const auto each = [parallel](int n, const auto& fn) {
        if (parallel) {
            tbb::parallel_for(0, n, fn);
        } else {
            for (int i = 0; i < n; ++i) fn(i);
        }
    };
    each(nx, [&](int x) {
        for (int y = 0; y < ny; ++y)
            for (int z = 0; z < nz; ++z)
                if (inSet(Coord(box.min().x() + x, box.min().y() + y, box.min().z() + z)))
                    data[(std::size_t(x) * std::size_t(ny) + std::size_t(y)) * std::size_t(nz) + std::size_t(z)] = 0.0f;
    });
    // z lines, then y lines, then x lines.
    each(nx, [&](int x) {
        std::vector<float> f, zz;
        std::vector<int> v;
        for (int y = 0; y < ny; ++y)
            envelope(data + (std::size_t(x) * std::size_t(ny) + std::size_t(y)) * std::size_t(nz), 1, nz, f, v, zz);
    });
    each(nx, [&](int x) {
        std::vector<float> f, zz;
        std::vector<int> v;
        for (int z = 0; z < nz; ++z)
            envelope(data + std::size_t(x) * std::size_t(ny) * std::size_t(nz) + std::size_t(z), std::ptrdiff_t(nz), ny,
                     f, v, zz);
    });
    each(ny, [&](int y) {
        std::vector<float> f, zz;
        std::vector<int> v;
        for (int z = 0; z < nz; ++z)
            envelope(data + std::size_t(y) * std::size_t(nz) + std::size_t(z), std::ptrdiff_t(ny) * std::ptrdiff_t(nz),
                     nx, f, v, zz);
    });
    return out;
}

}  // namespace engine
