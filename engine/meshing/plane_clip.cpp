// SPDX-License-Identifier: Apache-2.0
#include "engine/meshing/plane_clip.h"

#include "engine/core/errors.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <sstream>
#include <unordered_map>

namespace engine {

namespace {
using openvdb::Vec3d;
using openvdb::Vec3f;
using openvdb::Vec3I;

/// One half-space applied to `io` in place (points may move onto the plane and be appended).
void clipOnce(ClippedMesh& io, const HalfSpace& h, double snap) {
    Mesh& m = io.mesh;
    std::vector<double> d(m.points.size());
    std::vector<signed char> side(m.points.size());
    for (std::size_t v = 0; v < m.points.size(); ++v) {
        const Vec3d p(m.points[v]);
        double dist = h.signedDistance(p);
        if (std::abs(dist) < snap) {
            m.points[v] = Vec3f(p - h.normal * dist);
            dist = 0.0;
        }
        d[v] = dist;
        side[v] = dist > 0.0 ? 1 : (dist < 0.0 ? -1 : 0);
    }
    // A cut edge's vertex, computed from its lower-index end so that both triangles of the edge
    // get the same one.
    std::unordered_map<std::uint64_t, std::uint32_t> cut;
    const auto crossing = [&](std::uint32_t a, std::uint32_t b) {
        if (a > b) std::swap(a, b);
        const std::uint64_t key = (std::uint64_t(a) << 32) | b;
        const auto found = cut.find(key);
        if (found != cut.end()) return found->second;
        const double t = d[a] / (d[a] - d[b]);
        const Vec3d pa(m.points[a]), pb(m.points[b]);
        Vec3d x = pa + (pb - pa) * t;
        x -= h.normal * h.signedDistance(x);
        const auto index = std::uint32_t(m.points.size());
        m.points.push_back(Vec3f(x));
        cut.emplace(key, index);
        return index;
    };
    BulkVector<Vec3I> triangles;
    std::vector<std::uint32_t> source;
    triangles.reserve(m.triangles.size());
    source.reserve(m.triangles.size());
    for (std::size_t t = 0; t < m.triangles.size(); ++t) {
        const Vec3I& tri = m.triangles[t];
        const int lo = std::min({side[tri[0]], side[tri[1]], side[tri[2]]});
        const int hi = std::max({side[tri[0]], side[tri[1]], side[tri[2]]});
        if (hi <= 0) continue;  // outside, or lying in the plane
        const std::uint32_t from = io.sourceTriangle[t];
        if (lo >= 0) {
            triangles.push_back(tri);
            source.push_back(from);
            continue;
        }
        std::array<std::uint32_t, 4> poly{};
        int n = 0;
        for (int k = 0; k < 3; ++k) {
            const std::uint32_t a = tri[k], b = tri[(k + 1) % 3];
            if (side[a] >= 0) poly[n++] = a;
            if (side[a] * side[b] < 0) poly[n++] = crossing(a, b);
        }
        if (n == 3) {
            triangles.emplace_back(poly[0], poly[1], poly[2]);
            source.push_back(from);
        } else {  // a convex quad: split along its shorter diagonal
            const double d02 = (Vec3d(m.points[poly[0]]) - Vec3d(m.points[poly[2]])).lengthSqr();
            const double d13 = (Vec3d(m.points[poly[1]]) - Vec3d(m.points[poly[3]])).lengthSqr();
            const int s = d13 < d02 ? 1 : 0;
            triangles.emplace_back(poly[s], poly[s + 1], poly[(s + 2) % 4]);
            triangles.emplace_back(poly[s], poly[(s + 2) % 4], poly[(s + 3) % 4]);
            source.push_back(from);
            source.push_back(from);
        }
    }
    m.triangles = std::move(triangles);
    io.sourceTriangle = std::move(source);
}
}  // namespace

ClippedMesh clipToHalfSpaces(const Mesh& mesh, const std::vector<HalfSpace>& halfSpaces,
                             double snapMm) {
    if (!(snapMm > 0.0) || !std::isfinite(snapMm))
        throw InvalidInput("plane clipping: the snapping distance must be positive");
    for (const HalfSpace& h : halfSpaces)
        if (!(std::abs(h.normal.length() - 1.0) < 1e-9)) {
            std::ostringstream msg;
            msg << "plane clipping: a normal of length " << h.normal.length()
                << " (a unit normal is needed)";
            throw InvalidInput(msg.str());
        }
    ClippedMesh r;
    r.mesh = mesh;
    r.sourceTriangle.resize(mesh.triangles.size());
    for (std::uint32_t t = 0; t < r.sourceTriangle.size(); ++t) r.sourceTriangle[t] = t;
    for (const HalfSpace& h : halfSpaces) clipOnce(r, h, snapMm);
    // Only the points the triangles use, in their first use's order.
    std::vector<std::uint32_t> index(r.mesh.points.size(), 0xffffffffu);
    BulkVector<Vec3f> points;
    for (auto& tri : r.mesh.triangles)
        for (int k = 0; k < 3; ++k) {
            std::uint32_t& i = index[tri[k]];
            if (i == 0xffffffffu) {
                i = std::uint32_t(points.size());
                points.push_back(r.mesh.points[tri[k]]);
            }
            tri[k] = i;
        }
    r.mesh.points = std::move(points);
    return r;
}

std::size_t closeSmallPlanarHoles(ClippedMesh& io, const std::vector<HalfSpace>& planes,
                                  double maxDiameterMm, double onPlaneMm) {
    Mesh& m = io.mesh;
    // A loop in a plane is made of edges with both ends in it: only those are counted. Per such
    // edge, its triangles; an edge of one triangle is a boundary edge, directed a → b as that
    // triangle has it.
    std::vector<signed char> onPlane(m.points.size(), -1);
    for (std::size_t v = 0; v < m.points.size(); ++v)
        for (int p = 0; p < int(planes.size()); ++p)
            if (std::abs(planes[p].signedDistance(Vec3d(m.points[v]))) <= onPlaneMm)
                onPlane[v] = static_cast<signed char>(p);
    struct Half {
        std::uint32_t lo, hi, from, to, triangle;
    };
    std::vector<Half> halves;
    for (std::uint32_t t = 0; t < m.triangles.size(); ++t)
        for (int k = 0; k < 3; ++k) {
            const std::uint32_t a = m.triangles[t][k], b = m.triangles[t][(k + 1) % 3];
            if (onPlane[a] >= 0 && onPlane[a] == onPlane[b])
                halves.push_back({std::min(a, b), std::max(a, b), a, b, t});
        }
    std::sort(halves.begin(), halves.end(), [](const Half& x, const Half& y) {
        return x.lo != y.lo ? x.lo < y.lo : x.hi < y.hi;
    });
    std::map<std::uint32_t, std::pair<std::uint32_t, std::uint32_t>> next;  // a → (b, triangle)
    for (std::size_t i = 0; i < halves.size();) {
        std::size_t j = i + 1;
        while (j < halves.size() && halves[j].lo == halves[i].lo && halves[j].hi == halves[i].hi)
            ++j;
        if (j - i == 1) {
            if (next.count(halves[i].from))
                return 0;  // a vertex on two boundary loops: not ours to mend
            next[halves[i].from] = {halves[i].to, halves[i].triangle};
        }
        i = j;
    }
    struct Loop {
        std::vector<std::uint32_t> vertices;
        std::uint32_t triangle;  ///< across the first edge
        int plane = -1;
        double diameter = 0.0;
    };
    std::vector<Loop> loops;
    std::map<std::uint32_t, char> seen;
    for (const auto& [start, _] : next) {
        if (seen[start]) continue;
        Loop loop;
        loop.triangle = next[start].second;
        std::uint32_t v = start;
        bool closed = true;
        while (!seen[v]) {
            seen[v] = 1;
            loop.vertices.push_back(v);
            const auto it = next.find(v);
            if (it == next.end()) {
                closed = false;
                break;
            }
            v = it->second.first;
        }
        if (!closed || v != start) continue;
        for (int p = 0; p < int(planes.size()); ++p) {
            bool on = true;
            for (std::uint32_t x : loop.vertices)
                on = on && std::abs(planes[p].signedDistance(Vec3d(m.points[x]))) <= onPlaneMm;
            if (on) loop.plane = p;
        }
        for (std::uint32_t x : loop.vertices)
            for (std::uint32_t y : loop.vertices)
                loop.diameter =
                    std::max(loop.diameter, (Vec3d(m.points[x]) - Vec3d(m.points[y])).length());
        if (loop.plane >= 0) loops.push_back(std::move(loop));
    }
    std::size_t closed = 0;
    for (int p = 0; p < int(planes.size()); ++p) {
        const Loop* largest = nullptr;
        for (const Loop& l : loops)
            if (l.plane == p && (!largest || l.vertices.size() > largest->vertices.size()))
                largest = &l;
        for (const Loop& l : loops) {
            if (l.plane != p || &l == largest || l.diameter > maxDiameterMm ||
                l.vertices.size() < 3)
                continue;
            // The hole's polygon runs against the loop (the new triangles use each loop edge
            // b → a), in 2D coordinates of the plane.
            std::vector<std::uint32_t> poly(l.vertices.rbegin(), l.vertices.rend());
            const Vec3d n = planes[p].normal;
            Vec3d e1 = std::abs(n[0]) < 0.9 ? Vec3d(1, 0, 0).cross(n) : Vec3d(0, 1, 0).cross(n);
            e1.normalize();
            const Vec3d e2 = n.cross(e1);
            const auto uv = [&](std::uint32_t x) {
                const Vec3d q(m.points[x]);
                return std::array<double, 2>{q.dot(e1), q.dot(e2)};
            };
            const auto cross2 = [&](std::uint32_t a, std::uint32_t b, std::uint32_t c) {
                const auto pa = uv(a), pb = uv(b), pc = uv(c);
                return (pb[0] - pa[0]) * (pc[1] - pa[1]) - (pb[1] - pa[1]) * (pc[0] - pa[0]);
            };
            double area2 = 0.0;
            for (std::size_t i = 0; i < poly.size(); ++i) {
                const auto a = uv(poly[i]), b = uv(poly[(i + 1) % poly.size()]);
                area2 += a[0] * b[1] - a[1] * b[0];
            }
            const double sign = area2 >= 0.0 ? 1.0 : -1.0;
            std::vector<openvdb::Vec3I> added;
            bool ok = true;
            while (poly.size() > 3 && ok) {
                ok = false;
                for (std::size_t i = 0; i < poly.size(); ++i) {
                    const std::uint32_t a = poly[(i + poly.size() - 1) % poly.size()], b = poly[i],
                                        c = poly[(i + 1) % poly.size()];
                    if (sign * cross2(a, b, c) <= 0.0) continue;  // reflex or flat
                    bool empty = true;
                    for (std::uint32_t x : poly) {
                        if (x == a || x == b || x == c) continue;
                        if (sign * cross2(a, b, x) >= 0.0 && sign * cross2(b, c, x) >= 0.0 &&
                            sign * cross2(c, a, x) >= 0.0) {
                            empty = false;
                            break;
                        }
                    }
                    if (!empty) continue;
                    added.emplace_back(a, b, c);
                    poly.erase(poly.begin() + std::ptrdiff_t(i));
                    ok = true;
                    break;
                }
            }
            if (!ok || sign * cross2(poly[0], poly[1], poly[2]) <= 0.0)
                continue;  // not a simple polygon
            added.emplace_back(poly[0], poly[1], poly[2]);
            for (const auto& t : added) {
                m.triangles.push_back(t);
                io.sourceTriangle.push_back(io.sourceTriangle[l.triangle]);
            }
            ++closed;
        }
    }
    return closed;
}

}  // namespace engine
