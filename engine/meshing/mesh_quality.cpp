// SPDX-License-Identifier: Apache-2.0
#include "engine/meshing/mesh_quality.h"

#include "engine/core/detail/union_find.h"

#include <algorithm>
#include <array>
#include <numeric>
#include <vector>

namespace engine {

namespace {
struct HalfEdge {
    std::uint32_t lo, hi;  ///< sorted endpoints
    std::uint32_t tri;
    bool forward;  ///< lo → hi in the triangle's winding
};

using detail::UnionFind;
}  // namespace

Mesh weldedByPosition(const Mesh& in, std::size_t* coincident) {
    // Referenced points ordered by position (−0 as +0, as a float comparison sees them).
    std::vector<char> used(in.points.size(), 0);
    for (const auto& t : in.triangles)
        for (int k = 0; k < 3; ++k) used[t[k]] = 1;
    std::vector<std::uint32_t> order;
    order.reserve(in.points.size());
    for (std::uint32_t i = 0; i < in.points.size(); ++i)
        if (used[i]) order.push_back(i);
    const auto key = [&](std::uint32_t i) {
        const openvdb::Vec3f& p = in.points[i];
        return std::array<float, 3>{p[0] + 0.0f, p[1] + 0.0f, p[2] + 0.0f};
    };
    std::sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) {
        const auto ka = key(a), kb = key(b);
        return ka != kb ? ka < kb : a < b;
    });
    // Each position's smallest index stands for all of its vertices.
    std::vector<std::uint32_t> rep(in.points.size(), 0);
    std::size_t joined = 0;
    for (std::size_t i = 0; i < order.size();) {
        std::size_t j = i + 1;
        while (j < order.size() && key(order[j]) == key(order[i])) ++j;
        for (std::size_t k = i; k < j; ++k) rep[order[k]] = order[i];
        joined += j - i - 1;
        i = j;
    }
    Mesh out;
    std::vector<std::uint32_t> index(in.points.size(), 0xffffffffu);
    for (std::uint32_t i = 0; i < in.points.size(); ++i)
        if (used[i] && rep[i] == i) {
            index[i] = std::uint32_t(out.points.size());
            out.points.push_back(in.points[i]);
        }
    out.triangles.resize(in.triangles.size());
    for (std::size_t t = 0; t < in.triangles.size(); ++t)
        for (int k = 0; k < 3; ++k) out.triangles[t][k] = index[rep[in.triangles[t][k]]];
    if (coincident) *coincident = joined;
    return out;
}

std::vector<char> largestVertexConnectedPiece(const Mesh& m) {
    UnionFind pieces(m.points.size());
    for (const auto& t : m.triangles) {
        pieces.unite(t[0], t[1]);
        pieces.unite(t[1], t[2]);
    }
    std::vector<std::size_t> size(m.points.size(), 0);
    for (const auto& t : m.triangles) ++size[pieces.find(t[0])];
    std::uint32_t best = 0;
    for (std::uint32_t v = 0; v < size.size(); ++v)
        if (size[v] > size[best]) best = v;
    std::vector<char> keep(m.triangles.size(), 0);
    for (std::size_t t = 0; t < m.triangles.size(); ++t) keep[t] = pieces.find(m.triangles[t][0]) == best;
    return keep;
}

std::vector<std::uint32_t> boundaryVertices(const Mesh& m) {
    std::vector<std::pair<std::uint32_t, std::uint32_t>> edges;
    edges.reserve(3 * m.triangles.size());
    for (const auto& t : m.triangles)
        for (int k = 0; k < 3; ++k) edges.emplace_back(std::min(t[k], t[(k + 1) % 3]), std::max(t[k], t[(k + 1) % 3]));
    std::sort(edges.begin(), edges.end());
    std::vector<std::uint32_t> out;
    for (std::size_t i = 0; i < edges.size();) {
        std::size_t j = i + 1;
        while (j < edges.size() && edges[j] == edges[i]) ++j;
        if (j - i == 1) {
            out.push_back(edges[i].first);
            out.push_back(edges[i].second);
        }
        i = j;
    }
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
}

