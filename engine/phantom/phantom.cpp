// SPDX-License-Identifier: Apache-2.0
// CT phantoms with analytic ground truth: long bones with canal and foramina, bars, spheres,
// soft tissue, air, partial-volume blur and noise. Sampled slice by slice on demand.
#include "engine/phantom/phantom.h"

#include "engine/core/errors.h"

#include <nlohmann/json.hpp>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

namespace engine {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kFar = 1e9;
double radians(double deg) { return deg * kPi / 180.0; }

/// Unit vector tilted by `tiltDeg` from S towards the azimuth (from L towards P).
Vec3d tiltedAxis(double tiltDeg, double azimuthDeg) {
    const double t = radians(tiltDeg), a = radians(azimuthDeg);
    return Vec3d(std::sin(t) * std::cos(a), std::sin(t) * std::sin(a), std::cos(t));
}

/// Two unit vectors completing u to a right-handed frame (w, v, u).
void completeFrame(const Vec3d& u, Vec3d& w, Vec3d& v) {
    const Vec3d ref = std::abs(u[1]) < 0.9 ? Vec3d(0, 1, 0) : Vec3d(1, 0, 0);
    w = ref.cross(u);
    w.normalize();
    v = u.cross(w);
}

/// Smooth partial-volume profile: the fraction of a voxel at signed distance d covered by the
/// inside, for a Gaussian blur σ.
double coverage(double d, double sigma) {
    if (sigma <= 0.0) return d < 0.0 ? 1.0 : 0.0;
    const double x = d / sigma;
    if (x > 6.0) return 0.0;
    if (x < -6.0) return 1.0;
    return 0.5 * std::erfc(x / std::sqrt(2.0));
}

std::uint64_t splitmix(std::uint64_t x) {
    x += 0x9e3779b97f4a7c15ULL;
    x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
    x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
    return x ^ (x >> 31);
}

/// A standard normal sample from a hash (Irwin–Hall with 4 uniforms: fast and reproducible).
double hashedGaussian(std::uint64_t seed, std::int64_t i, std::int64_t j, std::int64_t k) {
    const std::uint64_t h = splitmix(seed ^ splitmix(std::uint64_t(i) * 0x100000001b3ULL ^
                                                     splitmix(std::uint64_t(j) * 0x9E3779B1ULL ^
                                                              splitmix(std::uint64_t(k)))));
    double sum = 0.0;
    for (int q = 0; q < 4; ++q) sum += double((h >> (16 * q)) & 0xffff) / 65535.0;
    return (sum - 2.0) * std::sqrt(3.0);  // variance of 4 U(0,1) is 1/3
}

struct Tube {
    LongBoneParams p;
    Vec3d u, w, v;
    double reach = 0.0;  ///< max radius + bend: beyond this from the chord, nothing happens

    Vec3d centre(double s) const {
        const double L = p.halfLengthMm;
        return p.centreMm + u * s + w * (p.bendMm * (1.0 - (s / L) * (s / L)));
    }
    Vec3d derivative(double s) const {
        const double L = p.halfLengthMm;
        return u + w * (-2.0 * p.bendMm * s / (L * L));
    }
    double outerRadius(double s) const {
        return p.outerRadiusMm * (1.0 + p.radiusVariation * std::sin(2.0 * kPi * s / p.wavelengthMm)) +
               p.taperPerMm * s;
    }
    /// The elliptic section's radius factor 1 + e·cos 2φ, φ measured from the bend direction.
    double sectionScale(double s, const Vec3d& offset) const {
        if (p.ellipticity == 0.0) return 1.0;
        Vec3d t = derivative(s);
        t.normalize();
        Vec3d ww = w - t * w.dot(t);
        ww.normalize();
        const Vec3d vv = t.cross(ww);
        return 1.0 + p.ellipticity * std::cos(2.0 * std::atan2(offset.dot(vv), offset.dot(ww)));
    }
    /// Closest axis station by Newton's method on (C(s) − x)·C'(s) = 0.
    double station(const Vec3d& x) const {
        double s = (x - p.centreMm).dot(u);
        if (p.bendMm == 0.0) return s;
        const double L = p.halfLengthMm;
        const Vec3d c2 = w * (-2.0 * p.bendMm / (L * L));
        for (int it = 0; it < 6; ++it) {
            const Vec3d d = centre(s) - x, d1 = derivative(s);
            const double f = d.dot(d1), df = d1.dot(d1) + d.dot(c2);
            if (df <= 0.0) break;
            const double step = f / df;
            s -= step;
            if (std::abs(step) < 1e-9) break;
        }
        return s;
    }
    double chordDistance(const Vec3d& x) const {
        const Vec3d d = x - p.centreMm;
        return (d - u * d.dot(u)).length();
    }
    struct Local {
        double s, radial, scale;
    };
    Local local(const Vec3d& x) const {
        const double s = station(x);
        const Vec3d d = x - centre(s);
        return {s, d.length(), sectionScale(s, d)};
    }
    double outerAt(const Local& l) const { return outerRadius(l.s) * l.scale; }
    double innerAt(const Local& l) const { return outerAt(l) - p.cortexMm; }
    Vec3d radialDirection(double s, double angleDeg) const {
        const double a = radians(angleDeg);
        Vec3d t = derivative(s);
        t.normalize();
        Vec3d ww = w - t * w.dot(t);
        ww.normalize();
        const Vec3d vv = t.cross(ww);
        return ww * std::cos(a) + vv * std::sin(a);
    }
    double holeDistance(const Vec3d& x) const {
        double best = kFar;
        for (const auto& h : p.holes) {
            const Vec3d c = centre(h.stationMm);
            const Vec3d e = radialDirection(h.stationMm, h.angleDeg);
            const double t = (x - c).dot(e);
            if (t < 0.0) continue;
            double d = (x - c - e * t).length() - 0.5 * h.diameterMm;
            // A blind pit: only the outermost depthMm of the cortex.
            if (h.depthMm > 0.0) d = std::max(d, (outerRadius(h.stationMm) - h.depthMm) - t);
            best = std::min(best, d);
        }
        return best;
    }
    bool beyondHead(const Local& l) const { return p.closedEnd && l.s > p.halfLengthMm; }
    /// Signed distance-like function to the outer envelope (< 0 inside; canal and holes count
    /// as inside); the tube continues past its ends, but a closed end is its head.
    double envelope(const Local& l, const Vec3d& x) const {
        if (beyondHead(l)) return (x - centre(p.halfLengthMm)).length() - outerRadius(p.halfLengthMm);
        return l.radial - outerAt(l);
    }
    double envelope(const Vec3d& x) const { return envelope(local(x), x); }
    /// The canal's axis at station s, less the bone's (0 unless the canal is eccentric).
    Vec3d canalShift(double s) const {
        return p.canalOffsetMm == 0.0 ? Vec3d(0.0) : radialDirection(s, p.canalOffsetAngleDeg) * p.canalOffsetMm;
    }
    /// < 0 inside the canal (a ball under a closed end's head).
    double canal(const Local& l, const Vec3d& x) const {
        if (beyondHead(l))
            return (x - centre(p.halfLengthMm) - canalShift(p.halfLengthMm)).length() -
                   (outerRadius(p.halfLengthMm) - p.cortexMm);
        if (p.canalOffsetMm == 0.0) return l.radial - innerAt(l);
        return (x - centre(l.s) - canalShift(l.s)).length() - innerAt(l);
    }
    bool withinLength(const Local& l) const { return l.s >= -p.halfLengthMm && (l.s <= p.halfLengthMm || p.closedEnd); }
    const Tube* avoid = nullptr;  ///< the first bone, when this one keeps p.clearanceMm from it
    /// Signed bone distance: tube wall minus canal minus holes, minus a socket and the clearance
    /// from the first bone (CSG with max/min).
    double boneDistance(const Vec3d& x, double margin) const {
        if (chordDistance(x) > reach + margin) return kFar;
        const Local l = local(x);
        if (!withinLength(l)) return kFar;
        double d = envelope(l, x);
        if (p.hasCanal) d = std::max(d, -canal(l, x));
        if (!p.holes.empty()) d = std::max(d, -holeDistance(x));
        if (p.socketRadiusMm > 0.0) d = std::max(d, p.socketRadiusMm - (x - p.socketCentreMm).length());
        if (avoid) d = std::max(d, p.clearanceMm - avoid->envelope(x));
        return d;
    }
};

}  // namespace

