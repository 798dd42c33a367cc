// SPDX-License-Identifier: Apache-2.0
#include "engine/meshing/self_intersections.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/parallel_sort.h>

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/intersections.h>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

namespace engine {

namespace {
using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = K::Point_3;

struct Box {
    std::array<double, 3> lo, hi;
    bool overlaps(const Box& o) const {
        for (int a = 0; a < 3; ++a)
            if (lo[a] > o.hi[a] || o.lo[a] > hi[a]) return false;
        return true;
    }
};

/// Triangle t's plane, for a quick side test: n·x − offset, clear beyond
/// margin·(1 + |x|) (far above the rounding of these sums; nearer, the exact predicates decide).
struct PlaneOf {
    openvdb::Vec3d n;
    double offset = 0.0, margin = 0.0;
};

/// Whether the corners of triangle u other than those it shares with t all lie clearly on one
/// side of t's plane.
bool clearlyOffPlane(const std::vector<openvdb::Vec3d>& q, const std::vector<double>& norm,
                     const PlaneOf& plane, const openvdb::Vec3I& t, const openvdb::Vec3I& u) {
    int side = 0;
    for (int j = 0; j < 3; ++j) {
        if (u[j] == t[0] || u[j] == t[1] || u[j] == t[2]) continue;
        const double d = plane.n.dot(q[u[j]]) - plane.offset, m = plane.margin * (1.0 + norm[u[j]]);
        const int sd = d > m ? 1 : (d < -m ? -1 : 0);
        if (sd == 0 || (side != 0 && sd != side)) return false;
        side = sd;
    }
    return true;
}

/// Whether triangles t and u (vertex indices) meet other than in what they share.
bool meet(const std::vector<openvdb::Vec3d>& q, const openvdb::Vec3I& t, const openvdb::Vec3I& u) {
    const auto p = [&](std::uint32_t v) { return Point(q[v][0], q[v][1], q[v][2]); };
    int shared = 0;
    std::array<int, 3> inU{-1, -1, -1};  // per corner of t: its corner in u, or −1
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
            if (t[i] == u[j]) {
                inU[std::size_t(i)] = j;
                ++shared;
            }
    const K::Triangle_3 tt(p(t[0]), p(t[1]), p(t[2])), tu(p(u[0]), p(u[1]), p(u[2]));
    if (shared == 0) return CGAL::do_intersect(tt, tu);
    if (shared == 3) return true;  // the same triangle twice
    if (shared == 2) {
        // A fold: the two opposite corners in one plane, on one side of the common edge.
        int a = -1, b = -1, c = -1;
        for (int i = 0; i < 3; ++i) (inU[std::size_t(i)] >= 0 ? (a < 0 ? a : b) : c) = i;
        int d = 0;
        while (u[d] == t[a] || u[d] == t[b]) ++d;
        const Point pa = p(t[a]), pb = p(t[b]), pc = p(t[c]), pd = p(u[d]);
        return CGAL::orientation(pa, pb, pc, pd) == CGAL::COPLANAR &&
               CGAL::coplanar_orientation(pa, pb, pc, pd) == CGAL::POSITIVE;
    }
    // One common vertex: the edge of each opposite to it against the other triangle.
    int i = 0;
    while (inU[std::size_t(i)] < 0) ++i;
    const int j = inU[std::size_t(i)];
    const K::Segment_3 st(p(t[(i + 1) % 3]), p(t[(i + 2) % 3])), su(p(u[(j + 1) % 3]), p(u[(j + 2) % 3]));
    return CGAL::do_intersect(st, tu) || CGAL::do_intersect(su, tt);
}
}  // namespace

std::size_t countMeshSelfIntersections(const Mesh& mesh) {
    const auto& T = mesh.triangles;
    if (T.size() < 2) return 0;
    std::vector<openvdb::Vec3d> q(mesh.points.begin(), mesh.points.end());
    const auto p = [&](std::uint32_t v) { return Point(q[v][0], q[v][1], q[v][2]); };
    std::vector<Box> box(T.size());
    std::vector<char> degenerate(T.size(), 0);
    std::vector<double> norm(q.size());
    for (std::size_t v = 0; v < q.size(); ++v) norm[v] = q[v].length();
    std::vector<PlaneOf> plane(T.size());
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, T.size(), 4096),
        [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t t = r.begin(); t != r.end(); ++t) {
                const openvdb::Vec3d &a = q[T[t][0]], &b = q[T[t][1]], &c = q[T[t][2]];
                for (std::size_t k = 0; k < 3; ++k) {
                    box[t].lo[k] = std::min({a[int(k)], b[int(k)], c[int(k)]});
                    box[t].hi[k] = std::max({a[int(k)], b[int(k)], c[int(k)]});
                }
                degenerate[t] = T[t][0] == T[t][1] || T[t][1] == T[t][2] || T[t][0] == T[t][2] ||
                                CGAL::collinear(p(T[t][0]), p(T[t][1]), p(T[t][2]));
                plane[t].n = (b - a).cross(c - a);
                plane[t].offset = plane[t].n.dot(a);
                plane[t].margin = 1e-9 * plane[t].n.length() * (1.0 + norm[T[t][0]]);
            }
        });
    double size = 0.0;
    std::array<double, 3> origin{1e300, 1e300, 1e300};
    for (const Box& b : box)
        for (std::size_t k = 0; k < 3; ++k) {
            size = std::max(size, b.hi[k] - b.lo[k]);
            origin[k] = std::min(origin[k], b.lo[k]);
        }
    if (!(size > 0.0)) return 0;
    // Separated by either plane, two triangles meet at most in what they share.
    const auto test = [&](std::size_t t, std::size_t u) {
        if (clearlyOffPlane(q, norm, plane[t], T[t], T[u]) ||
            clearlyOffPlane(q, norm, plane[u], T[u], T[t]))
            return false;
        return meet(q, T[t], T[u]);
    };
    // Cells as large as the largest triangle's box: boxes that overlap have their low corners
    // in the same or neighbouring cells.
    const auto cellOf = [&](std::size_t t) {
        std::array<std::int64_t, 3> c{};
        for (std::size_t k = 0; k < 3; ++k)
            c[k] = std::int64_t(std::floor((box[t].lo[k] - origin[k]) / size));
        return c;
    };
    const auto key = [](const std::array<std::int64_t, 3>& c) {
        return (std::uint64_t(c[0]) << 42) | (std::uint64_t(c[1]) << 21) | std::uint64_t(c[2]);
    };
    std::vector<std::pair<std::uint64_t, std::uint32_t>> order(T.size());
    tbb::parallel_for(std::size_t(0), T.size(), [&](std::size_t t) {
        order[t] = {key(cellOf(t)), std::uint32_t(t)};
    });
    tbb::parallel_sort(order.begin(), order.end());
    // Visited in cell order, so that neighbouring work is near in memory.
    return tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, order.size(), 1024), std::size_t(0),
        [&](const tbb::blocked_range<std::size_t>& range, std::size_t count) {
            for (std::size_t i = range.begin(); i != range.end(); ++i) {
                const std::size_t t = order[i].second;
                if (degenerate[t]) continue;
                const auto c = cellOf(t);
                // Each pair once: the other triangle's cell is this one (and then it comes
                // later in the order) or one of the 13 neighbours ahead of it, (1, *, *),
                // (0, 1, *), (0, 0, 1); the cells along z of one (x, y) are one run of keys.
                constexpr int kRuns[5][3] = {
                    {1, -1, -1}, {1, 0, -1}, {1, 1, -1}, {0, 1, -1}, {0, 0, 0}};
                for (const auto& run : kRuns) {
                    if (c[1] + run[1] < 0) continue;
                    const std::uint64_t first = key(
                        {c[0] + run[0], c[1] + run[1], std::max<std::int64_t>(0, c[2] + run[2])});
                    const std::uint64_t last = key({c[0] + run[0], c[1] + run[1], c[2] + 1});
                    auto it = run[0] == 0 && run[1] == 0
                                  ? order.begin() + std::ptrdiff_t(i) + 1
                                  : std::lower_bound(order.begin(), order.end(),
                                                     std::make_pair(first, std::uint32_t(0)));
                    for (; it != order.end() && it->first <= last; ++it) {
                        const std::size_t u = it->second;
                        if (degenerate[u] || !box[t].overlaps(box[u])) continue;
                        count += test(t, u);
                    }
                }
            }
            return count;
        },
        [](std::size_t a, std::size_t b) { return a + b; });
}

}  // namespace engine