MeshQuality analyzeMesh(const Mesh& written) {
    MeshQuality q;
    const Mesh mesh = weldedByPosition(written, &q.coincidentVertices);
    const auto& T = mesh.triangles;
    const auto& P = mesh.points;
    q.triangles = T.size();
    std::vector<HalfEdge> he;
    he.reserve(3 * T.size());
    std::vector<char> used(P.size(), 0);
    for (std::uint32_t t = 0; t < T.size(); ++t) {
        const auto& tri = T[t];
        for (int k = 0; k < 3; ++k) {
            const std::uint32_t a = tri[k], b = tri[(k + 1) % 3];
            used[a] = 1;
            he.push_back({std::min(a, b), std::max(a, b), t, a < b});
        }
        const openvdb::Vec3d p0(P[tri[0]]), p1(P[tri[1]]), p2(P[tri[2]]);
        const openvdb::Vec3d e1 = p1 - p0, e2 = p2 - p0;
        const openvdb::Vec3d n = e1.cross(e2);
        const double a2 = n.length();
        if (tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] || a2 <= 0.0)
            ++q.degenerateTriangles;
        q.area += 0.5 * a2;
        q.signedVolume += p0.dot(p1.cross(p2)) / 6.0;
    }
    q.vertices = std::size_t(std::count(used.begin(), used.end(), 1));
    std::sort(he.begin(), he.end(), [](const HalfEdge& a, const HalfEdge& b) {
        return a.lo != b.lo ? a.lo < b.lo : (a.hi != b.hi ? a.hi < b.hi : a.tri < b.tri);
    });
    UnionFind faces(T.size());
    std::vector<std::pair<std::uint32_t, std::uint32_t>> boundary;  // directed boundary edges
    // Per vertex: triangles around it, joined through manifold edges at that vertex.
    std::vector<std::vector<std::pair<std::uint32_t, std::uint32_t>>> fanLinks(P.size());
    for (std::size_t i = 0; i < he.size();) {
        std::size_t j = i;
        while (j < he.size() && he[j].lo == he[i].lo && he[j].hi == he[i].hi) ++j;
        const std::size_t n = j - i;
        ++q.edges;
        if (n == 1) {
            ++q.boundaryEdges;
            const HalfEdge& h = he[i];
            boundary.push_back(h.forward ? std::make_pair(h.lo, h.hi) : std::make_pair(h.hi, h.lo));
        } else if (n == 2) {
            if (he[i].forward == he[i + 1].forward) ++q.misorientedEdges;
            faces.unite(he[i].tri, he[i + 1].tri);
            fanLinks[he[i].lo].push_back({he[i].tri, he[i + 1].tri});
            fanLinks[he[i].hi].push_back({he[i].tri, he[i + 1].tri});
        } else {
            ++q.nonManifoldEdges;
            for (std::size_t k = i + 1; k < j; ++k) faces.unite(he[i].tri, he[k].tri);
        }
        i = j;
    }
    q.eulerCharacteristic = (long long)q.vertices - (long long)q.edges + (long long)q.triangles;
    {
        std::vector<char> root(T.size(), 0);
        for (std::uint32_t t = 0; t < T.size(); ++t) root[faces.find(t)] = 1;
        q.components = std::size_t(std::count(root.begin(), root.end(), 1));
    }
    // Vertex fans: the triangles at v must form one edge-connected fan.
    {
        std::vector<std::vector<std::uint32_t>> trisAt(P.size());
        for (std::uint32_t t = 0; t < T.size(); ++t)
            for (int k = 0; k < 3; ++k) trisAt[T[t][k]].push_back(t);
        for (std::size_t v = 0; v < P.size(); ++v) {
            const auto& tris = trisAt[v];
            if (tris.size() <= 1) continue;
            std::vector<std::uint32_t> local(tris.size());
            std::iota(local.begin(), local.end(), 0u);
            const auto find = [&](std::uint32_t x) {
                while (local[x] != x) x = local[x] = local[local[x]];
                return x;
            };
            const auto indexOf = [&](std::uint32_t t) {
                return std::uint32_t(std::lower_bound(tris.begin(), tris.end(), t) - tris.begin());
            };
            for (const auto& [a, b] : fanLinks[v]) local[find(indexOf(a))] = find(indexOf(b));
            std::size_t groups = 0;
            for (std::uint32_t k = 0; k < local.size(); ++k) groups += find(k) == k;
            if (groups > 1) ++q.nonManifoldVertices;
        }
    }
    // Boundary loops: follow directed boundary edges.
    if (!boundary.empty()) {
        std::sort(boundary.begin(), boundary.end());
        std::vector<char> done(boundary.size(), 0);
        for (std::size_t s = 0; s < boundary.size(); ++s) {
            if (done[s]) continue;
            ++q.boundaryLoops;
            std::size_t cur = s;
            while (!done[cur]) {
                done[cur] = 1;
                const std::uint32_t next = boundary[cur].second;
                auto it = std::lower_bound(boundary.begin(), boundary.end(), std::make_pair(next, 0u));
                while (it != boundary.end() && it->first == next && done[std::size_t(it - boundary.begin())]) ++it;
                if (it == boundary.end() || it->first != next) break;
                cur = std::size_t(it - boundary.begin());
            }
        }
    }
    return q;
}

}  // namespace engine