namespace {
void placeTouching(PhantomParams& p, double contactMm, double angleDeg);
void placeJoint(PhantomParams& p, double gapMm, double flexionDeg);
}  // namespace

void reshapePickedBone(PhantomParams& params, const BoneShape& shape) {
    if (shape.empty()) return;
    if (shape.barThicknessMm) {
        if (params.preset != "bar" || params.bars.empty())
            throw InvalidInput("--bar-thickness applies to the bar preset, not to '" + params.preset + "'");
        BarParams& b = params.bars[0];
        if (!(*shape.barThicknessMm > 0.0 && *shape.barThicknessMm <= 2.0 * b.halfWidthMm))
            throw InvalidInput("--bar-thickness must be positive and at most the bar's width (" +
                               formatNumber(2.0 * b.halfWidthMm) + " mm)");
        b.halfThicknessMm = 0.5 * *shape.barThicknessMm;
        // The picks on the flat face.
        const Vec3d u = tiltedAxis(b.tiltDeg, b.azimuthDeg);
        Vec3d w, v;
        completeFrame(u, w, v);
        const double s = (params.pickEndMm - params.pickStartMm).dot(u) * 0.5;
        params.pickStartMm = b.centreMm + u * -s + v * b.halfThicknessMm;
        params.pickEndMm = b.centreMm + u * s + v * b.halfThicknessMm;
        BoneShape rest = shape;
        rest.barThicknessMm.reset();
        if (rest.empty()) return;
    }
    if (params.longBones.empty() ||
        (params.preset != "long-bone" && params.preset != "curved-bone" && params.preset != "defect-bone" &&
         params.preset != "touching-bones" && params.preset != "joint"))
        throw InvalidInput("--radius, --radius-variation, --wavelength, --taper, --half-length, --bend, --ellipticity "
                           "and --pick-distance apply to the long-bone, curved-bone, defect-bone, touching-bones and "
                           "joint presets, not to '" + params.preset + "'");
    if (params.preset == "joint" && shape.halfLengthMm)
        throw InvalidInput("--half-length does not apply to the joint preset: the bone ends 3 mm past the end pick "
                           "(move it with --pick-distance)");
    LongBoneParams& bone = params.longBones[0];
    if (params.preset == "joint") bone.halfLengthMm = LongBoneParams().halfLengthMm;  // placeJoint ends it again
    const auto reach = [](const LongBoneParams& b) {
        return b.outerRadiusMm * (1.0 + std::abs(b.radiusVariation)) * (1.0 + std::abs(b.ellipticity)) +
               std::abs(b.bendMm);
    };
    const double before = reach(bone);
    const auto set = [](const std::optional<double>& v, bool ok, const char* what, double& field) {
        if (!v) return;
        if (!ok) throw InvalidInput(what);
        field = *v;
    };
    set(shape.radiusMm, shape.radiusMm && *shape.radiusMm > 0.0, "--radius must be a positive length in mm",
        bone.outerRadiusMm);
    set(shape.radiusVariation, shape.radiusVariation && *shape.radiusVariation >= 0.0 && *shape.radiusVariation <= 0.5,
        "--radius-variation must be 0..0.5 (a fraction of the radius)", bone.radiusVariation);
    set(shape.wavelengthMm, shape.wavelengthMm && *shape.wavelengthMm > 0.0, "--wavelength must be a positive length in mm",
        bone.wavelengthMm);
    set(shape.taperPerMm, shape.taperPerMm && std::abs(*shape.taperPerMm) <= 0.2,
        "--taper must be within ±0.2 mm of radius per mm", bone.taperPerMm);
    set(shape.halfLengthMm, shape.halfLengthMm && *shape.halfLengthMm > 0.0, "--half-length must be a positive length in mm",
        bone.halfLengthMm);
    set(shape.bendMm, shape.bendMm && std::abs(*shape.bendMm) <= bone.halfLengthMm,
        "--bend must be within ± the bone's half length", bone.bendMm);
    set(shape.ellipticity, shape.ellipticity && std::abs(*shape.ellipticity) <= 0.5, "--ellipticity must be within ±0.5",
        bone.ellipticity);
    double station = params.pickStationMm;
    if (shape.pickDistanceMm) {
        if (!(*shape.pickDistanceMm > 0.0)) throw InvalidInput("--pick-distance must be a positive length in mm");
        station = 0.5 * *shape.pickDistanceMm;
    }
    if (!(station < bone.halfLengthMm))
        throw InvalidInput("the picks (±" + formatNumber(station) + " mm) must lie within the bone's half length (" +
                           formatNumber(bone.halfLengthMm) + " mm): give a larger --half-length or --pick-distance below it");
    const double minRadius = bone.outerRadiusMm * (1.0 - bone.radiusVariation) * (1.0 - std::abs(bone.ellipticity)) -
                             std::abs(bone.taperPerMm) * bone.halfLengthMm;
    if (bone.hasCanal && !(bone.cortexMm < minRadius))
        throw InvalidInput("the bone's smallest outer radius (" + formatNumber(minRadius) + " mm) must exceed its cortex (" +
                           formatNumber(bone.cortexMm) + " mm): give a larger --radius, a smaller --taper or a shorter "
                           "--half-length, or a thinner --cortex");
    if (params.longBones.size() > 1) {  // keep the neighbour's gap
        LongBoneParams& other = params.longBones[1];
        Vec3d away = other.centreMm - bone.centreMm;
        away.normalize();
        other.centreMm += away * std::max(0.0, reach(bone) - before);
    }
    params.pickStationMm = station;
    params.pickStartMm = pointOnOuterWall(bone, -station);
    params.pickEndMm = pointOnOuterWall(bone, station);
    if (shape.contactLengthMm) {
        if (params.preset != "touching-bones")
            throw InvalidInput("--contact-length applies to the touching-bones preset, not to '" + params.preset + "'");
        if (!(*shape.contactLengthMm >= 0.0 && *shape.contactLengthMm <= 20.0))
            throw InvalidInput("--contact-length must be 0..20 mm");
        placeTouching(params, *shape.contactLengthMm, 45.0);
    } else if (params.preset == "touching-bones" && params.longBones.size() > 1) {
        placeTouching(params, params.contactLengthMm, 45.0);  // follow the reshaped bone
    }
    if (shape.jointGapMm || shape.flexionDeg) {
        if (params.preset != "joint")
            throw InvalidInput("--joint-gap and --flexion apply to the joint preset, not to '" + params.preset + "'");
        if (shape.jointGapMm && !(*shape.jointGapMm >= 0.0 && *shape.jointGapMm <= 3.0))
            throw InvalidInput("--joint-gap must be 0..3 mm");
        if (shape.flexionDeg && !(*shape.flexionDeg >= 0.0 && *shape.flexionDeg <= 60.0))
            throw InvalidInput("--flexion must be 0..60 degrees");
    }
    if (params.preset == "joint" && params.longBones.size() > 1)  // follow the reshaped bone
        placeJoint(params, shape.jointGapMm.value_or(params.jointGapMm), shape.flexionDeg.value_or(params.flexionDeg));
}

