// SPDX-License-Identifier: Apache-2.0
#include "engine/volume/bone_mask.h"

#include "engine/core/errors.h"
#include "engine/core/mask_ops.h"
#include "engine/core/volume_info.h"

#include <openvdb/tools/Dense.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>

#include <cmath>
#include <sstream>
#include <vector>

namespace engine {

void validate(const ThresholdParams& params) {
    if (!std::isfinite(params.boneThreshold))
        throw InvalidInput("threshold: --threshold must be a finite number of HU");
}

ChiGrid::Ptr threshold(const CtGrid& ct, const ThresholdParams& params, Progress& progress) {
    validate(params);
    uniformVoxelSize(ct, "threshold");
    const CoordBBox volume = volumeIndexBox(ct);
    ProgressScope scope(progress, "threshold");

    auto chi = ChiGrid::create(false);
    copyVolumeInfo(ct, *chi, "chi");
    chi->setGridClass(openvdb::GRID_UNKNOWN);
    chi->tree().topologyUnion(ct.tree());
    chi->tree().voxelizeActiveTiles();
    const float rho0 = params.boneThreshold;
    // Background voxels (air) can never be bone as long as ρ0 is above the background value.
    const bool backgroundIsBone = ct.background() >= rho0;
    if (backgroundIsBone) {
        std::ostringstream msg;
        msg << "threshold: ρ0 = " << rho0 << " HU is at or below the CT background ("
            << ct.background() << " HU); everything would be bone";
        throw InvalidInput(msg.str());
    }
    const auto markBone = [&](MaskTree::LeafNodeType& leaf, std::size_t) {
        if (progress.stopRequested()) return;
        const auto* ctLeaf = ct.tree().probeConstLeaf(leaf.origin());
        for (auto it = leaf.beginValueOn(); it; ++it) {
            const bool isBone = ctLeaf && ctLeaf->getValue(it.pos()) >= rho0 &&
                                volume.isInside(it.getCoord());
            if (isBone)
                it.setValue(true);
            else
                it.setValueOff();
        }
    };
    openvdb::tree::LeafManager<MaskTree>(chi->tree()).foreach(markBone);
    scope.throwIfCancelled();
    openvdb::tools::pruneInactive(chi->tree());
    return chi;
}

MaskGrid::Ptr boundaryPoints(const ChiGrid& chi, Progress& progress) {
    ProgressScope scope(progress, "boundary");
    auto boundary = innerBoundary(chi, "boundary");
    scope.throwIfCancelled();
    return boundary;
}

namespace {

/// 1-D Gaussian taps for σ (radius ⌈2σ⌉), normalised.
std::vector<float> gaussianTaps(double sigma) {
    const int r = std::max(1, int(std::ceil(2.0 * sigma)));
    std::vector<float> w(std::size_t(2 * r + 1));
    double sum = 0.0;
    for (int i = -r; i <= r; ++i) {
        const double v = std::exp(-0.5 * double(i * i) / (sigma * sigma));
        w[std::size_t(i + r)] = float(v);
        sum += v;
    }
    for (auto& v : w) v = float(v / sum);
    return w;
}

}  // namespace

NormalGrid::Ptr boundaryNormals(const CtGrid& ct, const MaskGrid& where, const NormalParams& params,
                                Progress& progress) {
    if (!(params.smoothingVoxels > 0.0) || params.smoothingVoxels > 6.0)
        throw InvalidInput("normals: smoothing must be in (0, 6] voxels");
    ProgressScope scope(progress, "normals");
    const std::vector<float> taps = gaussianTaps(params.smoothingVoxels);
    const int r = int(taps.size() / 2);
    // Per leaf: a dense block of ρ with a border of r+1, smoothed separably, then central
    // differences at the leaf's voxels. Cost per leaf is a few thousand multiply-adds.
    using MaskLeaf = MaskTree::LeafNodeType;
    constexpr int kDim = int(MaskLeaf::DIM);
    const int border = r + 1;
    const int n = kDim + 2 * border;

    auto normals = NormalGrid::create(Vec3f(0.0f));
    copyVolumeInfo(where, *normals, "normal");
    normals->tree().topologyUnion(where.tree());
    normals->tree().voxelizeActiveTiles();
    using NormalLeaf = NormalGrid::TreeType::LeafNodeType;
    openvdb::tree::LeafManager<NormalGrid::TreeType> leaves(normals->tree());
    leaves.foreach([&](NormalLeaf& leaf, std::size_t) {
        if (progress.stopRequested()) return;
        const Coord o = leaf.origin() - Coord(border);
        std::vector<float> a(std::size_t(n * n * n)), b(a.size());
        const auto at = [n](int x, int y, int z) { return std::size_t((x * n + y) * n + z); };
        // ρ of the block (values of leaves, tiles or the background, as getValue gives them),
        // by OpenVDB's node-wise copy; Dense's default layout is ours: z fastest.
        openvdb::tools::Dense<float> block(CoordBBox(o, o + Coord(n - 1)), a.data());
        openvdb::tools::copyToDense(ct.tree(), block, /*serial=*/true);
        // Smooth along z (a → b), y (b → a), x (a → b). Only what the central differences at
        // the leaf's voxels read is computed: indices [border − 1, border + 8] on the axes
        // already smoothed, and for those every tap stays inside the block (border = r + 1),
        // so no tap is clamped — the same sums as smoothing the whole block.
        const int u0 = border - 1, u1 = border + kDim;  // needed range, inclusive
        for (int x = 0; x < n; ++x)
            for (int y = 0; y < n; ++y)
                for (int z = u0; z <= u1; ++z) {
                    float s = 0.0f;
                    for (int t = -r; t <= r; ++t) s += taps[std::size_t(t + r)] * a[at(x, y, z + t)];
                    b[at(x, y, z)] = s;
                }
        for (int x = 0; x < n; ++x)
            for (int y = u0; y <= u1; ++y)
                for (int z = u0; z <= u1; ++z) {
                    float s = 0.0f;
                    for (int t = -r; t <= r; ++t) s += taps[std::size_t(t + r)] * b[at(x, y + t, z)];
                    a[at(x, y, z)] = s;
                }
        for (int x = u0; x <= u1; ++x)
            for (int y = u0; y <= u1; ++y)
                for (int z = u0; z <= u1; ++z) {
                    float s = 0.0f;
                    for (int t = -r; t <= r; ++t) s += taps[std::size_t(t + r)] * a[at(x + t, y, z)];
                    b[at(x, y, z)] = s;
                }
        for (auto it = leaf.beginValueOn(); it; ++it) {
            const Coord l = it.getCoord() - o;
            const Vec3f g(0.5f * (b[at(l.x() + 1, l.y(), l.z())] - b[at(l.x() - 1, l.y(), l.z())]),
                          0.5f * (b[at(l.x(), l.y() + 1, l.z())] - b[at(l.x(), l.y() - 1, l.z())]),
                          0.5f * (b[at(l.x(), l.y(), l.z() + 1)] - b[at(l.x(), l.y(), l.z() - 1)]));
            const float len = g.length();
            it.setValue(len > 1e-3f ? g / len : Vec3f(0.0f));
        }
    });
    scope.throwIfCancelled();
    return normals;
}

}  // namespace engine
