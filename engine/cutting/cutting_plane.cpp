// SPDX-License-Identifier: Apache-2.0
#include "engine/cutting/cutting_plane.h"

#include "engine/core/dense_mask.h"
#include "engine/core/errors.h"
#include "engine/core/volume_info.h"

#include <openvdb/math/Mat3.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

namespace engine {

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr int kMaxRefinements = 40;
double radians(double d) { return d * kPi / 180.0; }

std::string mm(double v) {
    std::ostringstream s;
    s.precision(3);
    s << v << " mm";
    return s.str();
}

CoordBBox boxAround(const Coord& c, int halfSize, const CoordBBox& volume) {
    CoordBBox box(c - Coord(halfSize), c + Coord(halfSize));
    box.intersect(volume);
    return box;
}
}  // namespace

void validate(const CuttingParams& p, double h) {
    if (!std::isfinite(p.holeDiameterMm) || p.holeDiameterMm < 2.0 * h) {
        std::ostringstream msg;
        msg << "--hole-diameter must be at least two voxels (" << 2.0 * h << " mm), got "
            << p.holeDiameterMm << " mm";
        throw InvalidInput(msg.str());
    }
    if (!(p.searchRadiusMm > 2.0 * p.holeDiameterMm))
        throw InvalidInput("cutting: --search-radius (" + formatNumber(p.searchRadiusMm) +
                           " mm) must exceed twice --hole-diameter (" + formatNumber(2.0 * p.holeDiameterMm) + " mm)");
    if (!(p.refinedToleranceDeg > 0.0 && p.refinedToleranceDeg <= 0.5))
        throw InvalidInput("cutting: the refined search tolerance must be in (0, 0.5] degrees");
    if (!(p.paperStepDeg > 0.0 && p.paperStepDeg <= 90.0))
        throw InvalidInput("cutting: the paper's sampling step must be in (0, 90] degrees");
}

Vec3d normalToWorld(const openvdb::math::Transform& xform, const Vec3d& v) {
    Vec3d w = indexToWorldLinear(xform) * v;
    w.normalize();
    return w;
}

Pick snapPick(const MaskGrid& boundary, const Vec3d& lps, const CuttingParams& params,
              const std::string& name) {
    const CoordBBox volume = volumeIndexBox(boundary);
    const double h = uniformVoxelSize(boundary, "cut");
    const Vec3d ijk = boundary.transform().worldToIndex(lps);
    const Coord nearest = Coord::round(ijk);
    if (!volume.isInside(nearest)) {
        std::ostringstream msg;
        msg << name << " pick (" << lps[0] << ", " << lps[1] << ", " << lps[2]
            << ") LPS mm is outside the CT volume (index " << ijk[0] << ", " << ijk[1] << ", " << ijk[2]
            << "; the volume spans " << volume.min() << " to " << volume.max() << ")";
        // The same numbers read as RAS (3D Slicer's display) are (−x, −y, z) in LPS.
        const Vec3d mirrored(-lps[0], -lps[1], lps[2]);
        if (volume.isInside(Coord::round(boundary.transform().worldToIndex(mirrored))))
            msg << "; read as RAS coordinates, as 3D Slicer shows them, it lies inside the volume: "
                   "give --ras with --start/--end";
        throw InvalidInput(msg.str());
    }
    // Search growing shells for the nearest boundary point; far enough to say by how much.
    const int limit = int(std::ceil(params.maxSnapVoxels));
    const int reportLimit = std::max(limit, int(std::ceil(30.0 / h)));
    auto acc = boundary.getConstAccessor();
    double best = std::numeric_limits<double>::max();
    Coord bestVoxel;
    for (int r = 0; r <= reportLimit; ++r) {
        const CoordBBox shell = boxAround(nearest, r, volume);
        for (int x = shell.min().x(); x <= shell.max().x(); ++x)
            for (int y = shell.min().y(); y <= shell.max().y(); ++y)
                for (int z = shell.min().z(); z <= shell.max().z(); ++z) {
                    const Coord c(x, y, z);
                    if (std::max({std::abs(x - nearest.x()), std::abs(y - nearest.y()), std::abs(z - nearest.z())}) != r)
                        continue;
                    if (!acc.isValueOn(c)) continue;
                    const double d = (c.asVec3d() - ijk).length();
                    if (d < best || (d == best && c < bestVoxel)) {
                        best = d;
                        bestVoxel = c;
                    }
                }
        // Every point of a later shell is at least r voxels away.
        if (best <= double(r)) break;
    }
    if (best > params.maxSnapVoxels) {
        std::ostringstream msg;
        msg << name << " pick (" << lps[0] << ", " << lps[1] << ", " << lps[2] << ") LPS mm is ";
        if (best == std::numeric_limits<double>::max())
            msg << "more than " << mm(reportLimit * h);
        else
            msg << mm(best * h);
        msg << " from the nearest bone surface point; picks must lie within "
            << mm(params.maxSnapVoxels * h) << " of the bone (check --threshold and the coordinate"
            << " system: --ras for RAS viewers)";
        throw InvalidInput(msg.str());
    }
    Pick p;
    p.lps = lps;
    p.voxel = bestVoxel;
    p.snapDistanceMm = best * h;
    return p;
}