Vec3d pointOnOuterWall(const LongBoneParams& bone, double station, double angleDeg) {
    Tube t;
    t.p = bone;
    t.u = tiltedAxis(bone.tiltDeg, bone.azimuthDeg);
    completeFrame(t.u, t.w, t.v);
    if (bone.bendAngleDeg != 0.0) {  // as the Phantom turns the bend plane
        const double a = radians(bone.bendAngleDeg);
        const Vec3d w = t.w * std::cos(a) + t.v * std::sin(a);
        t.v = t.u.cross(w);
        t.w = w;
    }
    const Vec3d e = t.radialDirection(station, angleDeg);
    return t.centre(station) + e * (t.outerRadius(station) * t.sectionScale(station, e));
}

namespace {

struct Bar {
    BarParams p;
    Vec3d u, w, v;
    double distance(const Vec3d& x) const {
        const Vec3d d = x - p.centreMm;
        const Vec3d q(std::abs(d.dot(w)) - p.halfWidthMm,
                      std::abs(d.dot(v)) - (p.halfThicknessMm > 0.0 ? p.halfThicknessMm : p.halfWidthMm),
                      std::abs(d.dot(u)) - p.halfLengthMm);
        const Vec3d qp(std::max(q[0], 0.0), std::max(q[1], 0.0), std::max(q[2], 0.0));
        return qp.length() + std::min(std::max({q[0], q[1], q[2]}), 0.0);
    }
};

double sphereDistance(const SphereParams& s, const Vec3d& x) {
    const double r = (x - s.centreMm).length();
    double d = r - s.radiusMm;
    if (s.shellMm > 0.0) d = std::max(d, (s.radiusMm - s.shellMm) - r);
    return d;
}

nlohmann::json toJson(const Vec3d& v) { return nlohmann::json::array({v[0], v[1], v[2]}); }

}  // namespace

struct Phantom::Impl {
    std::vector<Tube> tubes;
    std::vector<Bar> bars;
    Vec3d origin;
    openvdb::Mat3d direction;
    double margin = 0.0;  ///< distance beyond which edges have no effect (6σ + a voxel)
    std::vector<openvdb::BBoxd> tubeBoxes;  ///< LPS boxes outside which a tube has no effect

    /// ρ without noise at x, from the given tubes only (the others must have no effect at x).
    /// `edge`, if given, receives a lower bound on the distance from x to the nearest edge
    /// (bone, canal, body, bead), where ρ changes; beyond 6σ of every edge ρ is constant.
    double hu(const PhantomParams& P, const Vec3d& x, const std::vector<const Tube*>& near, double* edge = nullptr) const {
        double nearest = kFar;
        double base = P.softTissueHu;
        if (P.bodySemiAxisLMm > 0.0 && P.bodySemiAxisPMm > 0.0) {
            const double e = std::hypot(x[0] / P.bodySemiAxisLMm, x[1] / P.bodySemiAxisPMm);
            const double d = (e - 1.0) * std::min(P.bodySemiAxisLMm, P.bodySemiAxisPMm);
            base = P.airHu + (P.softTissueHu - P.airHu) * coverage(d, P.blurMm);
            nearest = std::abs(d);
        }
        double boneD = kFar;
        for (const Tube* t : near) {
            if (t->chordDistance(x) > t->reach + margin) continue;
            if (t->p.hasCanal) {
                const Tube::Local l = t->local(x);
                if (t->withinLength(l)) {
                    const double d = t->canal(l, x);
                    base += (P.marrowHu - base) * coverage(d, P.blurMm);
                    nearest = std::min(nearest, std::abs(d));
                }
            }
            boneD = std::min(boneD, t->boneDistance(x, margin));
        }
        for (const auto& b : bars) boneD = std::min(boneD, b.distance(x));
        for (const auto& s : P.spheres) boneD = std::min(boneD, sphereDistance(s, x));
        nearest = std::min(nearest, std::abs(boneD));
        double v = base + (P.boneHu - base) * coverage(boneD, P.blurMm);
        if (P.hasBead) {
            const double d = (x - P.beadCentreMm).length() - P.beadRadiusMm;
            v += (P.beadHu - v) * coverage(d, P.blurMm);
            nearest = std::min(nearest, std::abs(d));
        }
        if (edge) *edge = nearest;
        return v;
    }

