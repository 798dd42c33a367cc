// SPDX-License-Identifier: Apache-2.0
// Diagnostics: did the front enter a chamber of the bone (the canal) and line its inner wall?
#include "engine/core/dense_mask.h"
#include "engine/core/errors.h"
#include "engine/core/volume_info.h"
#include "engine/evolution/detail/front_rules.h"
#include "engine/evolution/detail/rays.h"
#include "engine/evolution/outer_front.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <optional>
#include <queue>

namespace engine {

namespace {

constexpr double kPi = 3.14159265358979323846;

}  // namespace

namespace detail {

std::vector<Vec3d> hemisphere(const Vec3d& axis) {
    // The rings' sines and cosines are the same for every axis: computed once.
    struct Ring {
        double cosT, sinT;
        std::vector<std::pair<double, double>> around;  // cos p, sin p
    };
    static const std::vector<Ring> rings = [] {
        std::vector<Ring> r;
        for (const auto& [theta, count] : {std::make_pair(30.0, 6), std::make_pair(55.0, 9), std::make_pair(80.0, 12)}) {
            const double t = theta * kPi / 180.0;
            Ring ring{std::cos(t), std::sin(t), {}};
            for (int i = 0; i < count; ++i) {
                const double p = 2.0 * kPi * (double(i) + 0.5 * (theta == 55.0)) / double(count);
                ring.around.emplace_back(std::cos(p), std::sin(p));
            }
            r.push_back(ring);
        }
        return r;
    }();
    Vec3d t1 = std::abs(axis[0]) < 0.9 ? Vec3d(1, 0, 0).cross(axis) : Vec3d(0, 1, 0).cross(axis);
    t1.normalize();
    const Vec3d t2 = axis.cross(t1);
    std::vector<Vec3d> dirs{axis};
    for (const Ring& ring : rings)
        for (const auto& [c, s] : ring.around) dirs.push_back(axis * ring.cosT + (t1 * c + t2 * s) * ring.sinT);
    return dirs;
}

const std::vector<Vec3d>& unitNeighbours26() {
    static const std::vector<Vec3d> dirs = [] {
        std::vector<Vec3d> d;
        for (const Coord& c : neighbours26()) {
            Vec3d v = c.asVec3d();
            v.normalize();
            d.push_back(v);
        }
        return d;
    }();
    return dirs;
}

bool rayIsOpen(const DenseMask& solid, const CoordBBox& box, const Vec3d& p, const Vec3d& d, double first, double reach) {
    for (double s = first; s <= reach; s += 1.0) {
        const Coord q = Coord::round(p + d * s);
        if (!box.isInside(q)) return true;
        if (solid.test(q)) return false;
    }
    return true;
}

bool enclosedByRays(const DenseMask& solid, const CoordBBox& box, const Vec3d& p, const std::vector<Vec3d>& dirs,
                    double first, double reach) {
    const double need = kEscapeFraction * double(dirs.size());  // open rays that make p not enclosed
    int open = 0, left = int(dirs.size());
    for (const Vec3d& d : dirs) {
        --left;
        open += rayIsOpen(solid, box, p, d, first, reach);
        if (!(double(open) < need)) return false;
        if (double(open + left) < need) return true;
    }
    return double(open) < need;
}

}  // namespace detail

std::vector<FrontLeak> detectFrontLeaks(const FrontInputs& in, const OuterFrontResult& result) {
    std::vector<FrontLeak> leaks;
    if (!result.front || result.front->empty()) return leaks;
    const double h = result.params.voxelSizeMm;
    const double reach = std::max(4.0 * result.params.boxHalfWidth, 40.0 / h);
    CoordBBox box = in.region->evalActiveVoxelBoundingBox();
    box.expand(int(std::ceil(reach)) + 2);
    box.intersect(volumeIndexBox(*in.chi));
    DenseMask solid(box);  // χ and the caps block rays
    solid.load(*in.chi);
    solid.load(*in.capStart);
    solid.load(*in.capEnd);

    // Candidates: bone front points of M (the front on the picked bone between the planes),
    // with their outward direction; then the rays of each, side by side (the flags keep the
    // front's order, so the result does not depend on threads).
    // Leaf by leaf in parallel, each leaf's candidates in its voxel order, joined in the tree's
    // leaf order. (The level set builds its front from leaves; a front with active tiles, e.g.
    // one read back from a file, is visited through a copy with its tiles as leaves.)
    MaskGrid::ConstPtr front = result.front;
    if (front->tree().activeTileCount() > 0) {
        auto voxels = result.front->deepCopy();
        voxels->tree().voxelizeActiveTiles();
        front = voxels;
    }
    std::vector<const MaskTree::LeafNodeType*> frontLeaves;
    frontLeaves.reserve(front->tree().leafCount());
    for (auto it = front->tree().cbeginLeaf(); it; ++it) frontLeaves.push_back(&*it);
    // The outward direction of a candidate: against the inside set's own normal (the level
    // set's support normal, detail::NormalBall), which points into the final inside.
    DenseMask insideMask(box);
    insideMask.load(*result.inside);
    const detail::NormalBall ball(result.params.normalRadiusVoxels);
    std::vector<std::vector<std::pair<Coord, Vec3d>>> perLeaf(frontLeaves.size());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, frontLeaves.size(), 16), [&](const tbb::blocked_range<std::size_t>& range) {
        auto regionAcc = in.region->getConstAccessor();
        auto chiAcc = in.chi->getConstAccessor();
        for (std::size_t l = range.begin(); l != range.end(); ++l)
            for (auto it = frontLeaves[l]->cbeginValueOn(); it; ++it) {
                const Coord p = it.getCoord();
                if (!regionAcc.isValueOn(p) || !chiAcc.isValueOn(p)) continue;
                Vec3d g(0.0);
                for (const auto& row : ball.rows)
                    for (int dz = -row.hz; dz <= row.hz; ++dz)
                        if (insideMask.test(p + Coord(row.dx, row.dy, dz))) g += Vec3d(row.dx, row.dy, dz);
                if (g == Vec3d(0.0)) continue;
                g.normalize();
                perLeaf[l].emplace_back(p, -g);
            }
    });
    std::vector<std::pair<Coord, Vec3d>> candidates;
    for (const auto& part : perLeaf) candidates.insert(candidates.end(), part.begin(), part.end());
    perLeaf = {};
    std::vector<std::uint8_t> enclosedFlag(candidates.size(), 0);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, candidates.size(), 64), [&](const tbb::blocked_range<std::size_t>& range) {
        for (std::size_t i = range.begin(); i != range.end(); ++i) {
            const auto& [p, out] = candidates[i];
            enclosedFlag[i] = detail::enclosedByRays(solid, box, p.asVec3d(), detail::hemisphere(out), 1.5, reach);
        }
    });
    std::vector<Coord> enclosed;
    for (std::size_t i = 0; i < candidates.size(); ++i)
        if (enclosedFlag[i]) enclosed.push_back(candidates[i].first);
    // Areas in mm², not voxel counts: the same inner surface at any voxel size.
    const std::size_t minPoints = std::max<std::size_t>(1, std::size_t(std::ceil(kMinLeakAreaMm2 / (h * h) - 1e-9)));
    if (enclosed.size() < minPoints) return leaks;

    // Clusters of enclosed points (26-connected).
    std::sort(enclosed.begin(), enclosed.end());
    std::vector<int> cluster(enclosed.size(), -1);
    DenseMask isEnclosed(box);
    for (const Coord& c : enclosed) isEnclosed.set(c);
    const auto indexOf = [&](const Coord& c) {
        return std::size_t(std::lower_bound(enclosed.begin(), enclosed.end(), c) - enclosed.begin());
    };
    int clusters = 0;
    for (std::size_t i = 0; i < enclosed.size(); ++i) {
        if (cluster[i] >= 0) continue;
        std::vector<std::size_t> stack{i};
        cluster[i] = clusters;
        while (!stack.empty()) {
            const std::size_t j = stack.back();
            stack.pop_back();
            for (const Coord& d : neighbours26()) {
                const Coord q = enclosed[j] + d;
                if (!isEnclosed.test(q)) continue;
                const std::size_t qi = indexOf(q);
                if (cluster[qi] < 0) {
                    cluster[qi] = clusters;
                    stack.push_back(qi);
                }
            }
        }
        ++clusters;
    }
    // Each cluster's points, in the order of `enclosed`.
    auto members = std::vector<std::vector<std::size_t>>(std::size_t(clusters));
    for (std::size_t i = 0; i < enclosed.size(); ++i) members[std::size_t(cluster[i])].push_back(i);

    const int margin = int(std::ceil(std::max(4.0 * result.params.boxHalfWidth, 10.0 / h)));
    // Each cluster on its own (in parallel, each with its own accessors and arrays); the leaks
    // in cluster order, so the result does not depend on threads.
    const auto examine = [&](int c) -> std::optional<FrontLeak> {
        auto chiAcc = in.chi->getConstAccessor();
        auto insideAcc = result.inside->getConstAccessor();
        FrontLeak leak;
        Vec3d sum(0.0);
        CoordBBox b;  // the cluster's box, with room for the opening and the space beyond it
        for (const std::size_t i : members[std::size_t(c)]) {
            ++leak.points;
            sum += in.chi->transform().indexToWorld(enclosed[i]);
            b.expand(enclosed[i]);
        }
        if (leak.points < minPoints) return std::nullopt;
        leak.positionLps = sum / double(leak.points);
        leak.areaMm2 = double(leak.points) * h * h;
        b.expand(margin);
        b.intersect(box);
        const Coord dim = b.dim();
        const auto linear = [&](const Coord& q) {
            return (std::size_t(q.x() - b.min().x()) * std::size_t(dim.y()) + std::size_t(q.y() - b.min().y())) *
                       std::size_t(dim.z()) +
                   std::size_t(q.z() - b.min().z());
        };
        const std::size_t n = std::size_t(b.volume());
        std::vector<Coord> coordOf(n);
        std::vector<std::uint8_t> outside(n, 0);
        std::vector<float> dist(n, std::numeric_limits<float>::infinity());
        using Item = std::pair<float, std::size_t>;
        std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
        for (int x = b.min().x(); x <= b.max().x(); ++x)
            for (int y = b.min().y(); y <= b.max().y(); ++y)
                for (int z = b.min().z(); z <= b.max().z(); ++z) {
                    const Coord q(x, y, z);
                    const std::size_t i = linear(q);
                    coordOf[i] = q;
                    if (chiAcc.isValueOn(q)) {
                        dist[i] = 0.0f;
                        queue.push({0.0f, i});
                    } else if (!insideAcc.isValueOn(q)) {
                        outside[i] = 1;
                    }
                }
        // Distance to bone over the box (Dijkstra with voxel step lengths).
        while (!queue.empty()) {
            const auto [d, i] = queue.top();
            queue.pop();
            if (d > dist[i]) continue;
            for (const Coord& o : neighbours26()) {
                const Coord q = coordOf[i] + o;
                if (!b.isInside(q)) continue;
                const std::size_t j = linear(q);
                const float nd = d + float(o.asVec3d().length());
                if (nd < dist[j]) {
                    dist[j] = nd;
                    queue.push({nd, j});
                }
            }
        }
        std::vector<std::size_t> seeds;
        for (const std::size_t i : members[std::size_t(c)]) {
            for (const Coord& d : neighbours26()) {
                const Coord q = enclosed[i] + d;
                if (b.isInside(q) && outside[linear(q)]) seeds.push_back(linear(q));
            }
        }
        // The cavity: outside voxels reached from the cluster through enclosed outside voxels
        // (most directions blocked by bone or caps); its core is the one farthest from bone.
        const auto enclosedVoxel = [&](std::size_t i) {
            return detail::enclosedByRays(solid, box, coordOf[i].asVec3d(), detail::unitNeighbours26(), 1.0, reach);
        };
        std::vector<std::uint8_t> state(n, 0);  // 1: in the cavity, 2: rejected
        std::vector<std::size_t> stack;
        for (std::size_t sIdx : seeds)
            if (!state[sIdx]) {
                state[sIdx] = enclosedVoxel(sIdx) ? 1 : 2;
                if (state[sIdx] == 1) stack.push_back(sIdx);
            }
        std::size_t core = n;
        while (!stack.empty()) {
            const std::size_t i = stack.back();
            stack.pop_back();
            if (core == n || dist[i] > dist[core] || (dist[i] == dist[core] && i < core)) core = i;
            for (const Coord& o : neighbours6()) {
                const Coord q = coordOf[i] + o;
                if (!b.isInside(q)) continue;
                const std::size_t j = linear(q);
                if (!outside[j] || state[j]) continue;
                state[j] = enclosedVoxel(j) ? 1 : 2;
                if (state[j] == 1) stack.push_back(j);
            }
        }
        if (core == n) return std::nullopt;  // no cavity behind these points: not a leak
        // Widest passage from the core to the box boundary: add outside voxels from the widest
        // down (union-find) until the two meet; the last one added is the bottleneck.
        std::vector<std::size_t> order;
        for (std::size_t i = 0; i < n; ++i)
            if (outside[i]) order.push_back(i);
        std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t bb) {
            return dist[a] != dist[bb] ? dist[a] > dist[bb] : a < bb;
        });
        std::vector<std::size_t> parent(n + 1);
        std::iota(parent.begin(), parent.end(), std::size_t(0));
        const std::size_t exterior = n;
        const auto find = [&](std::size_t x) {
            while (parent[x] != x) x = parent[x] = parent[parent[x]];
            return x;
        };
        const auto unite = [&](std::size_t x, std::size_t y) { parent[find(x)] = find(y); };
        std::vector<std::uint8_t> added(n, 0);
        double bottleneck = 0.0;
        for (std::size_t i : order) {
            added[i] = 1;
            const Coord ci = coordOf[i];
            if (ci.x() == b.min().x() || ci.x() == b.max().x() || ci.y() == b.min().y() || ci.y() == b.max().y() ||
                ci.z() == b.min().z() || ci.z() == b.max().z())
                unite(i, exterior);
            for (const Coord& o : neighbours6()) {
                const Coord q = ci + o;
                if (b.isInside(q) && added[linear(q)]) unite(i, linear(q));
            }
            if (added[core] && find(exterior) == find(core)) {
                bottleneck = dist[i];
                leak.openingFound = true;
                leak.openingLps = in.chi->transform().indexToWorld(ci);
                break;
            }
        }
        leak.chamberDiameterMm = 2.0 * double(dist[core]) * h;
        const double delta = result.params.holeDiameterMm;
        if (leak.openingFound) {
            leak.openingDiameterMm = 2.0 * bottleneck * h;
            // A chamber behind a neck, or a pit as wide as its mouth (a foramen entered part-way)?
            if (leak.chamberDiameterMm < leak.openingDiameterMm + 2.0 * std::max(h, 0.25 * delta)) return std::nullopt;
            // Only an opening wider than δ calls for a larger δ (opening + Δg, rounded up to 0.1 mm,
            // so always above δ); through a narrower one the bone around it gave way.
            if (leak.openingDiameterMm > delta)
                leak.bridgingHoleDiameterMm = std::ceil((leak.openingDiameterMm + h) * 10.0 - 1e-9) / 10.0;
        }
        return leak;
    };
    std::vector<std::optional<FrontLeak>> found(static_cast<std::size_t>(clusters));
    tbb::parallel_for(tbb::blocked_range<int>(0, clusters, 1), [&](const tbb::blocked_range<int>& range) {
        for (int c = range.begin(); c != range.end(); ++c) found[std::size_t(c)] = examine(c);
    });
    for (auto& f : found)
        if (f) leaks.push_back(std::move(*f));
    std::sort(leaks.begin(), leaks.end(), [](const FrontLeak& a, const FrontLeak& b) { return a.points > b.points; });
    return leaks;
}

}  // namespace engine
