// SPDX-License-Identifier: Apache-2.0
#include "engine/holes/hole_filling.h"

#include "engine/core/dense_mask.h"
#include "engine/core/distance_transform.h"
#include "engine/core/errors.h"
#include "engine/core/mask_ops.h"
#include "engine/core/volume_info.h"

#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <deque>
#include <limits>
#include <optional>
#include <set>
#include <sstream>

namespace engine {
namespace {

struct FlushedPatches {
    DenseMask removed, added;
};

/// Flush patches (beyond the paper; docs/algorithm.md). The front stops a little above the
/// wall next to a hole and a little below it over the hole. The closing of M by a ball of
/// radius r + ½ (r = δ/2 in voxels) is the wall the hole interrupts: near H, voxels of that
/// closing the front left outside join the solid. Solid voxels outside M that the closing by a ball of radius δ
/// does not reach (so not in a hole) and that reach the air within ⌈r⌉ face steps leave it.
/// The removal is depth-limited, so however thin the wall it can only deepen a dimple, never
/// open the canal, and where it would reach solid voxels deeper than its limit (the canal behind
/// a cortex thinner than ⌈r⌉ voxels) it is undone there; nothing joins in a cap or beyond a plane.
FlushedPatches flushPatches(const HoleFillingInputs& in, const DenseMask& region, const DenseMask& caps,
                            const MaskGrid& holePatch, double r, float rho0, const CoordBBox& box) {
    FlushedPatches f{DenseMask(box), DenseMask(box)};
    // An opening of w air voxels is about w voxels wide (the threshold's surface lies between
    // voxel centres), and the voxel closing by a ball of radius ρ fills it where its centre lies
    // within ρ of M, about (w + 1)/2: radius r + ½ closes the openings up to δ, radius r only
    // those up to δ less a voxel.
    const double rClose = r + 0.5;
    const double rKeep = 2.0 * r;
    const int reach = std::max(1, int(std::ceil(r - 1e-9)));
    const int windowRadius = reach + 2;
    const int support = 2 * int(std::ceil(rKeep)) + 1;

    // The window: H dilated by ⌈r⌉ + 2 (Chebyshev), and one local box per 26-component of H.
    auto near = holePatch.deepCopy();
    openvdb::tools::dilateActiveValues(near->tree(), windowRadius, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                       openvdb::tools::IGNORE_TILES);
    DenseMask inWindow(box);
    std::vector<Coord> window;
    for (auto it = near->cbeginValueOn(); it; ++it)
        if (box.isInside(it.getCoord())) {
            window.push_back(it.getCoord());
            inWindow.set(it.getCoord());
        }
    struct LocalBox {
        CoordBBox inner;  ///< the component's part of the window: exact results
        CoordBBox outer;  ///< with the support of the closings around it
    };
    std::vector<LocalBox> boxes;
    {
        DenseMask h(box), seen(box);
        h.load(holePatch);
        for (auto it = holePatch.cbeginValueOn(); it; ++it) {
            if (!box.isInside(it.getCoord()) || !seen.testAndSet(it.getCoord())) continue;
            CoordBBox b(it.getCoord(), it.getCoord());
            std::deque<Coord> queue{it.getCoord()};
            while (!queue.empty()) {
                const Coord x = queue.front();
                queue.pop_front();
                b.expand(x);
                for (const Coord& d : neighbours26())
                    if (h.test(x + d) && seen.testAndSet(x + d)) queue.push_back(x + d);
            }
            b.expand(windowRadius);
            CoordBBox outer = b;
            outer.expand(support);
            b.intersect(box);
            outer.intersect(box);
            boxes.push_back({b, outer});
        }
    }
    // Closings by balls of radius rClose and rKeep in each box, with exact distance transforms:
    // D = {d(·, M) ≤ ρ}, closing = {d(·, complement of D) > ρ}. Outside a box counts as D.
    // The boxes in parallel (each box's transforms on one thread); each box lists its closed
    // voxels, set afterwards (boxes overlap, and DenseMask::set is not atomic; the union does not
    // depend on the order).
    std::vector<std::array<std::vector<Coord>, 2>> closedIn(boxes.size());
    tbb::parallel_for(std::size_t(0), boxes.size(), [&](std::size_t i) {
        const LocalBox& lb = boxes[i];
        const CoordBBox& b = lb.outer;
        const DenseField toM = squaredDistanceToSet(b, [&](const Coord& c) { return region.test(c); });
        const auto closing = [&](double rho, std::vector<Coord>& out) {
            const float rho2 = float(rho * rho) + 1e-4f;
            const DenseField toOutside =
                squaredDistanceToSet(b, [&](const Coord& c) { return !(toM.at(c) <= rho2); });
            // Only the inner box: nearer the outer box's faces the closings are not exact.
            for (int x = lb.inner.min().x(); x <= lb.inner.max().x(); ++x)
                for (int y = lb.inner.min().y(); y <= lb.inner.max().y(); ++y)
                    for (int z = lb.inner.min().z(); z <= lb.inner.max().z(); ++z) {
                        const Coord c(x, y, z);
                        if (inWindow.test(c) && toOutside.at(c) > rho2) out.push_back(c);
                    }
        };
        closing(rClose, closedIn[i][0]);
        closing(rKeep, closedIn[i][1]);
    });
    DenseMask closedR(box), closedKeep(box);
    for (const auto& [inR, inKeep] : closedIn) {
        for (const Coord& c : inR) closedR.set(c);
        for (const Coord& c : inKeep) closedKeep.set(c);
    }

    auto insideAcc = in.inside->getConstAccessor();
    auto ctAcc = in.ct->getConstAccessor();
    const auto solid = [&](const Coord& v) { return insideAcc.isValueOn(v); };
    const auto bone = [&](const Coord& v) { return region.test(v) || ctAcc.getValue(v) >= rho0; };
    const auto between = [&](const Coord& v) {
        return in.planeStart->signedDistance(v) >= 0.0 && in.planeEnd->signedDistance(v) < 0.0;
    };
    const auto exterior = [&](const Coord& v) { return !solid(v) && !bone(v) && !caps.test(v); };
    const auto candidate = [&](const Coord& v) {
        return inWindow.test(v) && solid(v) && !bone(v) && !caps.test(v) && !closedKeep.test(v) && between(v);
    };
    // Removal: breadth-first from the air, face steps, at most `reach` layers deep.
    std::vector<Coord> layer;
    for (const Coord& w : window) {
        if (!candidate(w)) continue;
        for (const Coord& d : neighbours6())
            if (exterior(w + d)) {
                if (f.removed.testAndSet(w)) layer.push_back(w);
                break;
            }
    }
    for (int depth = 1; depth < reach && !layer.empty(); ++depth) {
        std::vector<Coord> next;
        for (const Coord& v : layer)
            for (const Coord& d : neighbours6()) {
                const Coord u = v + d;
                if (candidate(u) && f.removed.testAndSet(u)) next.push_back(u);
            }
        layer.swap(next);
    }
    // The removal never lays the inside bare. Where a removed voxel touches a candidate the
    // breadth-first search did not reach (deeper than `reach`: the canal or the inner end of a
    // foramen behind a cortex thinner than the reach), the removed voxels connected to it through
    // removed voxels go back: once one of them is solid again, the next one would lay it bare.
    {
        std::vector<Coord> back;
        for (const Coord& w : window)
            if (f.removed.test(w))
                for (const Coord& d : neighbours6())
                    if (candidate(w + d) && !f.removed.test(w + d)) {
                        back.push_back(w);
                        break;
                    }
        for (const Coord& w : back) f.removed.reset(w);
        while (!back.empty()) {
            std::vector<Coord> next;
            for (const Coord& v : back)
                for (const Coord& d : neighbours6())
                    if (f.removed.test(v + d)) {
                        f.removed.reset(v + d);
                        next.push_back(v + d);
                    }
            back.swap(next);
        }
    }
    // Addition: the closing where the front left air, between the planes.
    for (const Coord& w : window) {
        if (closedR.test(w) && !solid(w) && !bone(w) && !caps.test(w) && between(w)) f.added.set(w);
    }
    return f;
}

/// A voxel just outside the bone with more than half of its 26 neighbours in M lies in a pit
/// or groove about a voxel wide: the flush patches' closing decides what of it joins the solid.
constexpr int kPitNeighbours = 14;

/// The narrow pits of K: air voxels between the planes (φ ≥ 0, ρ < ρ0, not M, not a cap)
/// face-adjacent to K with at least kPitNeighbours of their 26 neighbours in M. On a cortex of
/// 1.5–2 voxels a foramen about a voxel wide can be closed at its inner end by the threshold;
/// the front then lines it with bone points, K holds the pit and H nothing there.
MaskGrid::Ptr narrowPitsOf(const HoleFillingInputs& in, const MaskGrid& frontOnBone, const DenseMask& region,
                           const DenseMask& caps, float rho0, const CoordBBox& box) {
    openvdb::tree::LeafManager<const MaskTree> leaves(frontOnBone.tree());
    std::vector<std::vector<Coord>> found(leaves.leafCount());
    leaves.foreach([&](const MaskTree::LeafNodeType& leaf, std::size_t n) {
        auto insideAcc = in.inside->getConstAccessor();
        auto ctAcc = in.ct->getConstAccessor();
        for (auto it = leaf.cbeginValueOn(); it; ++it)
            for (const Coord& d : neighbours6()) {
                const Coord o = it.getCoord() + d;
                if (!box.isInside(o) || region.test(o) || caps.test(o) || insideAcc.isValueOn(o) ||
                    ctAcc.getValue(o) >= rho0)
                    continue;
                if (in.planeStart->signedDistance(o) < 0.0 || in.planeEnd->signedDistance(o) >= 0.0) continue;
                int m = 0;
                for (const Coord& e : neighbours26()) m += region.test(o + e);
                if (m >= kPitNeighbours) found[n].push_back(o);
            }
    });
    auto pits = MaskGrid::create();
    pits->setTransform(in.ct->transform().copy());
    auto acc = pits->getAccessor();
    for (const auto& f : found)
        for (const Coord& c : f) acc.setValueOn(c);
    return pits;
}

/// How far on either side of a plane the surface layer reaches when R is cut by the planes:
/// a triangle lies within one voxel (Chebyshev) of its inside voxel, so every triangle that
/// crosses a plane has its inside voxel within √3 voxels of it.
constexpr int kPlaneBandVoxels = 2;

/// Outside the corrected solid: φ ≥ 0, or a voxel the flush patches removed.
class OutsideTest {
public:
    OutsideTest(const MaskGrid& inside, const MaskGrid* removed)
        : inside_(inside.getConstAccessor()), removed_(removed ? removed->getConstAccessor() : inside.getConstAccessor()),
          hasRemoved_(removed != nullptr) {}
    bool operator()(const Coord& c) const { return !inside_.isValueOn(c) || (hasRemoved_ && removed_.isValueOn(c)); }

private:
    MaskGrid::ConstAccessor inside_, removed_;
    bool hasRemoved_;
};

/// Calls f(c) for every voxel c of `box` with lo < dis(c, plane) < hi (voxels), scanning along
/// the normal's dominant axis.
template <typename F>
void forEachInSlab(const CoordBBox& box, const Plane& plane, double lo, double hi, F&& f) {
    const Vec3d& n = plane.normal;
    int a = 0;
    for (int k = 1; k < 3; ++k)
        if (std::abs(n[k]) > std::abs(n[a])) a = k;
    const int u = (a + 1) % 3, v = (a + 2) % 3;
    for (int i = box.min()[u]; i <= box.max()[u]; ++i)
        for (int j = box.min()[v]; j <= box.max()[v]; ++j) {
            Coord c;
            c[a] = 0;
            c[u] = i;
            c[v] = j;
            const double d0 = plane.signedDistance(c);
            double t0 = (lo - d0) / n[a], t1 = (hi - d0) / n[a];
            if (t0 > t1) std::swap(t0, t1);
            const int first = std::max(box.min()[a], int(std::floor(t0))), last = std::min(box.max()[a], int(std::ceil(t1)));
            for (int k = first; k <= last; ++k) {
                c[a] = k;
                const double d = plane.signedDistance(c);
                if (d > lo && d < hi) f(c);
            }
        }
}

/// Trimming by the planes, step 3 of the edit. Behind each plane (the caps' side) the edit
/// made a solid block: a cap holds every point of its box, bone and air, and the front stops a
/// voxel or so around it. In a slab of kPlaneBandVoxels + 2 voxels behind each plane (what the
/// cut's triangles read), the air reached from the exterior air takes its CT values back in
/// `filled` (within `around`): a flood through the CT's air, 6-neighbours, seeded next to
/// outside points (φ ≥ 0, or removed by the flush patches) in the slab or between the planes.
/// The canal stays filled: it is reached only through the filled canal or from beyond the slab.
/// Returns the restored voxels.
MaskGrid::Ptr restoreExteriorAirAcrossPlanes(const HoleFillingInputs& in, float rho0, const MaskGrid* removed,
                                             const CoordBBox& around, CtGrid& filled) {
    const double w = double(kPlaneBandVoxels + 2);
    auto restored = emptyMaskLike(*in.ct, "air_restored");
    auto restoredAcc = restored->getAccessor();
    auto ctAcc = in.ct->getConstAccessor();
    const OutsideTest outside(*in.inside, removed);
    const auto air = [&](const Coord& c) { return ctAcc.getValue(c) < rho0; };
    for (const bool isStart : {true, false}) {
        // Signed distance growing away from the section: the slab is 0 < s < w (π_e: s = 0 is
        // beyond it, as the barrier of §3 has it), the section s ≤ 0 (resp. s < 0).
        const auto beyond = [&, isStart](const Coord& c) {
            return isStart ? -in.planeStart->signedDistance(c) : in.planeEnd->signedDistance(c);
        };
        const auto inSlab = [&](const Coord& c) {
            const double s = beyond(c);
            return (isStart ? s > 0.0 : s >= 0.0) && s < w && around.isInside(c);
        };
        std::deque<Coord> queue;
        const Plane& plane = isStart ? *in.planeStart : *in.planeEnd;
        const double lo = isStart ? -w : -1e-9, hi = isStart ? 0.0 : w;
        forEachInSlab(around, plane, lo, hi, [&](const Coord& c) {
            if (!air(c) || restoredAcc.isValueOn(c)) return;
            for (const Coord& d : neighbours6()) {
                const Coord u = c + d;
                if (!outside(u) || !air(u) || beyond(u) >= w) continue;
                restoredAcc.setValueOn(c);
                queue.push_back(c);
                return;
            }
        });
        while (!queue.empty()) {
            const Coord x = queue.front();
            queue.pop_front();
            for (const Coord& d : neighbours6()) {
                const Coord y = x + d;
                if (!inSlab(y) || restoredAcc.isValueOn(y) || !air(y)) continue;
                restoredAcc.setValueOn(y);
                queue.push_back(y);
            }
        }
    }
    auto filledAcc = filled.getAccessor();
    for (auto it = restored->cbeginValueOn(); it; ++it) {
        const Coord c = it.getCoord();
        float value = 0.0f;
        if (ctAcc.probeValue(c, value))
            filledAcc.setValueOn(c, value);
        else
            filledAcc.setValueOff(c, value);
    }
    return restored;
}

/// Trimming by the planes: the surface layer gains the bone voxels (of the edited CT) within
/// kPlaneBandVoxels of a plane, on either side, that have a 6-neighbour in the exterior air
/// (outside, φ ≥ 0, removed by the flush patches, or restored) and lie within kPlaneBandVoxels (Chebyshev) of a layer
/// voxel near that plane: the outer wall continued across the plane, which the cut then trims.
void extendLayerAcrossPlanes(const HoleFillingInputs& in, float rho0, const MaskGrid& restored, const MaskGrid* removed,
                             const CtGrid& filled, MaskGrid& layer) {
    constexpr int b = kPlaneBandVoxels;
    const auto nearPlane = [&](const Coord& c, double within) {
        return std::abs(in.planeStart->signedDistance(c)) < within || std::abs(in.planeEnd->signedDistance(c)) < within;
    };
    auto filledAcc = filled.getConstAccessor();
    const OutsideTest outside(*in.inside, removed);
    auto restoredAcc = restored.getConstAccessor();
    auto layerAcc = layer.getConstAccessor();
    const auto exteriorAir = [&](const Coord& u) {
        return filledAcc.getValue(u) < rho0 && (outside(u) || restoredAcc.isValueOn(u));
    };
    // Layer voxels whose Chebyshev b-ball can reach the band: within b(1 + √3) voxels of a plane.
    const double reach = double(b) * (1.0 + std::sqrt(3.0)) + 1e-9;
    auto checked = emptyMaskLike(layer, "checked");
    auto checkedAcc = checked->getAccessor();
    std::vector<Coord> added;
    for (auto it = layer.cbeginValueOn(); it; ++it) {
        const Coord s = it.getCoord();
        if (!nearPlane(s, reach)) continue;
        for (int x = -b; x <= b; ++x)
            for (int y = -b; y <= b; ++y)
                for (int z = -b; z <= b; ++z) {
                    const Coord c = s.offsetBy(x, y, z);
                    if (checkedAcc.isValueOn(c)) continue;
                    checkedAcc.setValueOn(c);
                    if (layerAcc.isValueOn(c) || !nearPlane(c, double(b)) || filledAcc.getValue(c) < rho0) continue;
                    for (const Coord& d : neighbours6())
                        if (exteriorAir(c + d)) {
                            added.push_back(c);
                            break;
                        }
                }
    }
    auto acc = layer.getAccessor();
    for (const Coord& c : added) acc.setValueOn(c);
}

}  // namespace

float resolveFillValue(const HoleFillingParams& params) {
    const float rho0 = params.boneThreshold;
    const float rho1 = params.fillValue.value_or(rho0 + kDefaultFillMarginHu);
    if (!std::isfinite(rho1) || rho1 < rho0) {
        std::ostringstream msg;
        msg << "--fill-value (ρ1) must be at least the bone threshold ρ0 = " << rho0 << " HU, got " << rho1;
        throw InvalidInput(msg.str());
    }
    return rho1;
}

WallThickness wallThicknessUnder(const CtGrid& ct, const MaskGrid& frontOnBone, float rho0, int stretchVoxels,
                                 std::size_t maxSamples) {
    WallThickness w;
    const std::size_t total = std::size_t(frontOnBone.activeVoxelCount());
    if (total == 0 || maxSamples == 0) return w;
    const int side = std::max(1, stretchVoxels);
    const auto cubeOf = [side](const Coord& c) {
        const auto floorDiv = [side](int v) { return v >= 0 ? v / side : -((-v + side - 1) / side); };
        return Coord(floorDiv(c.x()), floorDiv(c.y()), floorDiv(c.z()));
    };
    // Enough points for every stretch: kSamplesPerStretch for each cube K passes through, and
    // at least maxSamples in all (a large R has many stretches).
    std::set<Coord> cubes;
    for (auto it = frontOnBone.cbeginValueOn(); it; ++it) cubes.insert(cubeOf(it.getCoord()));
    const std::size_t wanted = std::max(maxSamples, kSamplesPerStretch * cubes.size());
    // Every stride-th point of K in its order.
    const std::size_t stride = (total + wanted - 1) / wanted;
    std::vector<Coord> points;
    points.reserve(total / stride + 1);
    std::size_t k = 0;
    for (auto it = frontOnBone.cbeginValueOn(); it; ++it, ++k)
        if (k % stride == 0) points.push_back(it.getCoord());
    const std::size_t n = points.size();
    std::vector<float> thickness(n, -1.0f);
    constexpr double kStep = 0.25;  // voxels; the crossing is interpolated between the samples around it
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n), [&](const tbb::blocked_range<std::size_t>& range) {
        auto acc = ct.getConstAccessor();
        const auto at = [&](const Vec3d& x) { return openvdb::tools::BoxSampler::sample(acc, x); };
        for (std::size_t i = range.begin(); i != range.end(); ++i) {
            const Vec3d p = points[i].asVec3d();
            const Vec3d g(at(p + Vec3d(1, 0, 0)) - at(p - Vec3d(1, 0, 0)), at(p + Vec3d(0, 1, 0)) - at(p - Vec3d(0, 1, 0)),
                          at(p + Vec3d(0, 0, 1)) - at(p - Vec3d(0, 0, 1)));
            if (!(g.length() > 1e-3) || at(p) < rho0) continue;
            const Vec3d d = g / g.length();
            // The ρ0 crossing along ±d from p, linearly between the two samples around it.
            const auto crossing = [&](double sign, double limit) {
                double prevT = 0.0, prevV = at(p);
                for (double t = kStep; t <= limit + 1e-9; t += kStep) {
                    const double v = at(p + d * (sign * t));
                    if (v < rho0) return prevT + (t - prevT) * (prevV - rho0) / (prevV - v);
                    prevT = t;
                    prevV = v;
                }
                return limit;
            };
            thickness[i] = float(crossing(-1.0, 3.0) + crossing(1.0, kWallThicknessCapVoxels));
        }
    });
    // The stretches: the measured points by cube, in a fixed order (the cube, then K's order).
    std::vector<std::pair<Coord, std::size_t>> byCube;
    for (std::size_t i = 0; i < n; ++i)
        if (thickness[i] >= 0.0f)
            byCube.emplace_back(cubeOf(points[i]), i);
    if (byCube.empty()) return w;
    std::sort(byCube.begin(), byCube.end());
    const auto median = [](std::vector<float>& v) {
        auto mid = v.begin() + std::ptrdiff_t(v.size() / 2);
        std::nth_element(v.begin(), mid, v.end());
        return std::min(double(*mid), kWallThicknessCapVoxels);
    };
    const double h = ct.voxelSize()[0];
    std::vector<float> all;
    all.reserve(byCube.size());
    Vec3d sumAll(0.0);
    for (const auto& e : byCube) {
        all.push_back(thickness[e.second]);
        sumAll += points[e.second].asVec3d();
    }
    w.samples = all.size();
    w.medianVoxels = median(all);
    w.medianMm = w.medianVoxels * h;
    // No stretch thinner than the whole: the whole, at its centre.
    w.thinnestVoxels = w.medianVoxels;
    w.thinnestSamples = w.samples;
    w.thinnestAtLps = ct.transform().indexToWorld(sumAll / double(w.samples));
    std::vector<float> run;
    for (std::size_t b = 0; b < byCube.size();) {
        std::size_t e = b;
        Vec3d sum(0.0);
        run.clear();
        for (; e < byCube.size() && byCube[e].first == byCube[b].first; ++e) {
            run.push_back(thickness[byCube[e].second]);
            sum += points[byCube[e].second].asVec3d();
        }
        if (run.size() >= kMinStretchSamples) {
            const double m = median(run);
            if (m < w.thinnestVoxels) {
                w.thinnestVoxels = m;
                w.thinnestSamples = run.size();
                w.thinnestAtLps = ct.transform().indexToWorld(sum / double(run.size()));
            }
        }
        b = e;
    }
    w.thinnestMm = w.thinnestVoxels * h;
    return w;
}