    /// ρ of voxel (i, j, k) without noise, by the phantom's sampling. A box sample is the mean
    /// of 4 × 4 × 4 points spread over the voxel where an edge may lie within it (the distance
    /// bounds are those of CSG on radial distances: a safety factor covers their slope), else
    /// the centre's value, which the whole box then shares.
    double voxelHu(const PhantomParams& P, const VolumeGeometry& g, std::int64_t i, std::int64_t j, std::int64_t k,
                   const std::vector<const Tube*>& near) const {
        const Vec3d centre{double(i), double(j), double(k)};
        if (P.sampling == PhantomSampling::Point) return double(float(hu(P, g.indexToWorld(centre), near)));
        double edge = 0.0;
        const double atCentre = hu(P, g.indexToWorld(centre), near, &edge);
        const double halfDiagonal = 0.5 * P.spacingMm.length();
        if (edge > 1.5 * halfDiagonal + 6.0 * P.blurMm) return double(float(atCentre));
        constexpr int n = 4;
        double sum = 0.0;
        for (int a = 0; a < n; ++a)
            for (int b = 0; b < n; ++b)
                for (int c = 0; c < n; ++c) {
                    const Vec3d offset((a + 0.5) / n - 0.5, (b + 0.5) / n - 0.5, (c + 0.5) / n - 0.5);
                    sum += hu(P, g.indexToWorld(centre + offset), near);
                }
        return double(float(sum / double(n * n * n)));
    }
};

namespace {
/// The stored value: ρ plus noise, rounded to whole HU if asked.
float finishSample(const PhantomParams& P, double hu, std::int64_t i, std::int64_t j, std::int64_t k) {
    if (P.noiseHu > 0.0) hu += P.noiseHu * hashedGaussian(P.seed, i, j, k);
    if (P.integerHu) hu = std::nearbyint(hu);
    return float(hu);
}
}  // namespace

std::vector<std::string> phantomPresetNames() {
    return {"long-bone", "curved-bone", "defect-bone", "touching-bones", "joint", "bar", "sphere", "hollow-sphere", "full-body"};
}

void phantomPresetDefaultGrid(const std::string& preset, std::int64_t dims[3], Vec3d& spacingMm) {
    if (preset == "full-body") {
        dims[0] = 512;
        dims[1] = 512;
        dims[2] = 2000;
        spacingMm = Vec3d(0.8, 0.8, 1.0);
    } else {
        dims[0] = 128;
        dims[1] = 128;
        dims[2] = 160;
        spacingMm = Vec3d(0.6);
    }
}

namespace {
/// The full-body preset: a body along S (head at +S) with a skull-like shell, a spine-like
/// column, rib-like arcs, humeri, a pelvis-like ring, femora and tibiae (long bones with canals
/// and foramina). Sizes are fractions of the volume, so any grid gives the same anatomy.
void addFullBody(PhantomParams& p, const Vec3d& extent, const Vec3d& spacingMm) {
    const double lateral = std::min(extent[0], extent[1]);
    const double Z = extent[2];
    const double voxel = std::max({spacingMm[0], spacingMm[1], spacingMm[2]});
    // Bone sizes follow the body's width, but never thinner than a few voxels.
    const double scale = lateral / 409.0;
    const auto mm = [&](double v, double voxels) { return std::max(v * scale, voxels * voxel); };
    p.bodySemiAxisLMm = 0.46 * extent[0];
    p.bodySemiAxisPMm = 0.30 * extent[1];
    // Foramina of 1.2–1.5 voxels (at least 1–1.4 mm) and δ twice the widest: bridged with a
    // margin at every sampling (at 3 voxels per δ the rasterised holes come too close to δ).
    const double smallHole = std::max(1.0, 1.2 * voxel), middleHole = std::max(1.4, 1.5 * voxel);
    p.suggestedHoleDiameterMm = std::max(2.5, 2.0 * middleHole);

    const auto longBone = [&](Vec3d centre, double halfLength, double radius, double cortex, double tilt,
                              double azimuth) {
        LongBoneParams b;
        b.centreMm = centre;
        b.halfLengthMm = halfLength;
        b.outerRadiusMm = radius;
        b.cortexMm = cortex;
        b.tiltDeg = tilt;
        b.azimuthDeg = azimuth;
        b.wavelengthMm = std::max(60.0, 1.6 * halfLength);
        b.radiusVariation = 0.05;
        return b;
    };
    // Femora (the left one first: the picked bone), tibiae, humeri: x > 0 is the patient's left.
    const double legX = 0.10 * lateral;
    LongBoneParams femurL = longBone(Vec3d(legX, 0.0, -0.20 * Z), 0.10 * Z, mm(13.0, 6.0), mm(4.5, 2.5), 5.0, 180.0);
    const double femurStation = 0.5 * femurL.halfLengthMm;
    femurL.holes = {{-0.5 * femurStation, 150.0, smallHole},
                    {0.0, 220.0, middleHole},
                    {0.5 * femurStation, 300.0, smallHole}};
    LongBoneParams femurR = femurL;
    femurR.centreMm[0] = -legX;
    femurR.azimuthDeg = 0.0;
    femurR.holes = {{0.2 * femurStation, 40.0, smallHole}};
    LongBoneParams tibiaL = longBone(Vec3d(legX * 0.9, -0.01 * lateral, -0.40 * Z), 0.085 * Z, mm(11.0, 4.0),
                                     mm(4.0, 1.5), 2.0, 180.0);
    tibiaL.holes = {{0.1 * tibiaL.halfLengthMm, 200.0, smallHole}};
    LongBoneParams tibiaR = tibiaL;
    tibiaR.centreMm[0] = -tibiaL.centreMm[0];
    tibiaR.azimuthDeg = 0.0;
    const double armX = 0.33 * lateral;
    LongBoneParams humerusL = longBone(Vec3d(armX, 0.02 * lateral, 0.20 * Z), 0.07 * Z, mm(10.0, 3.5), mm(3.5, 1.2),
                                       4.0, 0.0);
    humerusL.holes = {{-0.2 * humerusL.halfLengthMm, 90.0, smallHole}};
    LongBoneParams humerusR = humerusL;
    humerusR.centreMm[0] = -armX;
    humerusR.azimuthDeg = 180.0;
    p.longBones = {femurL, femurR, tibiaL, tibiaR, humerusL, humerusR};

    // Spine: vertebral bodies (solid short tubes along S) with disc gaps, behind the body centre.
    const double spineY = 0.16 * lateral;
    const double top = 0.33 * Z, bottom = 0.02 * Z;
    const double vertebra = 0.012 * Z, disc = 0.004 * Z;
    for (double z = top; z - vertebra > bottom; z -= vertebra + disc) {
        LongBoneParams v = longBone(Vec3d(0.0, spineY, z - 0.5 * vertebra), 0.5 * vertebra, mm(16.0, 4.0), 0.0, 0.0, 0.0);
        v.hasCanal = false;
        v.radiusVariation = 0.0;
        p.longBones.push_back(v);
    }
    // Ribs: arcs in axial planes from the spine around to the front, one per level and side
    // (solid thin tubes whose axis runs along P and bends towards ±L).
    for (int level = 0; level < 12; ++level) {
        const double z = 0.30 * Z - level * 0.014 * Z;
        for (const double side : {1.0, -1.0}) {
            LongBoneParams r = longBone(Vec3d(side * 0.02 * lateral, 0.0, z), 0.16 * lateral, mm(4.5, 2.5), 0.0, 90.0,
                                        90.0);
            r.hasCanal = false;
            r.radiusVariation = 0.0;
            r.bendMm = (0.20 + 0.01 * (6 - std::abs(level - 5))) * lateral;
            r.bendAngleDeg = side > 0 ? 90.0 : -90.0;
            p.longBones.push_back(r);
        }
    }
    // Pelvis: a ring of two arcs (along P, bending towards ±L) around the sacrum's level.
    for (const double side : {1.0, -1.0}) {
        LongBoneParams r = longBone(Vec3d(0.0, 0.02 * lateral, -0.005 * Z), 0.13 * lateral, mm(9.0, 3.0), mm(3.0, 1.2),
                                    90.0, 90.0);
        r.radiusVariation = 0.0;
        r.bendMm = 0.17 * lateral;
        r.bendAngleDeg = side > 0 ? 90.0 : -90.0;
        p.longBones.push_back(r);
    }
    // Skull: a hollow shell above the spine.
    SphereParams skull;
    skull.radiusMm = std::min(0.045 * Z, 0.24 * lateral);
    skull.centreMm = Vec3d(0.0, 0.02 * lateral, top + 0.02 * Z + skull.radiusMm);
    skull.shellMm = mm(7.0, 3.0);
    p.spheres.push_back(skull);
    // The bead (a small dense landmark) in the abdomen, away from the femur: a tiny ball between
    // the cutting planes erodes step after step and keeps the level set from settling.
    p.beadCentreMm = Vec3d(0.15 * lateral, -0.15 * lateral, 0.08 * Z);
}
}  // namespace

