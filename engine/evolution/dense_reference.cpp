// SPDX-License-Identifier: Apache-2.0
// The dense reference of §4: plain arrays over the whole volume, serial, one loop per line of
// the paper's pseudo-code. The test oracle for the sparse engine and its performance baseline.
// It shares with the engine only the definitions it must agree on bit for bit: φ(0), the
// alignment test and the support normal's ball (detail/front_rules.h).
#include "engine/core/errors.h"
#include "engine/core/mask_ops.h"
#include "engine/core/volume_info.h"
#include "engine/evolution/detail/front_output.h"
#include "engine/evolution/detail/front_rules.h"
#include "engine/evolution/outer_front.h"

#include <cstdio>
#include <vector>

namespace engine {

namespace {

struct Dense {
    CoordBBox box;
    int nx, ny, nz;
    explicit Dense(const CoordBBox& b) : box(b), nx(b.dim().x()), ny(b.dim().y()), nz(b.dim().z()) {}
    std::size_t size() const { return std::size_t(nx) * std::size_t(ny) * std::size_t(nz); }
    bool contains(int x, int y, int z) const { return x >= 0 && y >= 0 && z >= 0 && x < nx && y < ny && z < nz; }
    std::size_t at(int x, int y, int z) const { return (std::size_t(x) * std::size_t(ny) + std::size_t(y)) * std::size_t(nz) + std::size_t(z); }
    Coord coord(int x, int y, int z) const { return box.min() + Coord(x, y, z); }
};

std::vector<std::uint8_t> denseMask(const Dense& d, const MaskGrid& g) {
    std::vector<std::uint8_t> out(d.size(), 0);
    auto acc = g.getConstAccessor();
    for (int x = 0; x < d.nx; ++x)
        for (int y = 0; y < d.ny; ++y)
            for (int z = 0; z < d.nz; ++z) out[d.at(x, y, z)] = acc.isValueOn(d.coord(x, y, z));
    return out;
}

}  // namespace

OuterFrontResult evolveOuterFrontDense(const FrontInputs& in, const OuterFrontParams& params, Progress& progress) {
    detail::checkInputs(in);
    const double h = uniformVoxelSize(*in.chi, "level set");
    const CoordBBox volume = volumeIndexBox(*in.chi);
    OuterFrontResult result;
    result.sphere = initialSphere(in);
    result.params = resolve(params, h, result.sphere.radiusVoxels * h);
    const ResolvedFrontParams& rp = result.params;
    const float gamma = float(rp.speedMm);
    const float alpha = float(rp.normalAlignment);
    const int k = rp.boxHalfWidth;  // ⌈δ/Δg⌉
    ProgressScope scope(progress, "level set (dense reference)");
    if (params.keepInitialPhi) result.phiInitial = detail::initialPhiGrid(*in.chi, result.sphere, h, volume);

    const Dense d(volume);
    const std::vector<std::uint8_t> chi = denseMask(d, *in.chi);
    std::vector<std::uint8_t> cap = denseMask(d, *in.capStart);
    {
        const std::vector<std::uint8_t> capEnd = denseMask(d, *in.capEnd);
        for (std::size_t i = 0; i < cap.size(); ++i) cap[i] = cap[i] || capEnd[i];
    }
    std::vector<std::uint8_t> watched(d.size(), 1);
    if (in.watch) watched = denseMask(d, *in.watch);
    const detail::NormalBall ball(rp.normalRadiusVoxels);

    // φ(0, p) = dis(p, c) − r; τ(0, p) = 0 (§4.2).
    std::vector<float> phi(d.size()), F(d.size());
    std::vector<int> tau(d.size(), 0), tauNext(d.size(), 0);
    for (int x = 0; x < d.nx; ++x)
        for (int y = 0; y < d.ny; ++y)
            for (int z = 0; z < d.nz; ++z)
                phi[d.at(x, y, z)] = detail::initialPhi(result.sphere.centre, result.sphere.radiusVoxels, h, d.coord(x, y, z));

    std::vector<std::uint8_t> front(d.size());
    std::vector<Vec3f> n(d.size());
    const auto inside = [&](int x, int y, int z) { return d.contains(x, y, z) && phi[d.at(x, y, z)] < 0.0f; };
    const auto takeSnapshot = [&](int step, const char* phiName, const char* tauName) {
        detail::FrontValues values;
        auto insideGrid = emptyMaskLike(*in.chi, "inside");
        auto acc = insideGrid->getAccessor();
        for (int x = 0; x < d.nx; ++x)
            for (int y = 0; y < d.ny; ++y)
                for (int z = 0; z < d.nz; ++z) {
                    const std::size_t i = d.at(x, y, z);
                    if (phi[i] < 0.0f) acc.setValueOn(d.coord(x, y, z), true);
                    if (front[i]) values.points.push_back({d.coord(x, y, z), {phi[i], tau[i]}});
                }
        detail::FrontOutput out = detail::buildFrontOutput(*in.chi, *insideGrid, values, float(h), step, phiName, tauName);
        return std::make_pair(out, insideGrid);
    };
    const auto computeFront = [&] {
        // Z(t) = {p : φ(p) < 0 and some 6-neighbour has φ ≥ 0}; outside the volume counts as φ ≥ 0.
        for (int x = 0; x < d.nx; ++x)
            for (int y = 0; y < d.ny; ++y)
                for (int z = 0; z < d.nz; ++z) {
                    const std::size_t i = d.at(x, y, z);
                    front[i] = inside(x, y, z) && (!inside(x + 1, y, z) || !inside(x - 1, y, z) || !inside(x, y + 1, z) ||
                                                   !inside(x, y - 1, z) || !inside(x, y, z + 1) || !inside(x, y, z - 1));
                }
    };

    int stall = 0, step = 0;
    bool reached = false;  // a watched voxel has changed sign (quiet steps count from then)
    for (; step < rp.maxIterations; ++step) {
        scope.throwIfCancelled();
        computeFront();
        if (params.snapshotEvery > 0 && step % params.snapshotEvery == 0) {
            char phiName[32], tauName[32];
            std::snprintf(phiName, sizeof phiName, "phi_%04d", step);
            std::snprintf(tauName, sizeof tauName, "tau_%04d", step);
            const auto snap = takeSnapshot(step, phiName, tauName);
            result.snapshots.push_back({step, snap.first.phi, snap.first.tau});
        }
        FrontStep stats;
        // n(p) of front points, bone and air alike: the inside set's own normal, Σ d over the
        // offsets d of the ball with p + d inside.
        for (int x = 0; x < d.nx; ++x)
            for (int y = 0; y < d.ny; ++y)
                for (int z = 0; z < d.nz; ++z) {
                    const std::size_t i = d.at(x, y, z);
                    if (!front[i]) continue;
                    if (chi[i]) ++stats.boneFront;
                    int g[3] = {0, 0, 0};
                    for (const auto& row : ball.rows)
                        for (int dz = -row.hz; dz <= row.hz; ++dz)
                            if (inside(x + row.dx, y + row.dy, z + dz)) {
                                g[0] += row.dx;
                                g[1] += row.dy;
                                g[2] += dz;
                            }
                    n[i] = detail::normalFromGradient(g[0], g[1], g[2]);
                }
        for (int x = 0; x < d.nx; ++x)
            for (int y = 0; y < d.ny; ++y)
                for (int z = 0; z < d.nz; ++z) {
                    const std::size_t i = d.at(x, y, z);
                    tauNext[i] = tau[i];
                    if (!front[i]) {
                        // for each grid point p ∉ Z(t): F = 0 if −γ ≤ φ < 0, else γ
                        F[i] = (-gamma <= phi[i] && phi[i] < 0.0f) ? 0.0f : gamma;
                        continue;
                    }
                    ++stats.front;
                    stats.frontWatched += watched[i];
                    if (cap[i]) {  // p ∈ Z(t) ∩ (C_s ∪ C_e)
                        F[i] = 0.0f;
                        tauNext[i] = 0;
                        continue;
                    }
                    // W: front points q ≠ p with D_max(p, q) ≤ ⌈δ/Δg⌉; Ŵ: those with χ(q) = χ(p)
                    // and n(q)·n(p) > α. An air point with no bone in W is in free space: λ = 1.
                    std::uint32_t w = 0, boneInW = 0, supported = 0;
                    for (int qx = x - k; qx <= x + k; ++qx)
                        for (int qy = y - k; qy <= y + k; ++qy)
                            for (int qz = z - k; qz <= z + k; ++qz) {
                                if (!d.contains(qx, qy, qz) || (qx == x && qy == y && qz == z)) continue;
                                const std::size_t j = d.at(qx, qy, qz);
                                if (!front[j]) continue;
                                ++w;
                                if (chi[j]) ++boneInW;
                                if (chi[j] == chi[i] && detail::aligned(n[j], n[i], alpha)) ++supported;
                            }
                    if (!chi[i] && boneInW == 0) supported = w;
                    const bool isBone = chi[i];
                    if (detail::enoughSupport(supported, w, rp.supportThreshold)) {  // λ ≥ 1/4
                        F[i] = isBone ? 0.0f : gamma;
                        tauNext[i] = 0;
                    } else if (tau[i] < rp.tauMax) {
                        F[i] = 0.0f;
                        tauNext[i] = tau[i] + 1;
                        ++stats.waiting;
                    } else {
                        F[i] = isBone ? gamma : 0.0f;
                        tauNext[i] = 0;
                    }
                }
        // φ(t+1) = φ(t) + F(t) (slip 1), τ(t+1); count points that left the inside.
        for (int x = 0; x < d.nx; ++x)
            for (int y = 0; y < d.ny; ++y)
                for (int z = 0; z < d.nz; ++z) {
                    const std::size_t i = d.at(x, y, z);
                    const bool wasInside = phi[i] < 0.0f;
                    phi[i] = phi[i] + F[i];
                    tau[i] = tauNext[i];
                    if (wasInside && phi[i] >= 0.0f) {
                        ++stats.flipped;
                        stats.flippedWatched += watched[i];
                    }
                }
        stats.supportComputed = stats.front;
        result.history.push_back(stats);
        reached = reached || stats.flippedWatched > 0;
        if (stats.flippedWatched == 0 && (reached || stats.flipped == 0)) {
            if (++stall >= rp.tauMax + 1) {
                result.converged = true;
                ++step;
                break;
            }
        } else {
            stall = 0;
        }
        scope.setFraction(double(step + 1) / double(rp.maxIterations));
    }
    result.iterations = step;
    computeFront();
    const auto final = takeSnapshot(result.iterations, "phi", "tau");
    result.phi = final.first.phi;
    result.front = final.first.front;
    result.tau = final.first.tau;
    result.inside = final.second;
    return result;
}

}  // namespace engine
