// SPDX-License-Identifier: Apache-2.0
// Cones of normals: a shortcut of the level set's Ŵ count that must never change its answer.
#pragma once

#include "engine/core/detail/leaf_bits.h"
#include "engine/core/grid_types.h"

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace engine::detail {

/// A cone that holds the directions of a set of normals: every one is within `halfAngle` of
/// `axis`. With it, n(q)·n(p) > α can be decided for all q of the set at once when n(p) is far
/// enough inside or outside the cone (the angle between directions is a metric), which saves
/// the Ŵ loop for most points of a smooth surface. The margin keeps the answer the same as the
/// float test's: see alignedForAll().
struct NormalCone {
    Vec3d axis{0.0};
    double halfAngle = 0.0;
    std::uint32_t count = 0;  ///< normals in the set (0: empty, bounds nothing)
    bool valid = true;        ///< false: a normal is not of unit length (e.g. zero): no bound
};

constexpr double kUnitTolerance = 1e-5;  ///< on |n|²
constexpr double kAngleMargin = 0.01;    ///< rad

inline bool unitLength(const Vec3f& n) {
    const double l2 = double(n[0]) * n[0] + double(n[1]) * n[1] + double(n[2]) * n[2];
    return l2 > 1.0 - kUnitTolerance && l2 < 1.0 + kUnitTolerance;
}

inline double angleBetween(const Vec3d& unitA, const Vec3d& b) {
    const double c = unitA.dot(b) / b.length();
    return std::acos(std::clamp(c, -1.0, 1.0));
}

/// The cone of the normals at `bits` (a leaf's 512 entries).
inline NormalCone coneOf(const Vec3f* normals, const Bits& bits) {
    NormalCone cone;
    Vec3d sum(0.0);
    for (int x = 0; x < 8; ++x)
        for (std::uint64_t b = bits.w[x]; b; b &= b - 1) {
            const Vec3f& n = normals[std::size_t((x << 6) | __builtin_ctzll(b))];
            if (!unitLength(n)) cone.valid = false;
            sum += Vec3d(n[0], n[1], n[2]);
            ++cone.count;
        }
    if (!cone.valid || cone.count == 0) return cone;
    const double len = sum.length();
    if (!(len > 1e-3 * double(cone.count))) {  // opposing normals: no useful axis
        cone.valid = false;
        return cone;
    }
    cone.axis = sum / len;
    double minDot = 1.0;
    for (int x = 0; x < 8; ++x)
        for (std::uint64_t b = bits.w[x]; b; b &= b - 1) {
            const Vec3f& n = normals[std::size_t((x << 6) | __builtin_ctzll(b))];
            const Vec3d d(n[0], n[1], n[2]);
            minDot = std::min(minDot, cone.axis.dot(d) / d.length());
        }
    cone.halfAngle = std::acos(std::clamp(minDot, -1.0, 1.0));
    return cone;
}

/// The cone of the union of cones.
inline NormalCone mergeCones(const NormalCone* const* cones, int n) {
    NormalCone out;
    Vec3d sum(0.0);
    for (int i = 0; i < n; ++i) {
        if (cones[i]->count == 0) continue;
        if (!cones[i]->valid) {
            out.valid = false;
            return out;
        }
        sum += cones[i]->axis * double(cones[i]->count);
        out.count += cones[i]->count;
    }
    if (out.count == 0) return out;
    const double len = sum.length();
    if (!(len > 1e-3 * double(out.count))) {
        out.valid = false;
        return out;
    }
    out.axis = sum / len;
    for (int i = 0; i < n; ++i)
        if (cones[i]->count) out.halfAngle = std::max(out.halfAngle, angleBetween(out.axis, cones[i]->axis) + cones[i]->halfAngle);
    return out;
}

/// For every normal q of the cone's set: +1 if n(q)·n(p) > α certainly holds in float (as
/// detail::aligned computes it), −1 if it certainly fails, 0 if the cone cannot tell. With unit
/// normals (|n|² within 1e−5 of 1) the float dot is within about 1e−5 of cos θ, θ the angle of
/// the directions; θ ≤ θ_p + halfAngle (resp. ≥ θ_p − halfAngle) by the triangle inequality,
/// and a margin of 0.01 rad moves cos θ away from α by at least 0.01²/2 = 5e−5.
/// θ_p (the angle of n(p) to the axis) is not computed: θ_p < t ⇔ cos θ_p > cos t for t in
/// [0, π], so the two bounds on θ_p become bounds on the dot with the axis, made once per cone
/// (the rounding of cos and of the dot, ~1e−16, is far inside the margin).
class ConeVerdict {
public:
    ConeVerdict() = default;  ///< tells nothing
    ConeVerdict(const NormalCone& cone, double acosAlpha) : mAxis(cone.axis), mUsable(cone.valid && cone.count > 0) {
        const double inner = acosAlpha - kAngleMargin - cone.halfAngle;  // θ_p below: all aligned
        const double outer = acosAlpha + kAngleMargin + cone.halfAngle;  // θ_p above: none
        mCosInner = inner > 0.0 ? std::cos(inner) : 2.0;                 // (2, −2: never)
        mCosOuter = outer < M_PI ? std::cos(outer) : -2.0;
    }
    int operator()(const Vec3f& np) const {
        if (!mUsable || !unitLength(np)) return 0;
        const Vec3d d(np[0], np[1], np[2]);
        const double c = std::clamp(mAxis.dot(d) / d.length(), -1.0, 1.0);
        if (c > mCosInner) return 1;
        if (c < mCosOuter) return -1;
        return 0;
    }

private:
    Vec3d mAxis{0.0};
    double mCosInner = 2.0, mCosOuter = -2.0;
    bool mUsable = false;
};

/// One verdict of ConeVerdict (for a cone asked once).
inline int alignedForAll(const NormalCone& cone, const Vec3f& np, double acosAlpha) {
    return ConeVerdict(cone, acosAlpha)(np);
}

}  // namespace engine::detail