namespace {
/// The neighbouring long bone turned by `angleDeg` about the line between the two axes and moved
/// in until the analytic surfaces overlap over `contactMm` along the picked bone at its station 0
/// (between the picks). Two crossing cylinders at axis distance D = r₁ + r₂ − ε overlap where
/// ε > s² sin²α / (2D), so ε = (contact · sin α / 2)² / (2D). Partial volume joins them over a
/// longer stretch at the threshold, as a real contact does.
/// An end-to-end joint: the picked bone ends 3 mm past the end pick in a rounded head; its
/// partner, flexed by `flexionDeg` towards the bone's 0° side (the picks lie at 90°), holds the
/// head in a socket 2 mm wider than the head and `gapMm` from it on the partner's axis (the
/// contact). The partner is 4 mm wider than the head, so its rim reaches back beside the neck,
/// into the slab between the planes; nowhere does it come nearer than the gap to the picked bone.
void placeJoint(PhantomParams& p, double gapMm, double flexionDeg) {
    LongBoneParams& bone = p.longBones[0];
    LongBoneParams& other = p.longBones[1];
    bone.closedEnd = true;
    bone.halfLengthMm = p.pickStationMm + 3.0;
    const double L = bone.halfLengthMm;
    const Vec3d u1 = tiltedAxis(bone.tiltDeg, bone.azimuthDeg);
    Vec3d w, v;
    completeFrame(u1, w, v);
    const Vec3d t1 = (u1 + w * (-2.0 * bone.bendMm / L)).unit();  // the axis' tangent at the head
    const Vec3d head = bone.centreMm + u1 * L;
    const double radius = bone.outerRadiusMm * (1.0 + bone.radiusVariation * std::sin(2.0 * kPi * L / bone.wavelengthMm)) +
                          bone.taperPerMm * L;
    const Vec3d e = (w - t1 * w.dot(t1)).unit();
    const double a = radians(flexionDeg);
    const Vec3d u2 = t1 * std::cos(a) + e * std::sin(a);
    constexpr double kMismatch = 2.0;
    other = LongBoneParams();
    other.hasCanal = false;  // an epiphysis: cancellous bone above the threshold throughout
    other.radiusVariation = 0.0;
    other.outerRadiusMm = radius + 4.0;
    other.socketRadiusMm = radius + kMismatch;
    other.socketCentreMm = head - u2 * (kMismatch - gapMm);
    other.clearanceMm = gapMm;
    other.halfLengthMm = 200.0;
    other.centreMm = other.socketCentreMm + u2 * other.halfLengthMm;
    other.tiltDeg = std::acos(std::clamp(u2[2], -1.0, 1.0)) / radians(1.0);
    other.azimuthDeg = std::atan2(u2[1], u2[0]) / radians(1.0);
    p.jointGapMm = gapMm;
    p.flexionDeg = flexionDeg;
    p.contactLps = head + u2 * (radius + 0.5 * gapMm);
}

void placeTouching(PhantomParams& p, double contactMm, double angleDeg) {
    LongBoneParams& bone = p.longBones[0];
    LongBoneParams& other = p.longBones[1];
    const Vec3d u1 = tiltedAxis(bone.tiltDeg, bone.azimuthDeg);
    Vec3d e = other.centreMm - bone.centreMm;
    e -= u1 * e.dot(u1);
    e.normalize();
    const double a = radians(angleDeg);
    const Vec3d u2 = u1 * std::cos(a) + e.cross(u1) * std::sin(a);
    other.tiltDeg = std::acos(std::clamp(u2[2], -1.0, 1.0)) / radians(1.0);
    other.azimuthDeg = std::atan2(u2[1], u2[0]) / radians(1.0);
    other.bendMm = 0.0;
    other.radiusVariation = 0.0;
    other.holes.clear();
    const double D0 = bone.outerRadiusMm + other.outerRadiusMm;
    const double half = 0.5 * contactMm * std::sin(a);
    const double overlap = half * half / (2.0 * D0);
    other.centreMm = bone.centreMm + e * (D0 - overlap);
    p.contactLengthMm = contactMm;
    p.contactLps = bone.centreMm + e * bone.outerRadiusMm;
}
}  // namespace

