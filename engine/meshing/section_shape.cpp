// SPDX-License-Identifier: Apache-2.0
#include "engine/meshing/section_shape.h"

#include "engine/meshing/mesh_quality.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>

namespace engine {

namespace {

using Vec2d = openvdb::Vec2d;

/// An in-plane basis (e1, e2) for the unit normal n.
void planeBasis(const Vec3d& n, Vec3d& e1, Vec3d& e2) {
    e1 = std::abs(n[0]) < 0.9 ? Vec3d(1, 0, 0) : Vec3d(0, 1, 0);
    e1 = (e1 - n * e1.dot(n)).unit();
    e2 = n.cross(e1);
}

bool insidePolygon(const Vec2d& p, const std::vector<Vec2d>& poly) {
    bool in = false;
    for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
        if ((poly[i][1] > p[1]) != (poly[j][1] > p[1]) &&
            p[0] < (poly[j][0] - poly[i][0]) * (p[1] - poly[i][1]) / (poly[j][1] - poly[i][1]) + poly[i][0])
            in = !in;
    }
    return in;
}

/// The section of the triangles `tris` of `mesh` (indices) by the plane x·n = offset.
std::vector<SectionLoop> sectionOf(const Mesh& mesh, const std::vector<std::uint32_t>* tris, const Vec3d& n,
                                   double offset) {
    const auto key = [](std::uint32_t a, std::uint32_t b) {
        return a < b ? (std::uint64_t(a) << 32) | b : (std::uint64_t(b) << 32) | a;
    };
    std::unordered_map<std::uint64_t, Vec3d> point;
    std::unordered_map<std::uint64_t, std::vector<std::uint64_t>> next;
    const auto visit = [&](std::uint32_t t) {
        const auto& tri = mesh.triangles[t];
        double d[3];
        for (int k = 0; k < 3; ++k) d[k] = Vec3d(mesh.points[tri[k]]).dot(n) - offset;
        std::uint64_t crossing[2];
        int count = 0;
        for (int k = 0; k < 3; ++k) {
            const std::uint32_t a = tri[k], b = tri[(k + 1) % 3];
            const double da = d[k], db = d[(k + 1) % 3];
            if ((da >= 0.0) == (db >= 0.0)) continue;
            const std::uint64_t e = key(a, b);
            if (!point.count(e)) {
                const Vec3d pa(mesh.points[a]), pb(mesh.points[b]);
                point[e] = pa + (pb - pa) * (da / (da - db));
            }
            if (count < 2) crossing[count] = e;
            ++count;
        }
        if (count != 2) return;
        next[crossing[0]].push_back(crossing[1]);
        next[crossing[1]].push_back(crossing[0]);
    };
    if (tris) {
        for (std::uint32_t t : *tris) visit(t);
    } else {
        for (std::uint32_t t = 0; t < mesh.triangles.size(); ++t) visit(t);
    }
    Vec3d e1, e2;
    planeBasis(n, e1, e2);
    std::vector<SectionLoop> loops;
    std::vector<std::vector<Vec2d>> polygons;
    std::unordered_map<std::uint64_t, bool> used;
    // Open chains first (from their ends), then the cycles.
    std::vector<std::uint64_t> starts;
    for (const auto& [e, nb] : next)
        if (nb.size() == 1) starts.push_back(e);
    std::sort(starts.begin(), starts.end());
    std::vector<std::uint64_t> rest;
    for (const auto& [e, nb] : next) rest.push_back(e);
    std::sort(rest.begin(), rest.end());
    starts.insert(starts.end(), rest.begin(), rest.end());
    for (std::uint64_t s : starts) {
        if (used[s]) continue;
        std::vector<std::uint64_t> chain{s};
        used[s] = true;
        std::uint64_t prev = s, cur = s;
        bool closed = false;
        while (true) {
            std::uint64_t step = 0;
            bool found = false;
            for (std::uint64_t c : next[cur])
                if (!used[c]) {
                    step = c;
                    found = true;
                    break;
                }
            if (!found) {
                for (std::uint64_t c : next[cur])
                    if (c == s && c != prev && chain.size() > 2) closed = true;
                break;
            }
            prev = cur;
            cur = step;
            used[cur] = true;
            chain.push_back(cur);
        }
        SectionLoop loop;
        loop.closed = closed;
        loop.points = chain.size();
        std::vector<Vec2d> poly;
        for (std::uint64_t e : chain) {
            const Vec3d& p = point[e];
            loop.centroid += p;
            poly.emplace_back(p.dot(e1), p.dot(e2));
        }
        loop.centroid /= double(chain.size());
        if (closed) {
            double a = 0.0;
            for (std::size_t i = 0; i < poly.size(); ++i) {
                const Vec2d& p = poly[i];
                const Vec2d& q = poly[(i + 1) % poly.size()];
                a += p[0] * q[1] - q[0] * p[1];
            }
            loop.areaMm2 = 0.5 * std::abs(a);
        }
        loop.minWidthMm = std::numeric_limits<double>::max();
        for (int k = 0; k < 36; ++k) {
            const double ang = M_PI * k / 36.0;
            const Vec2d dir(std::cos(ang), std::sin(ang));
            double lo = std::numeric_limits<double>::max(), hi = -lo;
            for (const Vec2d& p : poly) {
                lo = std::min(lo, p.dot(dir));
                hi = std::max(hi, p.dot(dir));
            }
            loop.minWidthMm = std::min(loop.minWidthMm, hi - lo);
            loop.maxWidthMm = std::max(loop.maxWidthMm, hi - lo);
        }
        loops.push_back(loop);
        polygons.push_back(std::move(poly));
    }
    for (std::size_t i = 0; i < loops.size(); ++i) {
        if (!loops[i].closed) continue;
        for (std::size_t j = 0; j < loops.size(); ++j)
            if (j != i && loops[j].closed && loops[j].areaMm2 > loops[i].areaMm2 &&
                insidePolygon(polygons[i].front(), polygons[j])) {
                loops[i].outer = false;
                break;
            }
    }
    return loops;
}

}  // namespace

