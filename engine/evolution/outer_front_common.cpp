// SPDX-License-Identifier: Apache-2.0
// What the sparse engine and the dense reference share: parameters, the initial sphere, and the
// output grids built from a final state.
#include "engine/core/dense_mask.h"
#include "engine/core/detail/leaf_bits.h"
#include "engine/core/errors.h"
#include "engine/core/mask_ops.h"
#include "engine/core/volume_info.h"
#include "engine/evolution/detail/front_output.h"
#include "engine/evolution/detail/front_rules.h"
#include "engine/evolution/outer_front.h"

#include <openvdb/tools/Prune.h>
#include <openvdb/tools/SignedFloodFill.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>
#include <sstream>

namespace engine {

ResolvedFrontParams resolve(const OuterFrontParams& p, double h, double sphereRadiusMm) {
    ResolvedFrontParams r;
    r.voxelSizeMm = h;
    if (!std::isfinite(p.holeDiameterMm) || p.holeDiameterMm < h) {
        std::ostringstream msg;
        msg << "--hole-diameter must be at least one voxel (" << h << " mm), got " << p.holeDiameterMm << " mm";
        throw InvalidInput(msg.str());
    }
    r.holeDiameterMm = p.holeDiameterMm;
    r.boxHalfWidth = int(std::ceil(p.holeDiameterMm / h - 1e-9));
    if (r.boxHalfWidth > 24) {
        std::ostringstream msg;
        msg << "--hole-diameter " << p.holeDiameterMm << " mm is " << r.boxHalfWidth
            << " voxels; at most 24 voxels are supported (use a coarser --voxel-size)";
        throw InvalidInput(msg.str());
    }
    validateVoxelIndependent(p);
    r.normalAlignment = p.normalAlignment;
    r.speedMm = p.speedMm.value_or(h);
    if (!(r.speedMm > 0.0) || r.speedMm > h * (1.0 + 1e-9)) {
        std::ostringstream msg;
        msg << "--speed (γ) must be in (0, Δg] = (0, " << h << "] mm per step (CFL condition, Eq. 4.2), got "
            << r.speedMm << " mm";
        throw InvalidInput(msg.str());
    }
    r.tauMax = p.tauMax.value_or(int(std::ceil(p.holeDiameterMm / r.speedMm - 1e-9)));
    if (r.tauMax < 0 || r.tauMax > 10000)
        throw InvalidInput("--tau-max must be 0 … 10000 steps, got " + std::to_string(r.tauMax));
    r.supportThreshold = p.supportThreshold;
    // At least 2 voxels (the 3×3×3 block and the six points two voxels away): a smaller ball
    // makes the normal of a few voxels' staircase, which tells an edge of the bone (the paper's
    // Fig. 10) from a face too coarsely. The default at most 4: the sweep is as clean with 4 as
    // with 8 voxels (docs/level-set-sweep.md), and the ball's cost grows with its area; a radius
    // given may be up to 8 (the leaf and its neighbours).
    constexpr double kMinNormalRadius = 2.0, kMaxDefaultNormalRadius = 4.0, kMaxNormalRadius = 8.0;
    if (p.normalRadiusMm) {
        const double v = *p.normalRadiusMm / h;
        if (!(v >= kMinNormalRadius - 1e-9 && v <= kMaxNormalRadius + 1e-9)) {
            std::ostringstream msg;
            msg << "--normal-radius must be between 2 and 8 voxels (" << kMinNormalRadius * h << " … " << kMaxNormalRadius * h
                << " mm at " << h << " mm voxels), got " << *p.normalRadiusMm << " mm";
            throw InvalidInput(msg.str());
        }
        r.normalRadiusVoxels = std::clamp(v, kMinNormalRadius, kMaxNormalRadius);
    } else {
        r.normalRadiusVoxels = std::clamp(0.75 * p.holeDiameterMm / h, kMinNormalRadius, kMaxDefaultNormalRadius);
    }
    const int defaultCap = int(std::ceil(2.0 * sphereRadiusMm / r.speedMm)) + 20 * (r.tauMax + 1) + 100;
    r.maxIterations = p.maxIterations.value_or(defaultCap);
    return r;
}

void validateVoxelIndependent(const OuterFrontParams& p) {
    if (!(p.normalAlignment >= -1.0 && p.normalAlignment < 1.0))
        throw InvalidInput("--normal-alignment (α) must be in [−1, 1), got " + formatNumber(p.normalAlignment));
    if (p.tauMax && (*p.tauMax < 0 || *p.tauMax > 10000))
        throw InvalidInput("--tau-max must be 0 … 10000 steps, got " + std::to_string(*p.tauMax));
    if (p.speedMm && !(*p.speedMm > 0.0))
        throw InvalidInput("--speed (γ) must be positive, got " + formatNumber(*p.speedMm) + " mm");
    if (!(p.supportThreshold > 0.0 && p.supportThreshold <= 1.0))
        throw InvalidInput("--support-threshold must be in (0, 1], got " + formatNumber(p.supportThreshold));
    if (p.maxIterations && *p.maxIterations < 1) throw InvalidInput("--max-iterations must be at least 1");
    if (p.normalRadiusMm && !(*p.normalRadiusMm > 0.0))
        throw InvalidInput("--normal-radius must be positive, got " + formatNumber(*p.normalRadiusMm) + " mm");
    if (p.snapshotEvery < 0) throw InvalidInput("--snapshot-every must be ≥ 0");
}

InitialSphere initialSphere(const FrontInputs& in) {
    CoordBBox box = in.region->evalActiveVoxelBoundingBox();
    if (box.empty()) throw InvalidInput("level set: the region M is empty");
    for (const MaskGrid* cap : {in.capStart, in.capEnd})
        if (cap && !cap->empty()) box.expand(cap->evalActiveVoxelBoundingBox());
    InitialSphere s;
    s.centre = (box.min().asVec3d() + box.max().asVec3d()) * 0.5;
    s.radiusVoxels = 0.5 * (box.max().asVec3d() - box.min().asVec3d()).length();
    return s;
}

namespace detail {

void checkInputs(const FrontInputs& in) {
    if (!in.chi || !in.region || !in.capStart || !in.capEnd)
        throw InvalidInput("level set: missing input grid");
    if (in.region->empty()) throw InvalidInput("level set: the region M is empty");
}

PhiGrid::Ptr initialPhiGrid(const openvdb::GridBase& like, const InitialSphere& s, double h,
                            const CoordBBox& volume) {
    const float band = float(3.0 * h);
    auto phi = PhiGrid::create(band);
    copyVolumeInfo(like, *phi, "phi_initial");
    phi->setGridClass(openvdb::GRID_LEVEL_SET);
    const double reach = s.radiusVoxels + 4.0;
    CoordBBox box(Coord::floor(s.centre - Vec3d(reach)), Coord::ceil(s.centre + Vec3d(reach)));
    box.intersect(volume);
    // Row by row, only the z of the shell |φ(0)| < band: the run where φ(0) < band less the
    // run where φ(0) ≤ −band (both exact, see sphereRowRun). Rows and then leaves side by side;
    // the leaves join the tree in a fixed order.
    const int z0 = box.min().z(), z1 = box.max().z();
    const double shell = 3.0;  // the band in voxels
    const int nx = box.dim().x(), ny = box.dim().y();
    std::vector<std::pair<ZRun, ZRun>> runs(std::size_t(nx) * std::size_t(ny));
    tbb::parallel_for(0, nx, [&](int i) {
        for (int j = 0; j < ny; ++j) {
            const int x = box.min().x() + i, y = box.min().y() + j;
            const ZRun outer = sphereRowRun(s.centre, s.radiusVoxels, h, x, y, z0, z1, s.radiusVoxels + shell + 1.0,
                                            [&](float v) { return v < band; });
            ZRun inner;
            if (!outer.empty())
                inner = sphereRowRun(s.centre, s.radiusVoxels, h, x, y, outer.lo, outer.hi,
                                     std::max(0.0, s.radiusVoxels - shell), [&](float v) { return v <= -band; });
            runs[std::size_t(i) * std::size_t(ny) + std::size_t(j)] = {outer, inner};
        }
    });
    using PhiLeaf = PhiGrid::TreeType::LeafNodeType;
    const std::vector<Coord> origins = leafOrigins(box);
    std::vector<PhiLeaf*> made(origins.size(), nullptr);
    tbb::parallel_for(std::size_t(0), origins.size(), [&](std::size_t l) {
        const Coord o = origins[l];
        PhiLeaf* leaf = nullptr;
        for (int x = o.x(); x < o.x() + 8; ++x)
            for (int y = o.y(); y < o.y() + 8; ++y) {
                const int i = x - box.min().x(), j = y - box.min().y();
                if (i < 0 || j < 0 || i >= nx || j >= ny) continue;
                const auto& [outer, inner] = runs[std::size_t(i) * std::size_t(ny) + std::size_t(j)];
                const int lo = std::max(outer.lo, o.z()), hi = std::min(outer.hi, o.z() + 7);
                for (int z = lo; z <= hi; ++z) {
                    if (!inner.empty() && z >= inner.lo && z <= inner.hi) {
                        z = inner.hi;
                        continue;
                    }
                    const Coord c(x, y, z);
                    if (!leaf) leaf = new PhiLeaf(o, band, false);
                    leaf->setValueOn(c, initialPhi(s.centre, s.radiusVoxels, h, c));
                }
            }
        made[l] = leaf;
    });
    for (PhiLeaf* leaf : made)
        if (leaf) phi->tree().addLeaf(leaf);
    openvdb::tools::signedFloodFill(phi->tree());
    // No band voxel in the volume: all of it lies on one side of the sphere — inside, as the
    // sphere holds M — and there is nothing for the flood fill to start from.
    if (phi->tree().leafCount() == 0 && !volume.empty() && initialPhi(s.centre, s.radiusVoxels, h, volume.min()) < 0.0f)
        phi->tree().fill(volume, -band, false);
    return phi;
}

FrontOutput buildFrontOutput(const openvdb::GridBase& like, const MaskGrid& inside,
                             const FrontValues& front, float voxelSize, int step, const char* phiName,
                             const char* tauName) {
    FrontOutput out;
    out.front = emptyMaskLike(like, "front");
    out.tau = TauGrid::create(0);
    copyVolumeInfo(like, *out.tau, tauName);
    const float background = float(2.0 * voxelSize);
    out.phi = PhiGrid::create(background);
    copyVolumeInfo(like, *out.phi, phiName);
    out.phi->setGridClass(openvdb::GRID_LEVEL_SET);
    // Leaf by leaf, in parallel: the front points grouped by their leaf (positions into
    // front.points, sorted by leaf origin), then each leaf of the output built on its own.
    using MaskLeaf = MaskTree::LeafNodeType;
    using PhiLeaf = PhiGrid::TreeType::LeafNodeType;
    using TauLeaf = TauGrid::TreeType::LeafNodeType;
    const auto leafOf = [](const Coord& c) { return Coord(c.x() & ~7, c.y() & ~7, c.z() & ~7); };
    // (32-bit positions: 2³² front points would take over 64 GB before this point.)
    std::vector<std::pair<Coord, std::uint32_t>> order(front.points.size());
    tbb::parallel_for(std::size_t(0), order.size(), [&](std::size_t i) {
        order[i] = {leafOf(front.points[i].first), std::uint32_t(i)};
    });
    tbb::parallel_sort(order.begin(), order.end(), [](const auto& a, const auto& b) {
        return a.first < b.first || (a.first == b.first && a.second < b.second);
    });
    std::vector<std::size_t> groupStart;  // group g is order[groupStart[g], groupStart[g + 1])
    std::vector<Coord> groupOrigin;
    for (std::size_t i = 0; i < order.size(); ++i)
        if (i == 0 || order[i].first != order[i - 1].first) {
            groupStart.push_back(i);
            groupOrigin.push_back(order[i].first);
        }
    groupStart.push_back(order.size());
    const auto groupAt = [&](const Coord& origin) -> std::ptrdiff_t {
        const auto it = std::lower_bound(groupOrigin.begin(), groupOrigin.end(), origin);
        return it != groupOrigin.end() && *it == origin ? it - groupOrigin.begin() : -1;
    };
    // The front and τ: the groups' leaves.
    // (Held by unique_ptr until the trees take them: a throwing task leaks none.)
    std::vector<std::unique_ptr<MaskLeaf>> frontLeaves(groupOrigin.size());
    std::vector<std::unique_ptr<TauLeaf>> tauLeaves(groupOrigin.size());
    tbb::parallel_for(std::size_t(0), groupOrigin.size(), [&](std::size_t g) {
        auto f = std::make_unique<MaskLeaf>(groupOrigin[g], false, false);
        auto t = std::make_unique<TauLeaf>(groupOrigin[g], 0, false);
        for (std::size_t i = groupStart[g]; i < groupStart[g + 1]; ++i) {
            const auto& [c, v] = front.points[order[i].second];
            f->setValueOn(c, true);
            t->setValueOn(c, v.tau);
        }
        frontLeaves[g] = std::move(f);
        tauLeaves[g] = std::move(t);
    });
    // φ: exact at the front points; Δg at their outside 6-neighbours, which close the band (their
    // φ is not tracked; a front point is inside, so no front point is among them). The leaves
    // of φ are the groups' and their face neighbours'.
    std::vector<Coord> phiOrigins;
    phiOrigins.reserve(groupOrigin.size() * 7);
    for (const Coord& o : groupOrigin) {
        phiOrigins.push_back(o);
        for (const Coord& d : neighbours6()) phiOrigins.push_back(o + Coord(8 * d.x(), 8 * d.y(), 8 * d.z()));
    }
    std::sort(phiOrigins.begin(), phiOrigins.end());
    phiOrigins.erase(std::unique(phiOrigins.begin(), phiOrigins.end()), phiOrigins.end());
    const auto frontBits = [&](const Coord& origin) {
        const std::ptrdiff_t g = groupAt(origin);
        Bits b{};
        if (g >= 0)
            for (int x = 0; x < 8; ++x)
                b.w[x] = frontLeaves[std::size_t(g)]->getValueMask().template getWord<std::uint64_t>(openvdb::Index(x));
        return b;
    };
    std::vector<std::unique_ptr<PhiLeaf>> phiLeaves(phiOrigins.size());
    tbb::parallel_for(std::size_t(0), phiOrigins.size(), [&](std::size_t l) {
        const Coord o = phiOrigins[l];
        // The band here: the points with a front point among their six face neighbours, not inside.
        BitNeighbourhood nb;
        nb.loadFacesWith(frontBits, o);
        Bits band{}, n;
        for (int d = 0; d < 6; ++d) {
            nb.neighbour(d, n);
            for (int x = 0; x < 8; ++x) band.w[x] |= n.w[x];
        }
        const Bits in = leafBits(inside.tree(), o);
        for (int x = 0; x < 8; ++x) band.w[x] &= ~in.w[x];
        const std::ptrdiff_t g = groupAt(o);
        if (g < 0 && !band.any()) return;
        auto leaf = std::make_unique<PhiLeaf>(o, background, false);
        for (int x = 0; x < 8; ++x)
            for (std::uint64_t b = band.w[x]; b; b &= b - 1) leaf->setValueOn(openvdb::Index((x << 6) | __builtin_ctzll(b)), voxelSize);
        if (g >= 0)
            for (std::size_t i = groupStart[std::size_t(g)]; i < groupStart[std::size_t(g) + 1]; ++i) {
                const auto& [c, v] = front.points[order[i].second];
                leaf->setValueOn(c, v.phi);
            }
        phiLeaves[l] = std::move(leaf);
    });
    for (auto& leaf : frontLeaves) out.front->tree().addLeaf(leaf.release());
    for (auto& leaf : tauLeaves) out.tau->tree().addLeaf(leaf.release());
    for (auto& leaf : phiLeaves)
        if (leaf) out.phi->tree().addLeaf(leaf.release());
    // The interior and exterior become tiles of ∓ background.
    openvdb::tools::signedFloodFill(out.phi->tree());
    for (auto* g : std::initializer_list<openvdb::GridBase*>{out.front.get(), out.tau.get(), out.phi.get()})
        g->insertMeta("step", openvdb::Int32Metadata(step));
    return out;
}

}  // namespace detail
}  // namespace engine