PhantomParams phantomPreset(const std::string& preset, const std::int64_t dims[3],
                            const Vec3d& spacingMm) {
    PhantomParams p;
    p.preset = preset;
    for (int a = 0; a < 3; ++a) p.dims[a] = dims[a];
    p.spacingMm = spacingMm;
    const Vec3d extent(double(dims[0] - 1) * spacingMm[0], double(dims[1] - 1) * spacingMm[1],
                       double(dims[2] - 1) * spacingMm[2]);
    const double lateral = std::min(extent[0], extent[1]);
    p.beadCentreMm = Vec3d(-0.32 * extent[0], 0.30 * extent[1], 0.1 * extent[2]);
    p.beadRadiusMm = std::max(1.5, 2.0 * std::max({spacingMm[0], spacingMm[1], spacingMm[2]}));
    // Partial volume follows the coarsest sampling (a thick slice integrates over its thickness).
    p.blurMm = std::max(p.blurMm, 0.45 * std::max({spacingMm[0], spacingMm[1], spacingMm[2]}));
    // The body: soft tissue in an elliptic cylinder, air around it (background in the grid).
    p.bodySemiAxisLMm = 0.47 * extent[0];
    p.bodySemiAxisPMm = 0.45 * extent[1];

    if (preset == "full-body") {
        addFullBody(p, extent, spacingMm);
        const double station = 0.5 * p.longBones[0].halfLengthMm;
        p.pickStartMm = pointOnOuterWall(p.longBones[0], -station);
        p.pickEndMm = pointOnOuterWall(p.longBones[0], station);
        return p;
    }
    if (preset == "sphere" || preset == "hollow-sphere") {
        SphereParams s;
        s.radiusMm = 0.3 * std::min(lateral, extent[2]);
        if (preset == "hollow-sphere") s.shellMm = 0.3 * s.radiusMm;
        p.spheres.push_back(s);
        p.pickStartMm = s.centreMm + Vec3d(0, 0, -0.5 * s.radiusMm);
        p.pickEndMm = s.centreMm + Vec3d(0, 0, 0.5 * s.radiusMm);
        p.beadCentreMm = Vec3d(-0.4 * extent[0], 0.4 * extent[1], 0.4 * extent[2]);
        return p;
    }
    if (preset == "bar") {
        BarParams b;
        b.halfWidthMm = 0.14 * lateral;
        b.tiltDeg = 20.0;
        p.bars.push_back(b);
        const Vec3d u = tiltedAxis(b.tiltDeg, b.azimuthDeg);
        Vec3d w, v;
        completeFrame(u, w, v);
        const double s = 0.28 * extent[2] / std::cos(radians(b.tiltDeg));
        p.pickStartMm = u * -s + w * b.halfWidthMm;
        p.pickEndMm = u * s + w * b.halfWidthMm;
        return p;
    }
    if (preset != "long-bone" && preset != "curved-bone" && preset != "defect-bone" && preset != "touching-bones" &&
        preset != "joint") {
        std::string names;
        for (const auto& n : phantomPresetNames()) names += " " + n;
        throw InvalidInput("phantom: unknown preset '" + preset + "' (known:" + names + ")");
    }

    LongBoneParams bone;
    bone.outerRadiusMm = std::min(11.0, 0.16 * lateral);
    bone.cortexMm = 0.32 * bone.outerRadiusMm;
    bone.wavelengthMm = std::max(60.0, 0.9 * extent[2]);
    if (preset == "curved-bone") {
        bone.bendMm = 0.1 * extent[2];
        bone.taperPerMm = -0.02;
        bone.halfLengthMm = 0.75 * extent[2];
    }
    LongBoneParams second;
    second.outerRadiusMm = 0.45 * bone.outerRadiusMm;
    second.cortexMm = 0.45 * second.outerRadiusMm;
    second.radiusVariation = 0.0;
    // Wider than 2δ (δ the suggested hole diameter), so the level set may pass between the bones.
    const double voxelMax = std::max({spacingMm[0], spacingMm[1], spacingMm[2]});
    const double gap = std::max(0.7 * bone.outerRadiusMm, 3.0 * std::max(2.5, 1.25 * std::max(1.4, 2.0 * voxelMax)));
    // Place both bones symmetrically about the volume centre, along L.
    const double separation = bone.outerRadiusMm + gap + second.outerRadiusMm;
    bone.centreMm = Vec3d(-0.35 * separation, -0.1 * separation, 0.0);
    second.centreMm = bone.centreMm + Vec3d(separation, 0.0, 0.0);
    second.tiltDeg = bone.tiltDeg;
    second.azimuthDeg = bone.azimuthDeg;
    second.bendMm = bone.bendMm;
    second.halfLengthMm = bone.halfLengthMm;

    const double pickStation = 0.26 * extent[2] / std::cos(radians(bone.tiltDeg));
    // Foramina between the picks, away from the pick meridian (pick angle 90°, the hole angles
    // face the open side of the bone, not its neighbour at angle 0°).
    const double voxel = std::max({spacingMm[0], spacingMm[1], spacingMm[2]});
    const double smallHole = std::max(1.0, 1.6 * voxel);
    bone.holes = {{-0.45 * pickStation, 150.0, smallHole},
                  {0.0, 220.0, std::max(1.4, 2.0 * voxel)},
                  {0.45 * pickStation, 300.0, smallHole}};
    // δ: a quarter wider than the widest foramen (and at least 2.5 mm).
    p.suggestedHoleDiameterMm = std::max(2.5, 1.25 * std::max(1.4, 2.0 * voxel));
    if (preset == "defect-bone")
        bone.holes.push_back({0.1 * pickStation, 270.0, std::max(8.0, 2.6 * p.suggestedHoleDiameterMm)});
    p.longBones = {bone, second};

    p.pickStationMm = pickStation;
    p.pickStartMm = pointOnOuterWall(bone, -pickStation);
    p.pickEndMm = pointOnOuterWall(bone, pickStation);
    if (preset == "touching-bones") placeTouching(p, 3.0, 45.0);
    if (preset == "joint") placeJoint(p, 0.5, 25.0);
    return p;
}