void checkPickPair(const ChiGrid& chi, const Pick& start, const Pick& end, const CuttingParams& params) {
    const double h = uniformVoxelSize(chi, "cut");
    const double apart = (start.voxel.asVec3d() - end.voxel.asVec3d()).length() * h;
    if (apart < 2.0 * params.holeDiameterMm) {
        std::ostringstream msg;
        msg << "the start and end picks are " << mm(apart) << " apart; they must be at least 2δ = "
            << mm(2.0 * params.holeDiameterMm) << " apart (δ = --hole-diameter)";
        throw InvalidInput(msg.str());
    }
    CoordBBox box(Coord::minComponent(start.voxel, end.voxel), Coord::maxComponent(start.voxel, end.voxel));
    box.expand(int(std::ceil(params.searchRadiusMm / h)));
    box.intersect(volumeIndexBox(chi));
    DenseMask bone(box), seen(box);
    bone.load(chi);
    std::vector<Coord> stack{start.voxel};
    seen.set(start.voxel);
    bool found = false;
    while (!stack.empty() && !found) {
        const Coord x = stack.back();
        stack.pop_back();
        for (const Coord& d : neighbours26()) {
            const Coord y = x + d;
            if (!bone.test(y) || !seen.testAndSet(y)) continue;
            if (y == end.voxel) {
                found = true;
                break;
            }
            stack.push_back(y);
        }
    }
    if (!found) {
        std::ostringstream msg;
        msg << "the start and end picks are on two bones that are not connected (no path through"
            << " bone voxels ≥ the threshold within " << mm(params.searchRadiusMm)
            << " of the picks); pick both ends on the same bone";
        throw InvalidInput(msg.str());
    }
}

namespace {

/// χ and B in a dense box around the pick, read by every flood.
struct SlabMasks {
    SlabMasks(const ChiGrid& chi, const MaskGrid& boundary, const CoordBBox& box) : bone(box), boundary(box) {
        tbb::parallel_invoke([&] { bone.load(chi); }, [&] { this->boundary.load(boundary); });
    }
    DenseMask bone, boundary;
};

/// Flood fill of N(π) in the box of `SlabMasks`; one per thread, reused across candidates.
class SlabFlood {
public:
    explicit SlabFlood(const SlabMasks& masks) : mBone(masks.bone), mBoundary(masks.boundary), mSeen(masks.bone.box()) {}
    /// N(π) in flood order (deterministic); `touchedBox` is set if the slab reached the box face.
    void run(const Plane& plane, double delta, const Coord& seed, std::vector<Coord>& n, bool& touchedBox) {
        for (std::size_t i : mTouched) mSeen.resetIndex(i);
        mTouched.clear();
        n.clear();
        touchedBox = false;
        if (!mBone.test(seed)) return;
        // Per neighbour offset: its linear step and its change of dis(·, π).
        const auto& nb = neighbours26();
        std::int64_t step[26];
        for (std::size_t k = 0; k < 26; ++k) step[k] = mBone.offset(nb[k]);
        struct Item {
            Coord c;
            std::size_t i;
        };
        std::vector<Item> stack;
        const std::size_t s0 = mBone.linearIndex(seed);
        mSeen.testAndSetIndex(s0);
        mTouched.push_back(s0);
        stack.push_back({seed, s0});
        const CoordBBox& box = mBone.box();
        while (!stack.empty()) {
            const Item x = stack.back();
            stack.pop_back();
            if (mBoundary.testIndex(x.i)) n.push_back(x.c);
            const bool interior = x.c.x() > box.min().x() && x.c.x() < box.max().x() &&
                                  x.c.y() > box.min().y() && x.c.y() < box.max().y() &&
                                  x.c.z() > box.min().z() && x.c.z() < box.max().z();
            for (std::size_t k = 0; k < 26; ++k) {
                if (!interior && !box.isInside(x.c + nb[k])) {
                    touchedBox = true;
                    continue;
                }
                const std::size_t y = std::size_t(std::int64_t(x.i) + step[k]);
                if (!mBone.testIndex(y) || mSeen.testIndex(y)) continue;
                // dis from the voxel's own coordinates, so membership never depends on the path.
                const Coord yc = x.c + nb[k];
                if (std::abs(plane.signedDistance(yc)) >= delta) continue;
                mSeen.testAndSetIndex(y);
                mTouched.push_back(y);
                stack.push_back({yc, y});
            }
        }
    }

private:
    const DenseMask& mBone;
    const DenseMask& mBoundary;
    DenseMask mSeen;
    std::vector<std::size_t> mTouched;
};

struct Evaluation {
    double objective = std::numeric_limits<double>::max();
    std::size_t size = 0;
    bool touched = false;
};

Vec3d sphericalDirection(double thetaDeg, double phiDeg) {
    const double t = radians(thetaDeg), p = radians(phiDeg);
    return Vec3d(std::sin(t) * std::cos(p), std::sin(t) * std::sin(p), std::cos(t));
}

/// The paper's candidates: θ, φ ∈ {0, step, …, 180°} on the hemisphere, duplicates (the poles,
/// φ = 0 vs 180° at θ = 90°) removed.
std::vector<Vec3d> paperCandidates(double step) {
    std::vector<Vec3d> out;
    for (double theta = 0.0; theta <= 180.0 + 1e-9; theta += step)
        for (double phi = 0.0; phi <= 180.0 + 1e-9; phi += step) {
            const Vec3d v = sphericalDirection(theta, phi);
            bool duplicate = false;
            for (const Vec3d& u : out) duplicate |= std::abs(std::abs(u.dot(v)) - 1.0) < 1e-9;
            if (!duplicate) out.push_back(v);
        }
    return out;
}

}  // namespace

