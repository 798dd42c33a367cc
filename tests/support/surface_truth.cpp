// SPDX-License-Identifier: Apache-2.0
#include "tests/support/surface_truth.h"

#include <openvdb/openvdb.h>

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

using namespace engine;

namespace testing_support {

WallStats wallStats(const Mesh& m, const Phantom& phantom, double h) {
    std::vector<std::pair<double, double>> d;
    for (const auto& t : m.triangles) {
        const Vec3d a(m.points[t[0]]), b(m.points[t[1]]), c(m.points[t[2]]);
        const double area = 0.5 * (b - a).cross(c - a).length();
        d.emplace_back(std::abs(phantom.outerWallDistance((a + b + c) / 3.0)), area);
    }
    double sum = 0, area = 0;
    for (const auto& [dist, a] : d) {
        sum += dist * a;
        area += a;
    }
    WallStats s;
    if (area <= 0.0) return s;
    s.mean = sum / area / h;
    std::sort(d.begin(), d.end());
    double acc = 0;
    for (const auto& [dist, a] : d) {
        acc += a;
        if (acc >= 0.99 * area) {
            s.p99 = dist / h;
            break;
        }
    }
    return s;
}

double wallCoverage(const Mesh& m, const Phantom& phantom, const openvdb::math::Transform& xform, double h,
                    double deltaMm) {
    // R's vertices and triangle centroids, bucketed by voxel for look-ups.
    std::vector<Vec3d> samples;
    for (const auto& p : m.points) samples.emplace_back(p);
    for (const auto& t : m.triangles)
        samples.push_back((Vec3d(m.points[t[0]]) + Vec3d(m.points[t[1]]) + Vec3d(m.points[t[2]])) / 3.0);
    auto grid = openvdb::Int32Grid::create(-1);
    std::vector<std::vector<Vec3d>> buckets;
    auto acc = grid->getAccessor();
    for (const Vec3d& s : samples) {
        const Coord c = Coord::round(xform.worldToIndex(s));
        int idx = acc.getValue(c);
        if (idx < 0) {
            idx = int(buckets.size());
            buckets.emplace_back();
            acc.setValue(c, idx);
        }
        buckets[std::size_t(idx)].push_back(s);
    }
    const auto nearest = [&](const Vec3d& x) {
        const Coord c = Coord::round(xform.worldToIndex(x));
        double best = 1e9;
        for (int dx = -2; dx <= 2; ++dx)
            for (int dy = -2; dy <= 2; ++dy)
                for (int dz = -2; dz <= 2; ++dz) {
                    const int idx = acc.getValue(c.offsetBy(dx, dy, dz));
                    if (idx < 0) continue;
                    for (const Vec3d& s : buckets[std::size_t(idx)]) best = std::min(best, (s - x).length());
                }
        return best;
    };
    const PhantomParams& P = phantom.params();
    const auto& b = P.longBones[0];
    const Vec3d axis = phantom.axisTangentAt(P.pickStartMm);
    const double s0 = phantom.stationOf(P.pickStartMm), s1 = phantom.stationOf(P.pickEndMm);
    Vec3d w = axis.cross(Vec3d(0, 0, 1));
    w.normalize();
    const Vec3d v = axis.cross(w);
    std::size_t n = 0, covered = 0;
    const double margin = 3.0 + deltaMm;
    for (double st = std::min(s0, s1) + margin; st <= std::max(s0, s1) - margin; st += 0.5 * h)
        for (double a = 0; a < 2 * M_PI; a += 0.5 * h / b.outerRadiusMm) {
            // The wall along this ray, by bisection on the analytic distance.
            const Vec3d centre = b.centreMm + axis * st;
            const Vec3d dir = w * std::cos(a) + v * std::sin(a);
            double lo = 0.2 * b.outerRadiusMm, hi = 2.0 * b.outerRadiusMm;
            for (int i = 0; i < 40; ++i) {
                const double mid = 0.5 * (lo + hi);
                (phantom.outerWallDistance(centre + dir * mid) < 0 ? lo : hi) = mid;
            }
            const Vec3d x = centre + dir * lo;
            if (std::abs(phantom.otherBonesDistance(x)) < 2.0 * h) continue;
            ++n;
            covered += nearest(x) <= h;
        }
    return n ? double(covered) / double(n) : 0.0;
}

StrayVertices strayVertices(const Mesh& m, const Phantom& phantom, double h) {
    StrayVertices s;
    // On the inner surface: within a voxel of the canal wall and nearer it than the outer wall
    // (on a cortex thinner than two voxels the outer wall's vertices lie within a voxel of both).
    for (const auto& p : m.points) {
        const Vec3d x(p);
        const double canal = phantom.canalDistance(x);
        if (canal < h && canal < std::abs(phantom.outerWallDistance(x))) ++s.onCanal;
        s.deepestInCanalMm = std::max(s.deepestInCanalMm, -canal);
        if (std::abs(phantom.otherBonesDistance(x)) < 2.0 * h) ++s.onOtherBone;
    }
    return s;
}

}  // namespace testing_support