Phantom::Phantom(PhantomParams params) : mImpl(std::make_unique<Impl>()), mParams(std::move(params)) {
    const auto& P = mParams;
    for (int a = 0; a < 3; ++a) {
        if (P.dims[a] < 2 || P.dims[a] > 4096)
            throw InvalidInput("phantom: each dimension must be 2..4096 voxels, got " +
                               std::to_string(P.dims[a]));
        if (!(P.spacingMm[a] > 0.0) || !std::isfinite(P.spacingMm[a]))
            throw InvalidInput("phantom: spacing must be positive");
    }
    if (P.blurMm < 0.0 || P.noiseHu < 0.0)
        throw InvalidInput("phantom: blur and noise must be ≥ 0");
    for (const auto& b : P.longBones) {
        Tube t;
        t.p = b;
        if (!(b.outerRadiusMm > 0.0) || (b.hasCanal && !(b.cortexMm > 0.0 && b.cortexMm < b.outerRadiusMm)))
            throw InvalidInput("phantom: a long bone needs radius > cortex > 0");
        if (b.hasCanal && !(b.canalOffsetMm >= 0.0 && b.canalOffsetMm < b.cortexMm))
            throw InvalidInput("phantom: a long bone's canal offset must be at least 0 and less than its cortex (" +
                               formatNumber(b.cortexMm) + " mm), got " + formatNumber(b.canalOffsetMm) + " mm");
        t.u = tiltedAxis(b.tiltDeg, b.azimuthDeg);
        completeFrame(t.u, t.w, t.v);
        if (b.bendAngleDeg != 0.0) {  // turn the bend plane about the axis
            const double a = radians(b.bendAngleDeg);
            const Vec3d w = t.w * std::cos(a) + t.v * std::sin(a);
            t.v = t.u.cross(w);
            t.w = w;
        }
        if (!(std::abs(b.ellipticity) <= 0.5)) throw InvalidInput("phantom: the ellipticity must be within ±0.5");
        t.reach = b.outerRadiusMm * (1.0 + std::abs(b.radiusVariation)) * (1.0 + std::abs(b.ellipticity)) +
                  std::abs(b.taperPerMm) * b.halfLengthMm + std::abs(b.bendMm);
        mImpl->tubes.push_back(t);
    }
    for (std::size_t b = 1; b < mImpl->tubes.size(); ++b)
        if (mImpl->tubes[b].p.clearanceMm >= 0.0) mImpl->tubes[b].avoid = &mImpl->tubes[0];
    for (const auto& b : P.bars) {
        Bar bar;
        bar.p = b;
        bar.u = tiltedAxis(b.tiltDeg, b.azimuthDeg);
        completeFrame(bar.u, bar.w, bar.v);
        mImpl->bars.push_back(bar);
    }
    const double c = std::cos(radians(P.obliqueDeg)), s = std::sin(radians(P.obliqueDeg));
    // Columns: the LPS directions of the i, j, k axes (a rotation about L).
    mImpl->direction = openvdb::Mat3d(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c);
    Vec3d half(0.5 * double(P.dims[0] - 1) * P.spacingMm[0], 0.5 * double(P.dims[1] - 1) * P.spacingMm[1],
               0.5 * double(P.dims[2] - 1) * P.spacingMm[2]);
    mImpl->origin = P.volumeCentreMm - mImpl->direction * half;
    mImpl->margin = 6.0 * P.blurMm + 2.0 * std::max({P.spacingMm[0], P.spacingMm[1], P.spacingMm[2]});
    // A tube acts within reach + margin of its chord, between stations ±halfLength: inside the
    // box of the chord extended by that much at both ends and grown by it (conservative).
    for (const auto& t : mImpl->tubes) {
        const double r = t.reach + mImpl->margin;
        const Vec3d a = t.p.centreMm - t.u * (t.p.halfLengthMm + r), b = t.p.centreMm + t.u * (t.p.halfLengthMm + r);
        openvdb::BBoxd box(Vec3d(std::min(a[0], b[0]), std::min(a[1], b[1]), std::min(a[2], b[2])),
                           Vec3d(std::max(a[0], b[0]), std::max(a[1], b[1]), std::max(a[2], b[2])));
        box.expand(r);
        mImpl->tubeBoxes.push_back(box);
    }

    mHeader.path = "phantom:" + P.preset;
    mHeader.format = CtFormat::Nifti;
    mHeader.storedType = "float32";
    mHeader.description = "ctfix phantom " + P.preset;
    mHeader.orientationSource = "generated";
    for (int a = 0; a < 3; ++a) mHeader.geometry.dims[a] = P.dims[a];
    mHeader.geometry.spacing = P.spacingMm;
    mHeader.geometry.origin = mImpl->origin;
    mHeader.geometry.direction = mImpl->direction;
    mHeader.geometry.validate("phantom");
}

Phantom::~Phantom() = default;

double Phantom::boneDistance(const Vec3d& x) const {
    return std::min(firstBoneDistance(x), otherBonesDistance(x));
}

double Phantom::firstBoneDistance(const Vec3d& x) const {
    const auto& I = *mImpl;
    if (!I.tubes.empty()) return I.tubes[0].boneDistance(x, I.margin);
    if (!I.bars.empty()) return I.bars[0].distance(x);
    if (!mParams.spheres.empty()) return sphereDistance(mParams.spheres[0], x);
    return kFar;
}

double Phantom::otherBonesDistance(const Vec3d& x) const {
    const auto& I = *mImpl;
    double d = kFar;
    bool first = true;
    const auto take = [&](double v) {
        if (first)
            first = false;
        else
            d = std::min(d, v);
    };
    for (const auto& t : I.tubes) take(t.boneDistance(x, I.margin));
    for (const auto& b : I.bars) take(b.distance(x));
    for (const auto& s : mParams.spheres) take(sphereDistance(s, x));
    return d;
}

float Phantom::expectedHu(const Vec3d& x) const {
    std::vector<const Tube*> all;
    for (const auto& t : mImpl->tubes) all.push_back(&t);
    return float(mImpl->hu(mParams, x, all));
}

float Phantom::sampleHu(std::int64_t i, std::int64_t j, std::int64_t k) const {
    std::vector<const Tube*> all;
    for (const auto& t : mImpl->tubes) all.push_back(&t);
    return finishSample(mParams, mImpl->voxelHu(mParams, mHeader.geometry, i, j, k, all), i, j, k);
}

void Phantom::readSlice(std::int64_t k, float* out) {
    const std::int64_t nx = mParams.dims[0], ny = mParams.dims[1];
    // Only the tubes whose box meets this slice's box: the same values, far fewer tests for a
    // skeleton of dozens of bones.
    openvdb::BBoxd slice;
    for (const std::int64_t i : {std::int64_t(0), nx - 1})
        for (const std::int64_t j : {std::int64_t(0), ny - 1})
            slice.expand(mHeader.geometry.indexToWorld(Vec3d(double(i), double(j), double(k))));
    std::vector<const Tube*> near;
    for (std::size_t t = 0; t < mImpl->tubes.size(); ++t)
        if (mImpl->tubeBoxes[t].hasOverlap(slice)) near.push_back(&mImpl->tubes[t]);
    tbb::parallel_for(std::int64_t(0), ny, [&](std::int64_t j) {
        for (std::int64_t i = 0; i < nx; ++i)
            out[j * nx + i] = finishSample(mParams, mImpl->voxelHu(mParams, mHeader.geometry, i, j, k, near), i, j, k);
    });
}

double Phantom::outerWallDistance(const Vec3d& x, std::size_t b) const {
    return mImpl->tubes.at(b).envelope(x);
}

double Phantom::canalDistance(const Vec3d& x, std::size_t b) const {
    const Tube& t = mImpl->tubes.at(b);
    if (!t.p.hasCanal) return kFar;
    return t.canal(t.local(x), x);
}

Vec3d Phantom::axisTangentAt(const Vec3d& x, std::size_t b) const {
    if (mImpl->tubes.empty() && !mImpl->bars.empty()) return mImpl->bars.at(b).u;
    const Tube& t = mImpl->tubes.at(b);
    Vec3d d = t.derivative(t.station(x));
    d.normalize();
    return d;
}

