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
    out.triangles.reserve(mesh.triangles.size() / 2);
    for (const auto& t : mesh.triangles) {
        const std::uint32_t a = cluster[t[0]], b = cluster[t[1]], c = cluster[t[2]];
        if (a == b || b == c || a == c) continue;
        out.triangles.emplace_back(a, b, c);
    }
    return out;
}

DisplayMesh displayMesh(const Mesh& mesh, std::size_t maxTriangles, double startCellMm) {
    DisplayMesh d;
    d.sourceTriangles = mesh.triangles.size();
    if (mesh.triangles.size() <= maxTriangles) {
        d.mesh = mesh;
        return d;
    }
    // Clustering a mesh of edge e on cells c keeps about (e/c)² of its triangles, fewer on
    // flat parts: the first cell from the mean edge and the wanted ratio (most meshes need
    // one round), never below `startCellMm`.
    double edges = 0.0;
    const std::size_t sample = std::min<std::size_t>(mesh.triangles.size(), 4096);
    const std::size_t stride = mesh.triangles.size() / sample;
    for (std::size_t i = 0; i < sample; ++i) {
        const auto& t = mesh.triangles[i * stride];
        edges += (mesh.points[t[1]] - mesh.points[t[0]]).length();
    }
    const double meanEdge = edges / double(sample);
    const double estimate = 0.8 * meanEdge * std::sqrt(double(mesh.triangles.size()) / double(std::max<std::size_t>(maxTriangles, 1)));
    double cell = std::max({startCellMm, estimate, 1e-3});
    for (int round = 0; round < 40; ++round, cell *= 1.25) {
        d.mesh = clusterVertices(mesh, cell);
        d.cellMm = cell;
        if (d.mesh.triangles.size() <= maxTriangles) break;
    }
    return d;
}

}  // namespace engine
