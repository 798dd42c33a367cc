// SPDX-License-Identifier: Apache-2.0
#include "engine/meshing/self_intersections.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/intersections.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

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

/// The side of triangle t's plane that point x is on, if clearly on one: +1 or −1, else 0 (then
/// only the exact predicates decide). The margin is far above double rounding of these sums.
int clearSide(const std::vector<openvdb::Vec3d>& q, const openvdb::Vec3I& t, const openvdb::Vec3d& x) {
    const openvdb::Vec3d n = (q[t[1]] - q[t[0]]).cross(q[t[2]] - q[t[0]]);
    const double d = n.dot(x - q[t[0]]);
    const double margin = 1e-9 * n.length() * (1.0 + x.length() + q[t[0]].length());
    return d > margin ? 1 : (d < -margin ? -1 : 0);
}

/// Whether the corners of u other than those shared with t all lie clearly on one side of t's plane.
bool clearlyOffPlane(const std::vector<openvdb::Vec3d>& q, const openvdb::Vec3I& t, const openvdb::Vec3I& u) {
    int side = 0;
    for (int j = 0; j < 3; ++j) {
        if (u[j] == t[0] || u[j] == t[1] || u[j] == t[2]) continue;
        const int s = clearSide(q, t, q[u[j]]);
        if (s == 0 || (side != 0 && s != side)) return false;
        side = s;
    }
    return true;
}

/// Whether triangles t and u (vertex indices) meet other than in what they share.
bool meet(const std::vector<Point>& p, const std::vector<openvdb::Vec3d>& q, const openvdb::Vec3I& t,
          const openvdb::Vec3I& u) {
    // Separated by either plane: they meet at most in what they share.
    if (clearlyOffPlane(q, t, u) || clearlyOffPlane(q, u, t)) return false;
    int shared = 0;
    std::array<int, 3> inU{-1, -1, -1};  // per corner of t: its corner in u, or −1
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
            if (t[i] == u[j]) {
                inU[std::size_t(i)] = j;
                ++shared;
            }
    const K::Triangle_3 tt(p[t[0]], p[t[1]], p[t[2]]), tu(p[u[0]], p[u[1]], p[u[2]]);
    if (shared == 0) return CGAL::do_intersect(tt, tu);
    if (shared == 3) return true;  // the same triangle twice
    if (shared == 2) {
        // A fold: the two opposite corners in one plane, on one side of the common edge.
        int a = -1, b = -1, c = -1;
        for (int i = 0; i < 3; ++i) (inU[std::size_t(i)] >= 0 ? (a < 0 ? a : b) : c) = i;
        int d = 0;
        while (u[d] == t[a] || u[d] == t[b]) ++d;
        const Point &pa = p[t[a]], &pb = p[t[b]], &pc = p[t[c]], &pd = p[u[d]];
        return CGAL::orientation(pa, pb, pc, pd) == CGAL::COPLANAR &&
               CGAL::coplanar_orientation(pa, pb, pc, pd) == CGAL::POSITIVE;
    }
    // One common vertex: the edge of each opposite to it against the other triangle.
    int i = 0;
    while (inU[std::size_t(i)] < 0) ++i;
    const int j = inU[std::size_t(i)];
    const K::Segment_3 st(p[t[(i + 1) % 3]], p[t[(i + 2) % 3]]), su(p[u[(j + 1) % 3]], p[u[(j + 2) % 3]]);
    return CGAL::do_intersect(st, tu) || CGAL::do_intersect(su, tt);
}
}  // namespace

std::size_t countMeshSelfIntersections(const Mesh& mesh) {
    const auto& T = mesh.triangles;
    if (T.size() < 2) return 0;
    std::vector<Point> p;
    std::vector<openvdb::Vec3d> q;
    p.reserve(mesh.points.size());
    q.reserve(mesh.points.size());
    for (const auto& x : mesh.points) {
        p.emplace_back(x[0], x[1], x[2]);
        q.emplace_back(x);
    }
    std::vector<Box> box(T.size());
    std::vector<char> degenerate(T.size(), 0);
    double size = 0.0;
    std::array<double, 3> origin{1e300, 1e300, 1e300};
    for (std::size_t t = 0; t < T.size(); ++t) {
        const auto &a = mesh.points[T[t][0]], &b = mesh.points[T[t][1]], &c = mesh.points[T[t][2]];
        for (int k = 0; k < 3; ++k) {
            box[t].lo[std::size_t(k)] = std::min({double(a[k]), double(b[k]), double(c[k])});
            box[t].hi[std::size_t(k)] = std::max({double(a[k]), double(b[k]), double(c[k])});
            size = std::max(size, box[t].hi[std::size_t(k)] - box[t].lo[std::size_t(k)]);
            origin[std::size_t(k)] = std::min(origin[std::size_t(k)], box[t].lo[std::size_t(k)]);
        }
        degenerate[t] = T[t][0] == T[t][1] || T[t][1] == T[t][2] || T[t][0] == T[t][2] ||
                        CGAL::collinear(p[T[t][0]], p[T[t][1]], p[T[t][2]]);
    }
    if (!(size > 0.0)) return 0;
    // Cells as large as the largest triangle's box: boxes that overlap have their low corners
    // in the same or neighbouring cells.
    const auto cellOf = [&](std::size_t t) {
        std::array<std::int64_t, 3> c{};
        for (std::size_t k = 0; k < 3; ++k) c[k] = std::int64_t(std::floor((box[t].lo[k] - origin[k]) / size));
        return c;
    };
    const auto key = [](const std::array<std::int64_t, 3>& c) {
        return (std::uint64_t(c[0]) << 42) | (std::uint64_t(c[1]) << 21) | std::uint64_t(c[2]);
    };
    std::vector<std::pair<std::uint64_t, std::uint32_t>> order(T.size());
    for (std::uint32_t t = 0; t < T.size(); ++t) order[t] = {key(cellOf(t)), t};
    std::sort(order.begin(), order.end());
    return tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, T.size(), 1024), std::size_t(0),
        [&](const tbb::blocked_range<std::size_t>& range, std::size_t count) {
            for (std::size_t t = range.begin(); t != range.end(); ++t) {
                if (degenerate[t]) continue;
                const auto c = cellOf(t);
                // The three cells along z of each (x, y) neighbour are one run of keys.
                for (int dx = -1; dx <= 1; ++dx)
                    for (int dy = -1; dy <= 1; ++dy) {
                        if (c[0] + dx < 0 || c[1] + dy < 0) continue;
                        const std::uint64_t first = key({c[0] + dx, c[1] + dy, std::max<std::int64_t>(0, c[2] - 1)});
                        const std::uint64_t last = key({c[0] + dx, c[1] + dy, c[2] + 1});
                        auto it = std::lower_bound(order.begin(), order.end(), std::make_pair(first, std::uint32_t(0)));
                        for (; it != order.end() && it->first <= last; ++it) {
                            const std::size_t u = it->second;
                            if (u <= t || degenerate[u] || !box[t].overlaps(box[u])) continue;
                            count += meet(p, q, T[t], T[u]);
                        }
                    }
            }
            return count;
        },
        [](std::size_t a, std::size_t b) { return a + b; });
}

}  // namespace engine
