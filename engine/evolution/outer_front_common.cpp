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

#include <algorithm>
#include <cmath>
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
    if (p.snapshotEvery < 0) throw InvalidInput("--snapshot-every must be ≥ 0");
}

InitialSphere initialSphere(const MaskGrid& region) {
    const CoordBBox box = region.evalActiveVoxelBoundingBox();
    if (box.empty()) throw InvalidInput("level set: the region M is empty");
    InitialSphere s;
    s.centre = (box.min().asVec3d() + box.max().asVec3d()) * 0.5;
    s.radiusVoxels = 0.5 * (box.max().asVec3d() - box.min().asVec3d()).length();
    return s;
}

namespace detail {

void checkInputs(const FrontInputs& in) {
    if (!in.chi || !in.boundary || !in.normals || !in.region || !in.capStart || !in.capEnd)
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
    out.phi = PhiGrid::create(float(2.0 * voxelSize));
    copyVolumeInfo(like, *out.phi, phiName);
    out.phi->setGridClass(openvdb::GRID_LEVEL_SET);
    auto frontAcc = out.front->getAccessor();
    auto tauAcc = out.tau->getAccessor();
    auto phiAcc = out.phi->getAccessor();
    auto insideAcc = inside.getConstAccessor();
    for (const auto& [c, v] : front.points) {
        frontAcc.setValueOn(c, true);
        tauAcc.setValue(c, v.tau);
        phiAcc.setValue(c, v.phi);
    }
    // Outside 6-neighbours of the front close the band (their φ is not tracked: Δg), then the
    // interior and exterior become tiles of ∓ background.
    for (const auto& [c, v] : front.points)
        for (const Coord& d : neighbours6()) {
            const Coord q = c + d;
            if (!insideAcc.isValueOn(q) && !phiAcc.isValueOn(q)) phiAcc.setValue(q, voxelSize);
        }
    openvdb::tools::signedFloodFill(out.phi->tree());
    for (auto* g : std::initializer_list<openvdb::GridBase*>{out.front.get(), out.tau.get(), out.phi.get()})
        g->insertMeta("step", openvdb::Int32Metadata(step));
    return out;
}

}  // namespace detail
}  // namespace engine