std::vector<SectionLoop> sectionLoops(const Mesh& mesh, const Vec3d& normal, double offset) {
    return sectionOf(mesh, nullptr, normal.unit(), offset);
}

bool SectionShape::multipleBones() const {
    return multiLobeSections >= 2 && double(multiLobeSections) >= 0.1 * double(sections);
}

bool SectionShape::notATube() const {
    return sections > 0 && double(flatSections + openSections) >= 0.5 * double(sections);
}

SectionShape examineSections(const Mesh& r, const Vec3d& axisIn, double fromMm, double toMm) {
    SectionShape out;
    if (!(toMm - fromMm >= 1.0) || !(axisIn.length() > 0.0)) return out;
    const Vec3d axis = axisIn.unit();
    const int n = int(std::floor(toMm - fromMm));
    const double first = fromMm + 0.5 * ((toMm - fromMm) - (n - 1));
    // Triangles by the stations they straddle.
    std::vector<std::vector<std::uint32_t>> bucket(static_cast<std::size_t>(n));
    for (std::uint32_t t = 0; t < r.triangles.size(); ++t) {
        double lo = std::numeric_limits<double>::max(), hi = -lo;
        for (int k = 0; k < 3; ++k) {
            const double s = Vec3d(r.points[r.triangles[t][k]]).dot(axis);
            lo = std::min(lo, s);
            hi = std::max(hi, s);
        }
        const int a = std::max(0, int(std::ceil(lo - first))), b = std::min(n - 1, int(std::floor(hi - first)));
        for (int i = a; i <= b; ++i) bucket[std::size_t(i)].push_back(t);
    }
    bool haveExample = false;
    for (int i = 0; i < n; ++i) {
        const double station = first + i;
        const std::vector<SectionLoop> loops = sectionOf(r, &bucket[std::size_t(i)], axis, station);
        double largest = 0.0;
        for (const auto& l : loops)
            if (l.closed && l.outer) largest = std::max(largest, l.areaMm2);
        std::vector<const SectionLoop*> lobes;
        for (const auto& l : loops)
            if (l.closed && l.outer && l.areaMm2 >= 3.0 && l.areaMm2 >= 0.1 * largest) lobes.push_back(&l);
        std::sort(lobes.begin(), lobes.end(), [](const SectionLoop* a, const SectionLoop* b) { return a->areaMm2 > b->areaMm2; });
        ++out.sections;
        const bool open = lobes.empty();
        const bool flat = !open && lobes.front()->minWidthMm < 0.25 * lobes.front()->maxWidthMm;
        out.openSections += open;
        out.flatSections += flat;
        if (lobes.size() >= 2) ++out.multiLobeSections;
        const bool better = lobes.size() > out.maxLobes || (!haveExample && (flat || open));
        out.maxLobes = std::max(out.maxLobes, lobes.size());
        if (better) {
            haveExample = true;
            out.exampleStationMm = station - fromMm;
            out.exampleAreasMm2.clear();
            Vec3d c(0.0);
            for (const SectionLoop* l : lobes) {
                out.exampleAreasMm2.push_back(l->areaMm2);
                c += l->centroid;
            }
            out.exampleLps = lobes.empty() ? (loops.empty() ? axis * station : loops.front().centroid)
                                           : c / double(lobes.size());
            out.exampleMinWidthMm = lobes.empty() ? 0.0 : lobes.front()->minWidthMm;
            out.exampleMaxWidthMm = lobes.empty() ? 0.0 : lobes.front()->maxWidthMm;
        }
    }
    return out;
}

SectionShape examineBetweenPlanes(const Mesh& r, const Vec3d& ps, const Vec3d& ns, const Vec3d& pe, const Vec3d& ne,
                                  double voxelMm) {
    Vec3d axis = ns.unit() + ne.unit();
    if (!(axis.length() > 0.0)) return {};
    axis.normalize();
    double startMax = -std::numeric_limits<double>::max(), endMin = std::numeric_limits<double>::max();
    for (std::uint32_t v : boundaryVertices(r)) {
        const Vec3d x(r.points[v]);
        const double s = x.dot(axis);
        if (std::abs((x - ps).dot(ns.unit())) <= 1.5 * voxelMm) startMax = std::max(startMax, s);
        if (std::abs((x - pe).dot(ne.unit())) <= 1.5 * voxelMm) endMin = std::min(endMin, s);
    }
    double lo = std::numeric_limits<double>::max(), hi = -lo;
    for (const auto& p : r.points) {
        lo = std::min(lo, Vec3d(p).dot(axis));
        hi = std::max(hi, Vec3d(p).dot(axis));
    }
    const double from = startMax > -std::numeric_limits<double>::max() ? startMax + 1.0 : lo + 2.0;
    const double to = endMin < std::numeric_limits<double>::max() ? endMin - 1.0 : hi - 2.0;
    return examineSections(r, axis, from, to);
}

}  // namespace engine
