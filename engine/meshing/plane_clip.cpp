// SPDX-License-Identifier: Apache-2.0
#include "engine/meshing/plane_clip.h"

#include "engine/core/errors.h"

#include <array>
#include <cmath>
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

ClippedMesh clipToHalfSpaces(const Mesh& mesh, const std::vector<HalfSpace>& halfSpaces, double snapMm) {
    if (!(snapMm > 0.0) || !std::isfinite(snapMm))
        throw InvalidInput("plane clipping: the snapping distance must be positive");
    for (const HalfSpace& h : halfSpaces)
        if (!(std::abs(h.normal.length() - 1.0) < 1e-9)) {
            std::ostringstream msg;
            msg << "plane clipping: a normal of length " << h.normal.length() << " (a unit normal is needed)";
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

}  // namespace engine