double advisedVoxelSizeForWall(double wallMm, double voxelMm) {
    return std::floor(100.0 * std::min(0.5 * voxelMm, wallMm / 3.0) + 1e-9) / 100.0;
}

HoleFillingResult fillHoles(const HoleFillingInputs& in, const HoleFillingParams& params, Progress& progress) {
    if (!in.ct || !in.region || !in.capStart || !in.capEnd || !in.planeStart || !in.planeEnd || !in.front ||
        !in.inside)
        throw InvalidInput("hole filling: missing input");
    const float rho0 = params.boneThreshold;
    const float rho1 = resolveFillValue(params);
    const double h = uniformVoxelSize(*in.ct, "hole filling");
    const double delta = params.holeDiameterMm / h;
    const int k = int(std::ceil(delta - 1e-9));
    ProgressScope scope(progress, "hole filling");
    HoleFillingResult r;
    r.fillValue = rho1;

    // Where Ẑ may be: within ⌈δ/Δg⌉ + 1 voxels of M.
    auto near = in.region->deepCopy();
    openvdb::tools::dilateActiveValues(near->tree(), k + 1, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                       openvdb::tools::IGNORE_TILES);
    CoordBBox box = near->evalActiveVoxelBoundingBox();
    DenseMask domain(box), barrier(box), reached(box);
    auto zNear = in.front->deepCopy();
    zNear->tree().topologyIntersection(near->tree());
    zNear->tree().voxelizeActiveTiles();
    domain.load(*zNear);
    DenseMask caps(box);
    caps.load(*in.capStart);
    caps.load(*in.capEnd);
    // The domain's points (Z near M, so inside `box`; the flood's result is a set, so their order
    // does not matter).
    std::deque<Coord> queue;
    for (auto it = zNear->cbeginValueOn(); it; ++it) {
        const Coord c = it.getCoord();
        const double ds = in.planeStart->signedDistance(c), de = in.planeEnd->signedDistance(c);
        // The barrier on both sides (slip 4), and the caps themselves.
        if ((ds > -delta && ds < 0.0) || (de >= 0.0 && de < delta) || caps.test(c)) {
            barrier.set(c);
            continue;
        }
        // Seeds: "N+(π_s)" of Z: within δ in front of π_s.
        if (ds >= 0.0 && ds < delta && reached.testAndSet(c)) queue.push_back(c);
    }
    zNear.reset();
    while (!queue.empty()) {
        const Coord x = queue.front();
        queue.pop_front();
        for (const Coord& d : neighbours26()) {
            const Coord y = x + d;
            if (domain.test(y) && !barrier.test(y) && reached.testAndSet(y)) queue.push_back(y);
        }
    }
    scope.throwIfCancelled();
    r.frontBetweenCaps = reached.toGrid(*in.ct, "front_between_caps");
    if (r.frontBetweenCaps->empty())
        throw InvalidInput("hole filling: the final front has no part between the caps (Ẑ is empty)");

    // K = Ẑ ∩ M, H = Ẑ \ K.
    r.frontOnBone = r.frontBetweenCaps->deepCopy();
    r.frontOnBone->setName("front_on_bone");
    r.frontOnBone->tree().topologyIntersection(in.region->tree());
    r.holePatch = r.frontBetweenCaps->deepCopy();
    r.holePatch->setName("hole_patch");
    r.holePatch->tree().topologyDifference(in.region->tree());
    openvdb::tools::pruneInactive(r.frontOnBone->tree());
    // Stretches of about 2δ (at least 4 voxels) a side: room for a foramen and the wall around it.
    r.wall = wallThicknessUnder(*in.ct, *r.frontOnBone, rho0, std::max(4, int(std::lround(2.0 * delta))));
    openvdb::tools::pruneInactive(r.holePatch->tree());

    // Flush patches, then the voxels that take the value of the nearest point of K.
    DenseMask regionD(box);
    regionD.load(*in.region);
    std::optional<FlushedPatches> flush;
    // The flush patches work near H and near the narrow pits of K (a foramen the threshold
    // closed at its inner end, which the front lines as bone).
    if (params.flushPatches) {
        MaskGrid::Ptr seeds = narrowPitsOf(in, *r.frontOnBone, regionD, caps, rho0, box);
        seeds->tree().topologyUnion(r.holePatch->tree());
        if (!seeds->empty()) flush = flushPatches(in, regionD, caps, *seeds, 0.5 * delta, rho0, box);
    }
    std::vector<Coord> patchVoxels;
    for (auto it = r.holePatch->cbeginValueOn(); it; ++it)
        if (!flush || !flush->removed.test(it.getCoord())) patchVoxels.push_back(it.getCoord());
    if (flush) {
        r.patchRemoved = flush->removed.toGrid(*in.ct, "patch_removed");
        r.patchAdded = flush->added.toGrid(*in.ct, "patch_added");
        for (auto it = r.patchAdded->cbeginValueOn(); it; ++it) patchVoxels.push_back(it.getCoord());
        // The outer layer of the corrected solid: Ẑ without the removed voxels, the added
        // ones, and the solid voxels the removal laid bare.
        DenseMask layer(box);
        layer.load(*r.frontBetweenCaps);
        auto insideAcc = in.inside->getConstAccessor();
        for (auto it = r.patchRemoved->cbeginValueOn(); it; ++it) {
            layer.reset(it.getCoord());
            for (const Coord& d : neighbours6()) {
                const Coord u = it.getCoord() + d;
                if (!box.isInside(u) || caps.test(u) || flush->removed.test(u) || !insideAcc.isValueOn(u)) continue;
                if (in.planeStart->signedDistance(u) < 0.0 || in.planeEnd->signedDistance(u) >= 0.0) continue;
                layer.set(u);
            }
        }
        for (auto it = r.patchAdded->cbeginValueOn(); it; ++it) layer.set(it.getCoord());
        r.surfaceLayer = layer.toGrid(*in.ct, "surface_layer");
    } else {
        r.surfaceLayer = r.frontBetweenCaps->deepCopy();
        r.surfaceLayer->setName("surface_layer");
    }
    {
        DenseMask pm(box);
        for (const Coord& c : patchVoxels) pm.set(c);
        r.patch = pm.toGrid(*in.ct, "patch");
    }

    // The CT edit. Step 1: ρ(p) := ρ(nearest point of K) for every patch voxel (shells
    // outwards, ties to the smallest coordinate, so the result is deterministic).
    // ct_filled is the CT around R only: the leaves of ct within 3 voxels of the box of the
    // surface layer (dual contouring reads the cells of the layer and their gradients there).
    // A copy of the whole CT doubled the peak memory and the write time of a full-body scan.
    // Trimming by the planes adds a band of up to 2 voxels to the layer.
    const bool byPlanes = params.trim == HoleFillingParams::Trim::Planes;
    const int margin = byPlanes ? 3 + kPlaneBandVoxels : 3;
    CoordBBox around = r.surfaceLayer->evalActiveVoxelBoundingBox();
    around.expand(margin);
    r.ctFilled = leavesOverlapping(*in.ct, around);
    r.ctFilled->setName("ct_filled");
    r.ctFilled->insertMeta("extent", openvdb::StringMetadata("the CT around R: " + std::to_string(margin) +
                                                             " voxels beyond the box of the surface layer"));
    {
        DenseMask k2(box);
        k2.load(*r.frontOnBone);
        std::vector<float> values(patchVoxels.size(), std::numeric_limits<float>::quiet_NaN());
        tbb::parallel_for(std::size_t(0), patchVoxels.size(), [&](std::size_t i) {
            auto acc = in.ct->getConstAccessor();
            const Coord p = patchVoxels[i];
            double best = std::numeric_limits<double>::max();
            Coord bestK;
            for (int radius = 1; radius <= 4 * k + 4; ++radius) {
                for (int x = -radius; x <= radius; ++x)
                    for (int y = -radius; y <= radius; ++y)
                        for (int z = -radius; z <= radius; ++z) {
                            if (std::max({std::abs(x), std::abs(y), std::abs(z)}) != radius) continue;
                            const Coord q = p.offsetBy(x, y, z);
                            if (!k2.test(q)) continue;
                            const double d = double(x * x + y * y + z * z);
                            if (d < best || (d == best && q < bestK)) {
                                best = d;
                                bestK = q;
                            }
                        }
                if (best <= double(radius) * double(radius)) break;  // later shells are farther
            }
            if (best < std::numeric_limits<double>::max()) values[i] = acc.getValue(bestK);
        });
        auto acc = r.ctFilled->getAccessor();
        for (std::size_t i = 0; i < patchVoxels.size(); ++i)
            if (!std::isnan(values[i])) acc.setValueOn(patchVoxels[i], values[i]);
    }
    // Step 2: ρ := ρ1 for every point with ρ < ρ0 and φ < 0 (not the removed voxels).
    {
        auto inside = in.inside->deepCopy();
        inside->tree().voxelizeActiveTiles();
        if (r.patchRemoved) inside->tree().topologyDifference(r.patchRemoved->tree());
        std::vector<Coord> origins;
        for (auto it = inside->tree().cbeginLeaf(); it; ++it)
            if (around.hasOverlap(it->getNodeBoundingBox())) origins.push_back(it->origin());
        for (const Coord& o : origins) r.ctFilled->tree().touchLeaf(o);
        tbb::parallel_for(std::size_t(0), origins.size(), [&](std::size_t i) {
            if (progress.stopRequested()) return;
            const auto* mask = inside->tree().probeConstLeaf(origins[i]);
            auto* leaf = r.ctFilled->tree().probeLeaf(origins[i]);
            for (auto it = mask->cbeginValueOn(); it; ++it) {
                const openvdb::Index offset = it.pos();
                if (!leaf->isValueOn(offset) || leaf->getValue(offset) < rho0) leaf->setValueOn(offset, rho1);
            }
        });
    }
    scope.throwIfCancelled();
    if (byPlanes) {
        r.airRestored = restoreExteriorAirAcrossPlanes(in, rho0, r.patchRemoved.get(), around, *r.ctFilled);
        extendLayerAcrossPlanes(in, rho0, *r.airRestored, r.patchRemoved.get(), *r.ctFilled, *r.surfaceLayer);
    }
    return r;
}