CuttingPlane optimalCuttingPlane(const ChiGrid& chi, const MaskGrid& boundary, const NormalGrid& normals,
                                 const Coord& pick, const CuttingParams& params, Progress& progress) {
    const double h = uniformVoxelSize(chi, "cut");
    validate(params, h);
    ProgressScope scope(progress, "cutting plane");
    const double delta = params.holeDiameterMm / h;
    const CoordBBox box = boxAround(pick, int(std::ceil(params.searchRadiusMm / h)), volumeIndexBox(chi));
    const SlabMasks masks(chi, boundary, box);
    tbb::enumerable_thread_specific<SlabFlood> floods([&] { return SlabFlood(masks); });
    tbb::enumerable_thread_specific<std::vector<Coord>> scratch;

    const Vec3d q = pick.asVec3d();
    // Floods N(π(q, v)) into `n` and sums Eq. 3.1 over it.
    const auto evaluate = [&](const Vec3d& v, std::vector<Coord>& n) {
        Plane plane{q, v};
        Evaluation e;
        floods.local().run(plane, delta, pick, n, e.touched);
        auto acc = normals.getConstAccessor();
        double sum = 0.0;
        for (const Coord& p : n) sum += std::abs(v.dot(Vec3d(acc.getValue(p))));
        e.objective = sum;
        e.size = n.size();
        return e;
    };
    const auto evaluateAll = [&](const std::vector<Vec3d>& vs) {
        std::vector<Evaluation> out(vs.size());
        tbb::parallel_for(std::size_t(0), vs.size(), [&](std::size_t i) {
            if (!progress.stopRequested()) out[i] = evaluate(vs[i], scratch.local());
        });
        scope.throwIfCancelled();
        return out;
    };
    // Ties go to the earlier candidate, so the choice does not depend on scheduling. A plane
    // whose N(π) stays inside the search box comes before one whose N(π) runs into it: a plane
    // across the bone cuts a closed ring from it, while one along the bone (its axis in the
    // plane, every normal of N(π) perpendicular to v) scores as well on Eq. 3.1 and floods the
    // cortex lengthwise to the box's faces.
    const auto better = [](const Evaluation& a, const Evaluation& b) {
        if (a.touched != b.touched) return !a.touched;
        return a.objective < b.objective;
    };
    const auto argmin = [&](const std::vector<Evaluation>& es) {
        std::size_t best = 0;
        for (std::size_t i = 1; i < es.size(); ++i)
            if (better(es[i], es[best])) best = i;
        return best;
    };

    CuttingPlane result;
    result.pick = pick;
    const std::vector<Vec3d> candidates = paperCandidates(params.paperStepDeg);
    std::vector<Evaluation> evals = evaluateAll(candidates);
    result.evaluations = int(candidates.size());
    std::size_t best = argmin(evals);
    Vec3d v = candidates[best];

    if (params.search == PlaneSearch::Refined) {
        // The continuous version of the search the paper discretises (ROSA, its ref. [9]): the
        // normal most perpendicular to the normals of N(π) in the least-squares sense is the
        // eigenvector of Σ n nᵀ with the smallest eigenvalue; N(π) changes with the plane, so
        // iterate to a fixed point. Unlike Σ|⟨v,n⟩| this is exact for tapering (conical) bones,
        // where |⟨v,n⟩| is nearly constant for tilts below the taper angle.
        const double tolerance = std::cos(radians(0.5 * params.refinedToleranceDeg));
        const Vec3d sample = v;
        bool settled = false;
        for (int iteration = 0; iteration < kMaxRefinements; ++iteration) {
            std::vector<Coord>& n = scratch.local();
            bool touched = false;
            floods.local().run(Plane{q, v}, delta, pick, n, touched);
            auto acc = normals.getConstAccessor();
            openvdb::math::Mat3d c;
            c.setZero();
            for (const Coord& p : n) {
                const Vec3d m(acc.getValue(p));
                for (int r = 0; r < 3; ++r)
                    for (int k = 0; k < 3; ++k) c(r, k) += m[r] * m[k];
            }
            openvdb::math::Mat3d eigenvectors;
            Vec3d eigenvalues;
            if (n.size() < 3 || !openvdb::math::diagonalizeSymmetricMatrix(c, eigenvectors, eigenvalues)) break;
            int smallest = 0;
            for (int i = 1; i < 3; ++i)
                if (eigenvalues[i] < eigenvalues[smallest]) smallest = i;
            Vec3d w(eigenvectors(0, smallest), eigenvectors(1, smallest), eigenvectors(2, smallest));
            w.normalize();
            if (w.dot(v) < 0.0) w = -w;
            ++result.evaluations;
            const bool converged = w.dot(v) >= tolerance;
            v = w;
            if (converged) {
                settled = true;
                break;
            }
        }
        // A fixed point belongs to the sample it started from: one that did not settle is not
        // trusted over the sample; one that wandered past the neighbouring samples is kept only
        // if it is the better plane by the rule above (its N(π) closed where the sample's ran
        // into the search box, or a lower Eq. 3.1).
        if (!settled) {
            v = sample;
            result.refinementFellBack = true;
        } else if (v.dot(sample) < std::cos(radians(params.paperStepDeg))) {
            std::vector<Coord>& n = scratch.local();
            const Evaluation refined = evaluate(v, n);
            ++result.evaluations;
            if (!better(refined, evals[best])) {
                v = sample;
                result.refinementFellBack = true;
            } else {
                ++result.evaluations;  // the final evaluation below
            }
        } else {
            ++result.evaluations;  // the final evaluation below
        }
    }
    // The plane chosen, evaluated once more: its objective and N(π), which the region and caps
    // use (for a paper sample the same values as its evaluation above). A fixed point near its
    // sample whose N(π) runs into the search box where the sample's did not is not kept either.
    result.plane = Plane{q, v};
    Evaluation current = evaluate(v, result.neighbourhood);
    if (v != candidates[best] && current.touched && !evals[best].touched) {
        v = candidates[best];
        result.refinementFellBack = true;
        result.plane = Plane{q, v};
        current = evaluate(v, result.neighbourhood);
        ++result.evaluations;
    }
    result.objective = current.objective;
    result.neighbourhoodSize = current.size;
    result.reachedSearchBox = current.touched;
    return result;
}