double Phantom::stationOf(const Vec3d& x, std::size_t b) const {
    if (mImpl->tubes.empty() && !mImpl->bars.empty())
        return (x - mImpl->bars.at(b).p.centreMm).dot(mImpl->bars.at(b).u);
    return mImpl->tubes.at(b).station(x);
}

Vec3d Phantom::holeCentreOnWall(std::size_t h, std::size_t b) const {
    const Tube& t = mImpl->tubes.at(b);
    const auto& hole = t.p.holes.at(h);
    const Vec3d e = t.radialDirection(hole.stationMm, hole.angleDeg);
    return t.centre(hole.stationMm) + e * (t.outerRadius(hole.stationMm) * t.sectionScale(hole.stationMm, e));
}

Vec3d Phantom::holeDirection(std::size_t h, std::size_t b) const {
    const Tube& t = mImpl->tubes.at(b);
    const auto& hole = t.p.holes.at(h);
    return t.radialDirection(hole.stationMm, hole.angleDeg);
}

std::string Phantom::describeJson() const {
    const auto& P = mParams;
    nlohmann::json j;
    j["generator"] = "ctfix phantom";
    j["preset"] = P.preset;
    j["space"] = "LPS";
    j["units"] = {{"length", "mm"}, {"ct", "HU"}};
    const auto& g = mHeader.geometry;
    j["grid"] = {{"dims", {g.dims[0], g.dims[1], g.dims[2]}},
                 {"spacing_mm", toJson(g.spacing)},
                 {"origin_lps_mm", toJson(g.origin)},
                 {"direction_columns",
                  {toJson(Vec3d(g.direction(0, 0), g.direction(1, 0), g.direction(2, 0))),
                   toJson(Vec3d(g.direction(0, 1), g.direction(1, 1), g.direction(2, 1))),
                   toJson(Vec3d(g.direction(0, 2), g.direction(1, 2), g.direction(2, 2)))}}};
    j["hu"] = {{"bone", P.boneHu}, {"marrow", P.marrowHu}, {"soft_tissue", P.softTissueHu},
               {"air", P.airHu}, {"bead", P.beadHu}};
    j["blur_mm"] = P.blurMm;
    j["sampling"] = P.sampling == PhantomSampling::Box ? "box" : "point";
    j["integer_hu"] = P.integerHu;
    j["noise_hu"] = P.noiseHu;
    j["seed"] = P.seed;
    nlohmann::json bones = nlohmann::json::array();
    for (std::size_t b = 0; b < mImpl->tubes.size(); ++b) {
        const Tube& t = mImpl->tubes[b];
        nlohmann::json holes = nlohmann::json::array();
        for (std::size_t h = 0; h < t.p.holes.size(); ++h)
            holes.push_back({{"station_mm", t.p.holes[h].stationMm},
                             {"angle_deg", t.p.holes[h].angleDeg},
                             {"diameter_mm", t.p.holes[h].diameterMm},
                             {"depth_mm", t.p.holes[h].depthMm},
                             {"centre_on_outer_wall_lps_mm", toJson(holeCentreOnWall(h, b))},
                             {"direction_lps", toJson(holeDirection(h, b))}});
        bones.push_back({{"kind", "long-bone"},
                         {"axis_centre_lps_mm", toJson(t.p.centreMm)},
                         {"axis_direction_lps", toJson(t.u)},
                         {"bend_direction_lps", toJson(t.w)},
                         {"bend_mm", t.p.bendMm},
                         {"half_length_mm", t.p.halfLengthMm},
                         {"outer_radius_mm", t.p.outerRadiusMm},
                         {"cortex_mm", t.p.cortexMm},
                         {"canal_offset_mm", t.p.canalOffsetMm},
                         {"canal_offset_angle_deg", t.p.canalOffsetAngleDeg},
                         {"radius_variation", t.p.radiusVariation},
                         {"wavelength_mm", t.p.wavelengthMm},
                         {"taper_per_mm", t.p.taperPerMm},
                         {"ellipticity", t.p.ellipticity},
                         {"has_canal", t.p.hasCanal},
                         {"closed_end", t.p.closedEnd},
                         {"socket", t.p.socketRadiusMm > 0.0
                                        ? nlohmann::json{{"centre_lps_mm", toJson(t.p.socketCentreMm)},
                                                         {"radius_mm", t.p.socketRadiusMm}}
                                        : nlohmann::json()},
                         {"holes", holes}});
    }
    for (const auto& b : mImpl->bars)
        bones.push_back({{"kind", "bar"},
                         {"centre_lps_mm", toJson(b.p.centreMm)},
                         {"axis_direction_lps", toJson(b.u)},
                         {"half_width_mm", b.p.halfWidthMm},
                         {"half_thickness_mm", b.p.halfThicknessMm > 0.0 ? b.p.halfThicknessMm : b.p.halfWidthMm},
                         {"half_length_mm", b.p.halfLengthMm}});
    for (const auto& s : P.spheres)
        bones.push_back({{"kind", s.shellMm > 0 ? "hollow-sphere" : "sphere"},
                         {"centre_lps_mm", toJson(s.centreMm)},
                         {"radius_mm", s.radiusMm},
                         {"shell_mm", s.shellMm}});
    j["bones"] = bones;
    if (P.hasBead)
        j["landmarks"] = {{{"name", "bead"}, {"centre_lps_mm", toJson(P.beadCentreMm)},
                           {"radius_mm", P.beadRadiusMm}}};
    const double threshold = 0.5 * (double(P.boneHu) + double(P.softTissueHu));
    j["suggested"] = {{"threshold_hu", threshold},
                      {"hole_diameter_mm", P.suggestedHoleDiameterMm},
                      {"start_lps_mm", toJson(P.pickStartMm)},
                      {"end_lps_mm", toJson(P.pickEndMm)}};
    if (P.preset == "joint")
        j["joint"] = {{"bones", {0, 1}},
                      {"gap_mm", P.jointGapMm},
                      {"flexion_deg", P.flexionDeg},
                      {"contact_lps_mm", toJson(P.contactLps)},
                      {"note", "the picked bone ends in a rounded head 3 mm past the end pick; the partner's socket is "
                               "gap_mm from it on the partner's axis and its rim reaches back beside the neck"}};
    if (P.preset == "touching-bones")
        j["contact"] = {{"bones", {0, 1}},
                        {"length_mm", P.contactLengthMm},
                        {"at_lps_mm", toJson(P.contactLps)},
                        {"note", "length where the analytic surfaces overlap; at the threshold, partial volume joins "
                                 "the bones over a longer stretch"}};
    return j.dump(2);
}

}  // namespace engine
