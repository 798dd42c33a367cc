// SPDX-License-Identifier: Apache-2.0
#include "engine/meshing/display_mesh.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <vector>

namespace engine {

namespace {

/// A cube's key: three 21-bit cell coordinates, offset so that ±1 000 km fit at 1 µm cells.
std::uint64_t cellKey(const openvdb::Vec3f& p, double inverseCell) {
    std::uint64_t key = 0;
    for (int a = 0; a < 3; ++a) {
        const auto c = std::int64_t(std::floor(double(p[a]) * inverseCell)) + (std::int64_t(1) << 20);
        key = (key << 21) | (std::uint64_t(std::clamp<std::int64_t>(c, 0, (std::int64_t(1) << 21) - 1)));
    }
    return key;
}

}  // namespace

Mesh clusterVertices(const Mesh& mesh, double cellMm) {
    if (!(cellMm > 0.0)) throw std::invalid_argument("clusterVertices: the cell must be > 0 mm");
    const std::size_t n = mesh.points.size();
    const double inverse = 1.0 / cellMm;
    // (key, point) sorted by key: the points of one cube become one run.
    std::vector<std::pair<std::uint64_t, std::uint32_t>> keyed(n);
    tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) {
        keyed[i] = {cellKey(mesh.points[i], inverse), std::uint32_t(i)};
    });
    tbb::parallel_sort(keyed.begin(), keyed.end());
    Mesh out;
    std::vector<std::uint32_t> cluster(n);
    std::vector<double> sum;
    std::vector<std::uint32_t> count;
    for (std::size_t i = 0; i < n;) {
        std::size_t j = i;
        std::array<double, 3> s{0.0, 0.0, 0.0};
        for (; j < n && keyed[j].first == keyed[i].first; ++j) {
            const auto& p = mesh.points[keyed[j].second];
            for (int a = 0; a < 3; ++a) s[std::size_t(a)] += p[a];
            cluster[keyed[j].second] = std::uint32_t(out.points.size());
        }
        const double m = double(j - i);
        out.points.push_back(openvdb::Vec3f(float(s[0] / m), float(s[1] / m), float(s[2] / m)));
        i = j;
    }
    std::vector<openvdb::Vec3I> tris;
    tris.reserve(mesh.triangles.size() / 2);
    for (const auto& t : mesh.triangles) {
        const std::uint32_t a = cluster[t[0]], b = cluster[t[1]], c = cluster[t[2]];
        if (a == b || b == c || a == c) continue;
        tris.emplace_back(a, b, c);
    }
    // One copy of triangles with the same corners (in the same rotation-normalised order).
    const auto canonical = [](const openvdb::Vec3I& t) {
        const int r = t[0] < t[1] ? (t[0] < t[2] ? 0 : 2) : (t[1] < t[2] ? 1 : 2);
        return openvdb::Vec3I(t[r], t[(r + 1) % 3], t[(r + 2) % 3]);
    };
    for (auto& t : tris) t = canonical(t);
    tbb::parallel_sort(tris.begin(), tris.end(), [](const openvdb::Vec3I& x, const openvdb::Vec3I& y) {
        return std::lexicographical_compare(x.asPointer(), x.asPointer() + 3, y.asPointer(), y.asPointer() + 3);
    });
    tris.erase(std::unique(tris.begin(), tris.end()), tris.end());
    out.triangles.assign(tris.begin(), tris.end());
    return out;
}

DisplayMesh displayMesh(const Mesh& mesh, std::size_t maxTriangles, double startCellMm) {
    DisplayMesh d;
    d.sourceTriangles = mesh.triangles.size();
    if (mesh.triangles.size() <= maxTriangles) {
        d.mesh = mesh;
        return d;
    }
    double cell = std::max(startCellMm, 1e-3);
    for (int round = 0; round < 40; ++round, cell *= 1.25) {
        d.mesh = clusterVertices(mesh, cell);
        d.cellMm = cell;
        if (d.mesh.triangles.size() <= maxTriangles) break;
    }
    return d;
}

}  // namespace engine