SmoothingReport smoothBounded(Mesh& mesh, double voxelSizeMm, const SmoothingParams& params) {
    SmoothingReport rep;
    if (!(params.maxDisplacementVoxels >= 0.0) || params.iterations < 0)
        throw InvalidInput("--smooth: the maximum displacement and iterations must be ≥ 0");
    const std::size_t n = mesh.points.size();
    // Neighbours and boundary vertices.
    std::vector<std::vector<std::uint32_t>> adj(n);
    std::vector<std::pair<std::uint32_t, std::uint32_t>> edges;
    for (const auto& t : mesh.triangles)
        for (int e = 0; e < 3; ++e) {
            const std::uint32_t a = t[e], b = t[(e + 1) % 3];
            edges.emplace_back(std::min(a, b), std::max(a, b));
        }
    std::sort(edges.begin(), edges.end());
    std::vector<char> boundary(n, 0);
    for (std::size_t i = 0; i < edges.size();) {
        std::size_t j = i;
        while (j < edges.size() && edges[j] == edges[i]) ++j;
        if (j - i == 1) boundary[edges[i].first] = boundary[edges[i].second] = 1;
        adj[edges[i].first].push_back(edges[i].second);
        adj[edges[i].second].push_back(edges[i].first);
        i = j;
    }
    const std::vector<Vec3f> original(mesh.points.begin(), mesh.points.end());
    const double bound = params.maxDisplacementVoxels * voxelSizeMm;
    std::vector<Vec3d> next(n);
    const auto pass = [&](double factor) {
        for (std::size_t v = 0; v < n; ++v) {
            const Vec3d p(mesh.points[v]);
            if (boundary[v] || adj[v].empty()) {
                next[v] = p;
                continue;
            }
            Vec3d mean(0.0);
            for (auto u : adj[v]) mean += Vec3d(mesh.points[u]);
            mean /= double(adj[v].size());
            Vec3d q = p + (mean - p) * factor;
            Vec3d moved = q - Vec3d(original[v]);
            const double len = moved.length();
            if (len > bound) q = Vec3d(original[v]) + moved * (bound / len);
            next[v] = q;
        }
        for (std::size_t v = 0; v < n; ++v) mesh.points[v] = Vec3f(next[v]);
    };
    for (int it = 0; it < params.iterations; ++it) {
        pass(0.5);
        pass(-0.53);
    }
    double sum = 0.0;
    for (std::size_t v = 0; v < n; ++v) {
        const double d = (Vec3d(mesh.points[v]) - Vec3d(original[v])).length();
        rep.maxDisplacementMm = std::max(rep.maxDisplacementMm, d);
        sum += d;
    }
    rep.meanDisplacementMm = n ? sum / double(n) : 0.0;
    return rep;
}

}  // namespace engine
