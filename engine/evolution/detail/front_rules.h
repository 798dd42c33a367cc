// SPDX-License-Identifier: Apache-2.0
// Definitions the sparse engine and the dense reference must share bit for bit: the initial φ,
// the closed form of an interior point's φ, and the normal used for support.
#pragma once

#include "engine/core/grid_types.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

namespace engine::detail {

/// |p − c|² [voxels²] in the order of operations initialPhi() uses.
inline double squaredDistance(const Vec3d& centre, const Coord& p) {
    const double dx = double(p.x()) - centre[0], dy = double(p.y()) - centre[1], dz = double(p.z()) - centre[2];
    return dx * dx + dy * dy + dz * dz;
}

/// The squares (p_a − c_a)² of a leaf's 8 coordinates along each axis. A point's squared
/// distance summed from them, (dx² + dy²) + dz², is squaredDistance()'s bit for bit: the same
/// products and the same order of additions (no FMA contraction: -ffp-contract=off in
/// CMakeLists.txt). A unit test checks the order of the additions (FMA contraction it could
/// only catch on a target with FMA instructions, which x86-64-v2 lacks).
struct LeafAxisSquares {
    double sq[3][8];
    LeafAxisSquares(const Vec3d& centre, const Coord& origin) {
        for (int a = 0; a < 3; ++a)
            for (int i = 0; i < 8; ++i) {
                const double d = double(origin[a] + i) - centre[a];
                sq[a][i] = d * d;
            }
    }
    /// The squared distance of origin + (x, y, z), x, y, z in [0, 8).
    double at(int x, int y, int z) const { return sq[0][x] + sq[1][y] + sq[2][z]; }
};

/// φ(0) of a point at squared distance d2 from the centre. Non-decreasing in d2 (each operation
/// is monotone), which settledSquaredDistance() relies on.
inline float initialPhiOfSquaredDistance(double d2, double radiusVoxels, double voxelSizeMm) {
    return float(voxelSizeMm * (std::sqrt(d2) - radiusVoxels));
}

/// φ(0, p) = dis(p, c) − r [mm] (§4.2), evaluated in double, stored as float.
inline float initialPhi(const Vec3d& centre, double radiusVoxels, double voxelSizeMm, const Coord& p) {
    return initialPhiOfSquaredDistance(squaredDistance(centre, p), radiusVoxels, voxelSizeMm);
}

/// A run of z on one row of the grid: [lo, hi], empty when lo > hi.
struct ZRun {
    int lo = 1, hi = 0;
    bool empty() const { return lo > hi; }
};

/// The z in [zmin, zmax] of the row (x, y) where `below(φ(0))` holds, for a predicate that
/// holds up to some value of φ(0) (φ < L or φ ≤ L). φ(0) is computed in an order of operations
/// that never decreases as |z − c_z| grows, so the set is one run around c_z. It is found from
/// the analytic half-width at distance `reachVoxels` and settled with the rule itself: exactly
/// the z a voxel-by-voxel test would keep, at the cost of a few evaluations per row.
template <typename Below>
ZRun sphereRowRun(const Vec3d& centre, double radiusVoxels, double voxelSizeMm, int x, int y, int zmin, int zmax,
                  double reachVoxels, const Below& below) {
    ZRun run;
    if (zmin > zmax) return run;
    const auto holds = [&](int z) { return below(initialPhi(centre, radiusVoxels, voxelSizeMm, Coord(x, y, z))); };
    const int z0 = std::clamp(int(std::lround(centre[2])), zmin, zmax);  // where φ(0) is least
    if (!holds(z0)) return run;
    const double dx = double(x) - centre[0], dy = double(y) - centre[1];
    const double w2 = reachVoxels * reachVoxels - dx * dx - dy * dy;
    const double w = w2 > 0.0 ? std::sqrt(w2) : 0.0;
    int lo = std::clamp(int(std::ceil(centre[2] - w)), zmin, z0);
    while (lo > zmin && holds(lo - 1)) --lo;
    while (!holds(lo)) ++lo;  // stops at z0 at the latest
    int hi = std::clamp(int(std::floor(centre[2] + w)), z0, zmax);
    while (hi < zmax && holds(hi + 1)) ++hi;
    while (!holds(hi)) --hi;
    run.lo = lo;
    run.hi = hi;
    return run;
}

/// φ(t, p) of a point that has been inside and off the front for steps 0 … t−1: each step
/// adds γ unless −γ ≤ φ < 0 (§4.3, non-front points), one float addition at a time, exactly as
/// the dense evolution does. O(t): the definition, and the fallback of interiorPhi().
inline float interiorPhiByAdditions(float phi0, int steps, float gamma) {
    float phi = phi0;
    for (int s = 0; s < steps; ++s) {
        if (phi >= -gamma) break;  // −γ ≤ φ < 0 from now on: F = 0 forever
        phi = phi + gamma;
    }
    return phi;
}

/// The same value in O(1) when every one of those float additions is exact, which holds when γ
/// is a multiple of the unit in the last place of φ0 (e.g. γ = 0.5 mm and |φ0| < 2²² mm; not
/// for γ = 0.6 mm): φ0 and γ are then multiples of ulp(φ0), so is each partial sum, and each
/// is smaller in magnitude than φ0, hence representable. Then φ(t) = φ0 + n·γ exactly, n the
/// number of additions before φ ≥ −γ, computed in double (exact too: 24-bit multiples of one
/// power of two). Bit-identical to interiorPhiByAdditions() in every case (a unit test checks).
/// γ's part is computed once: the level set asks for about one value per point and step.
class InteriorPhi {
public:
    explicit InteriorPhi(float gamma) : mGamma(gamma) {
        int eg = 0;
        const double mg = std::frexp(double(gamma), &eg);  // γ = mg·2^eg, mg in [0.5, 1)
        const auto sig = static_cast<std::uint32_t>(std::ldexp(mg, 24));
        mPositive = gamma > 0.0f && sig != 0;
        mLowGamma = mPositive ? eg - 24 + __builtin_ctz(sig) : 0;  // lowest set bit of γ
        mInverse = mPositive ? 1.0 / double(gamma) : 0.0;
    }
    float operator()(float phi0, int steps) const {
        const float gamma = mGamma;
        if (!(phi0 < -gamma) || steps <= 0) return phi0;
        // ulp(φ0) = 2^(ep − 24) with φ0 = m·2^ep, m in [0.5, 1): ep from the float's exponent
        // field for a normal φ0 (|φ0| > γ > 0 here, so it is not zero), frexp otherwise.
        std::uint32_t bits;
        std::memcpy(&bits, &phi0, sizeof bits);
        const int field = int((bits >> 23) & 0xffu);
        int ep = field - 126;
        if (field == 0 || field == 0xff) std::frexp(double(phi0), &ep);
        if (!mPositive || mLowGamma < ep - 24) return interiorPhiByAdditions(phi0, steps, gamma);
        const double p0 = phi0, g = gamma;
        // Additions while φ < −γ: the smallest n with p0 + n·g ≥ −g, at most `steps` (the
        // estimate by 1/γ is settled by the two exact loops below).
        double n = std::ceil((-g - p0) * mInverse);
        if (n < 0.0) n = 0.0;
        while (n > 0.0 && p0 + (n - 1.0) * g >= -g) n -= 1.0;  // guard the division's rounding
        while (p0 + n * g < -g) n += 1.0;
        if (n > double(steps)) n = double(steps);
        return float(p0 + n * g);
    }

private:
    float mGamma;
    double mInverse = 0.0;
    bool mPositive = false;
    int mLowGamma = 0;
};

inline float interiorPhi(float phi0, int steps, float gamma) { return InteriorPhi(gamma)(phi0, steps); }

/// The least d2 ≥ 0 (a double) from which an interior point has settled by step `steps`:
/// interiorPhi(φ(0), steps) ≥ −γ, i.e. its φ stopped in [−γ, 0) and no longer depends on the
/// step. Exact: settling by a given step is monotone in φ(0) (float addition is monotone, so a
/// larger φ(0) stays ahead at every addition; the O(1) path of InteriorPhi gives the same bits
/// as the additions, a unit test checks it) and φ(0) is non-decreasing in d2, so the points
/// that have settled are those with d2 ≥ this value. Found by bisection over the bit patterns
/// of the non-negative doubles (ordered as integers), ~63 evaluations of the rule itself.
inline double settledSquaredDistance(const InteriorPhi& interior, float gamma, double radiusVoxels, double voxelSizeMm,
                                     int steps) {
    const auto settled = [&](double d2) {
        return !(interior(initialPhiOfSquaredDistance(d2, radiusVoxels, voxelSizeMm), steps) < -gamma);
    };
    const auto asDouble = [](std::uint64_t bits) {
        double d;
        std::memcpy(&d, &bits, sizeof d);
        return d;
    };
    std::uint64_t lo = 0, hi = 0x7ff0000000000000ull;  // 0 and +∞ (settled: φ(0) = +∞ is not < −γ)
    if (settled(0.0)) return 0.0;
    while (hi - lo > 1) {  // settled(lo) is false, settled(hi) true
        const std::uint64_t mid = lo + (hi - lo) / 2;
        (settled(asDouble(mid)) ? hi : lo) = mid;
    }
    return asDouble(hi);
}

/// The ball the support normal sums over: the offsets d with |d|² ≤ r² (r in voxels; r ≥ √3
/// holds the 3×3×3 block), listed as z-runs [−hz, hz] per (dx, dy).
struct NormalBall {
    struct Row {
        int dx, dy, hz;
    };
    int reach = 1;  ///< the largest |d| along an axis: n(p) reads the inside within this of p
    int radiusSquared = 3;
    std::vector<Row> rows;
    explicit NormalBall(double radiusVoxels) {
        radiusSquared = std::max(3, int(std::floor(radiusVoxels * radiusVoxels + 1e-9)));
        reach = int(std::floor(std::sqrt(double(radiusSquared)) + 1e-9));
        while ((reach + 1) * (reach + 1) <= radiusSquared) ++reach;
        while (reach * reach > radiusSquared) --reach;
        for (int dx = -reach; dx <= reach; ++dx)
            for (int dy = -reach; dy <= reach; ++dy) {
                const int left = radiusSquared - dx * dx - dy * dy;
                if (left < 0) continue;
                int hz = 0;
                while ((hz + 1) * (hz + 1) <= left) ++hz;
                rows.push_back({dx, dy, hz});
            }
    }
};

/// The unit normal of the inside set at p from its gradient over the ball, g = Σ d over the
/// offsets d of the ball with p + d inside (it points inwards); the same for every front point,
/// bone or air (docs/algorithm.md, "Normals").
inline Vec3f normalFromGradient(int gx, int gy, int gz) {
    const float x = float(gx), y = float(gy), z = float(gz);
    const float len = std::sqrt(x * x + y * y + z * z);
    return len > 0.0f ? Vec3f(x / len, y / len, z / len) : Vec3f(0.0f);
}

/// n(q)·n(p) > α, in a fixed order of operations.
inline bool aligned(const Vec3f& a, const Vec3f& b, float alpha) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] > alpha;
}

/// λ ≥ s with λ = supporting/total, λ = 1 for an empty W.
inline bool enoughSupport(std::uint32_t supporting, std::uint32_t total, double threshold) {
    return total == 0 || double(supporting) >= threshold * double(total);
}

}  // namespace engine::detail