void orientPlanes(CuttingPlane& start, CuttingPlane& end) {
    const Vec3d se = end.pick.asVec3d() - start.pick.asVec3d();
    if (start.plane.normal.dot(se) < 0.0) start.plane.normal = -start.plane.normal;
    if (end.plane.normal.dot(se) < 0.0) end.plane.normal = -end.plane.normal;
}

PlaneNeighbourhood planeNeighbourhood(const ChiGrid& chi, const MaskGrid& boundary, const Plane& plane,
                                      const Coord& pick, const CuttingParams& params) {
    const double h = uniformVoxelSize(chi, "cut");
    const CoordBBox box = boxAround(pick, int(std::ceil(params.searchRadiusMm / h)), volumeIndexBox(chi));
    const SlabMasks masks(chi, boundary, box);
    SlabFlood flood(masks);
    std::vector<Coord> n;
    bool touched = false;
    flood.run(plane, params.holeDiameterMm / h, pick, n, touched);
    return splitBySide(plane, n);
}

PlaneNeighbourhood splitBySide(const Plane& plane, const std::vector<Coord>& neighbourhood) {
    PlaneNeighbourhood out;
    for (const Coord& p : neighbourhood) (plane.signedDistance(p) >= 0.0 ? out.front : out.back).push_back(p);
    return out;
}

}  // namespace engine
