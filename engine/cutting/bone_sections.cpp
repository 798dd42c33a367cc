// SPDX-License-Identifier: Apache-2.0
#include "engine/cutting/bone_sections.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace engine {

bool SectionShape::planesDiverge() const {
    return planesAngleDeg > 40.0 || (planesAngleDeg > 20.0 && axisToPicksDeg > 15.0);
}

bool SectionShape::multipleBones() const {
    return !planesDiverge() && multiLobeSections >= 2 && (longestLobeRunMm >= 1.0 || double(multiLobeSections) >= 0.1 * double(sections));
}

namespace {

/// Least-squares quadratic c(t) = a + b t + c t² through points (t, x), each coordinate alone.
struct QuadraticFit {
    Vec3d a{0.0}, b{0.0}, c{0.0};
    double t0 = 0.0;
    Vec3d at(double t) const {
        const double d = t - t0;
        return a + b * d + c * (d * d);
    }
};

bool fitQuadratic(const std::vector<std::pair<double, Vec3d>>& pts, QuadraticFit& fit) {
    if (pts.size() < 5) return false;
    double t0 = 0.0;
    for (const auto& p : pts) t0 += p.first;
    t0 /= double(pts.size());
    double m[3][3] = {}, r[3][3] = {};  // normal equations: m · (a, b, c) = r, per coordinate
    for (const auto& p : pts) {
        const double d = p.first - t0, pw[3] = {1.0, d, d * d};
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) m[i][j] += pw[i] * pw[j];
            for (int k = 0; k < 3; ++k) r[k][i] += pw[i] * p.second[k];
        }
    }
    const openvdb::math::Mat3d M(m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2]);
    if (!(std::abs(M.det()) > 1e-9)) return false;
    const openvdb::math::Mat3d inv = M.inverse();
    for (int k = 0; k < 3; ++k) {
        const Vec3d coef = inv * Vec3d(r[k][0], r[k][1], r[k][2]);
        fit.a[k] = coef[0];
        fit.b[k] = coef[1];
        fit.c[k] = coef[2];
    }
    fit.t0 = t0;
    return true;
}

double median(std::vector<double> v) {
    if (v.empty()) return 0.0;
    std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(v.size() / 2), v.end());
    return v[v.size() / 2];
}

}  // namespace

bool SectionShape::notATube() const {
    return planesDiverge() || (sections > 0 && double(flatSections + openSections) >= 0.5 * double(sections));
}


namespace {

/// One section ⊥ the axis: its pieces that count (lobes), largest first, and the picked bone's.
struct SectionResult {
    bool examined = false;
    double station = 0.0;  ///< along the axis (voxels)
    std::size_t lobes = 0;
    bool flat = false, open = false;
    std::vector<double> lobeAreasMm2;
    Vec3d lobeCentroidLps{0.0};  ///< mean of the lobes' centroids (or the section's middle)
    double minWidthMm = 0.0, maxWidthMm = 0.0;  ///< calipers of the largest lobe
    bool hasBone = false;
    BoneProfile::Section bone;  ///< the picked bone's piece
};

/// A 4-connected flood over an nu × nv grid of samples (row-major) from the samples on `stack`:
/// each popped sample goes to `visit`; a neighbour is pushed when `enter` (which marks it) says so.
template <typename Visit, typename Enter>
void flood4(int nu, int nv, std::vector<std::size_t>& stack, Visit&& visit, Enter&& enter) {
    const std::size_t nuz = std::size_t(nu);
    while (!stack.empty()) {
        const std::size_t q = stack.back();
        stack.pop_back();
        visit(q);
        const int i = int(q % nuz), j = int(q / nuz);
        const int di[4] = {1, -1, 0, 0}, dj[4] = {0, 0, 1, -1};
        for (int k = 0; k < 4; ++k) {
            const int x = i + di[k], y = j + dj[k];
            if (x < 0 || y < 0 || x >= nu || y >= nv) continue;
            const std::size_t t = std::size_t(y) * nuz + std::size_t(x);
            if (enter(t)) stack.push_back(t);
        }
    }
}

struct SectionFrame {
    Vec3d axis, e1, e2;
    double voxel, bridgeVoxels;
    Vec3d pickStart, pickEnd;
};

/// χ in one section, sampled at half-voxel spacing over M's extent there (and δ beyond).
SectionResult examineSection(const ChiGrid& chi, const MaskGrid& region, const Plane& start, const Plane& end,
                             const openvdb::math::Transform& xform, const SectionFrame& f, double station,
                             const std::vector<const Vec3d*>& pts) {
    SectionResult res;
    res.station = station;
    if (pts.empty()) return res;
    const Vec3d &axis = f.axis, &e1 = f.e1, &e2 = f.e2;
    const double voxel = f.voxel;
    // A section a cutting plane crosses near the bone is partial: left out.
    double u0 = std::numeric_limits<double>::max(), u1 = -u0, v0 = u0, v1 = -u0;
    for (const Vec3d* p : pts) {
        if (start.signedDistance(*p) < 1.0 || end.signedDistance(*p) > -1.0) return res;
        u0 = std::min(u0, p->dot(e1));
        u1 = std::max(u1, p->dot(e1));
        v0 = std::min(v0, p->dot(e2));
        v1 = std::max(v1, p->dot(e2));
    }
    // Wide enough to see a piece the level set would bridge to M's (nearer than δ).
    const double pad = std::max(3.0, f.bridgeVoxels + 2.0);
    u0 -= pad, v0 -= pad, u1 += pad, v1 += pad;
    const double h = 0.5;  // sample spacing, voxels
    const int nu = int(std::ceil((u1 - u0) / h)) + 1, nv = int(std::ceil((v1 - v0) / h)) + 1;
    if (std::int64_t(nu) * nv > 16'000'000) return res;  // a section far wider than any bone
    res.examined = true;
    const double cellMm2 = h * h * voxel * voxel;
    const std::size_t nuz = std::size_t(nu);
    auto chiAcc = chi.getConstAccessor();
    auto mAcc = region.getConstAccessor();
    std::vector<unsigned char> bone(nuz * std::size_t(nv), 0), onM(bone.size(), 0);
    const auto at = [&](std::size_t s) {
        return axis * station + e1 * (u0 + double(s % nuz) * h) + e2 * (v0 + double(s / nuz) * h);
    };
    for (std::size_t s = 0; s < bone.size(); ++s) {
        const Vec3d p = at(s);
        const Coord c(int(std::lround(p[0])), int(std::lround(p[1])), int(std::lround(p[2])));
        bone[s] = chiAcc.isValueOn(c);
        onM[s] = bone[s] && mAcc.isValueOn(c);
    }
    // 2-D pieces (4-connected), the ones M reaches.
    std::vector<int> label(bone.size(), -1);
    struct Piece {
        double areaMm2 = 0.0;
        bool picked = false;
        bool near = false;  ///< not reached by M but nearer to a piece it reaches than δ
        Vec3d centroid{0.0};
        double minW = 0.0, maxW = 0.0;
        std::vector<std::size_t> samples;
    };
    std::vector<Piece> pieces;
    std::vector<std::size_t> stack;
    for (std::size_t s0 = 0; s0 < bone.size(); ++s0) {
        if (!bone[s0] || label[s0] >= 0) continue;
        const int id = int(pieces.size());
        Piece piece;
        stack.assign(1, s0);
        label[s0] = id;
        flood4(
            nu, nv, stack,
            [&](std::size_t q) {
                piece.samples.push_back(q);
                piece.picked |= onM[q] != 0;
            },
            [&](std::size_t t) { return bone[t] && label[t] < 0 ? (label[t] = id, true) : false; });
        piece.areaMm2 = double(piece.samples.size()) * cellMm2;
        Vec3d c(0.0);
        for (std::size_t q : piece.samples) c += at(q);
        piece.centroid = xform.indexToWorld(c / double(piece.samples.size()));
        pieces.push_back(std::move(piece));
    }
    // Calipers of a piece (min and max width over 36 directions), from its outline's samples.
    const auto calipers = [&](Piece& piece) {
        piece.minW = std::numeric_limits<double>::max();
        std::vector<std::size_t> rim;
        for (std::size_t q : piece.samples) {
            const int i = int(q % nuz), j = int(q / nuz);
            const bool inner = i > 0 && j > 0 && i + 1 < nu && j + 1 < nv && bone[q - 1] && bone[q + 1] &&
                               bone[q - nuz] && bone[q + nuz];
            if (!inner) rim.push_back(q);
        }
        for (int a = 0; a < 36; ++a) {
            const double ang = M_PI * a / 36.0, cu = std::cos(ang), sv = std::sin(ang);
            double l = std::numeric_limits<double>::max(), r = -l;
            for (std::size_t q : rim) {
                const double x = double(q % nuz) * h * cu + double(q / nuz) * h * sv;
                l = std::min(l, x);
                r = std::max(r, x);
            }
            piece.minW = std::min(piece.minW, (r - l + h) * voxel);
            piece.maxW = std::max(piece.maxW, (r - l + h) * voxel);
        }
    };
    // Pieces M does not reach but the level set would join to M's across a gap narrower than δ:
    // a 3-4 chamfer distance (in samples) from the pieces M reaches.
    const bool unreached = std::any_of(pieces.begin(), pieces.end(), [](const Piece& p) { return !p.picked && p.areaMm2 >= 3.0; });
    if (f.bridgeVoxels > 0.0 && unreached) {
        constexpr int kFarD = std::numeric_limits<int>::max() / 2;
        std::vector<int> dist(bone.size(), kFarD);
        for (std::size_t q = 0; q < bone.size(); ++q)
            if (label[q] >= 0 && pieces[std::size_t(label[q])].picked) dist[q] = 0;
        const auto relax = [&](int i, int j, int di, int dj, int w) {
            const int x = i + di, y = j + dj;
            if (x < 0 || y < 0 || x >= nu || y >= nv) return;
            int& d = dist[std::size_t(j) * nuz + std::size_t(i)];
            d = std::min(d, dist[std::size_t(y) * nuz + std::size_t(x)] + w);
        };
        for (int j = 0; j < nv; ++j)
            for (int i = 0; i < nu; ++i) relax(i, j, -1, 0, 3), relax(i, j, 0, -1, 3), relax(i, j, -1, -1, 4), relax(i, j, 1, -1, 4);
        for (int j = nv - 1; j >= 0; --j)
            for (int i = nu - 1; i >= 0; --i) relax(i, j, 1, 0, 3), relax(i, j, 0, 1, 3), relax(i, j, 1, 1, 4), relax(i, j, -1, 1, 4);
        const double reach = 3.0 * f.bridgeVoxels / h;  // chamfer units
        for (std::size_t q = 0; q < bone.size(); ++q)
            if (label[q] >= 0 && !pieces[std::size_t(label[q])].picked && double(dist[q]) < reach)
                pieces[std::size_t(label[q])].near = true;
    }
    // Pieces enclosed by the ones M reaches (islands of cancellous bone in the canal) are the
    // picked bone's own: the samples reached from the section's border without crossing a piece
    // M reaches are outside, and a piece is enclosed when none of its samples is or touches one.
    std::vector<unsigned char> outside(bone.size(), 0);
    const auto isPicked = [&](std::size_t q) { return label[q] >= 0 && pieces[std::size_t(label[q])].picked; };
    stack.clear();
    for (int j = 0; j < nv; ++j)
        for (int i = 0; i < nu; ++i)
            if (i == 0 || j == 0 || i + 1 == nu || j + 1 == nv) {
                const std::size_t q = std::size_t(j) * nuz + std::size_t(i);
                if (!isPicked(q) && !outside[q]) outside[q] = 1, stack.push_back(q);
            }
    flood4(
        nu, nv, stack, [](std::size_t) {},
        [&](std::size_t t) { return !outside[t] && !isPicked(t) ? (outside[t] = 1, true) : false; });
    const auto enclosed = [&](const Piece& p) {
        for (std::size_t q : p.samples) {
            if (outside[q]) return false;
            const int i = int(q % nuz), j = int(q / nuz);
            if (i == 0 || j == 0 || i + 1 == nu || j + 1 == nv) return false;
            if (outside[q - 1] || outside[q + 1] || outside[q - nuz] || outside[q + nuz]) return false;
        }
        return true;
    };
    double largest = 0.0;
    for (const Piece& p : pieces)
        if (p.picked) largest = std::max(largest, p.areaMm2);
    std::vector<Piece*> lobes;
    for (Piece& p : pieces)
        if ((p.picked || p.near) && p.areaMm2 >= 3.0 && p.areaMm2 >= 0.1 * largest && !enclosed(p)) lobes.push_back(&p);
    const auto byArea = [](const Piece* a, const Piece* b) { return a->areaMm2 > b->areaMm2; };
    std::sort(lobes.begin(), lobes.end(), byArea);
    // The picked bone's piece: the one nearest the segment between the picks.
    const Vec3d ab = f.pickEnd - f.pickStart;
    const auto segDist = [&](const Vec3d& x) {
        const double t = std::clamp((x - f.pickStart).dot(ab) / std::max(1e-12, ab.lengthSqr()), 0.0, 1.0);
        return (x - (f.pickStart + ab * t)).length();
    };
    std::size_t nearest = 0;
    double best = std::numeric_limits<double>::max();
    for (std::size_t l = 0; l < lobes.size() && lobes.size() > 1; ++l)
        for (std::size_t q : lobes[l]->samples) {
            const double d = segDist(at(q));
            if (d < best) {
                best = d;
                nearest = l;
            }
        }
    // A piece within the picked piece's own circle (no farther from its centre, ⊥ the axis, than
    // 1.15 × the picked piece's farthest sample) is a stretch of the same wall that the threshold
    // broke off (a wall thinner than a voxel), not another bone: it joins the picked piece. A bone
    // beside the picked one reaches well beyond that circle.
    if (lobes.size() > 1) {
        Piece* own = lobes[nearest];
        Vec3d centre(0.0);
        for (std::size_t q : own->samples) centre += at(q);
        centre /= double(own->samples.size());
        const auto off = [&](std::size_t q) {
            Vec3d d = at(q) - centre;
            d -= axis * d.dot(axis);
            return d.length();
        };
        double radius = 0.0;
        for (std::size_t q : own->samples) radius = std::max(radius, off(q));
        std::vector<Piece*> kept{own};
        for (Piece* p : lobes) {
            if (p == own) continue;
            if (!std::all_of(p->samples.begin(), p->samples.end(), [&](std::size_t q) { return off(q) <= 1.15 * radius; })) {
                kept.push_back(p);
                continue;
            }
            own->centroid = (own->centroid * own->areaMm2 + p->centroid * p->areaMm2) / (own->areaMm2 + p->areaMm2);
            own->areaMm2 += p->areaMm2;
            own->samples.insert(own->samples.end(), p->samples.begin(), p->samples.end());
        }
        std::sort(kept.begin(), kept.end(), byArea);
        lobes = std::move(kept);
        nearest = std::size_t(std::find(lobes.begin(), lobes.end(), own) - lobes.begin());
    }
    if (!lobes.empty()) calipers(*lobes.front());
    res.lobes = lobes.size();
    res.open = lobes.empty();
    res.flat = !res.open && lobes.front()->minW < 0.25 * lobes.front()->maxW;
    if (res.open) {
        res.lobeCentroidLps = xform.indexToWorld(axis * station + e1 * (0.5 * (u0 + u1)) + e2 * (0.5 * (v0 + v1)));
        return res;
    }
    Vec3d c(0.0);
    for (const Piece* p : lobes) {
        res.lobeAreasMm2.push_back(p->areaMm2);
        c += p->centroid;
    }
    res.lobeCentroidLps = c / double(lobes.size());
    res.minWidthMm = lobes.front()->minW;
    res.maxWidthMm = lobes.front()->maxW;
    res.hasBone = true;
    BoneProfile::Section& sec = res.bone;
    sec.station = station;
    for (std::size_t q : lobes[nearest]->samples) sec.centre += at(q);
    sec.centre /= double(lobes[nearest]->samples.size());
    // Its radius: the farthest voxel centre in χ that a sample fell in, measured ⊥ the axis from
    // the centre, as separateTouchingBone measures the voxels it keeps.
    for (std::size_t q : lobes[nearest]->samples) {
        const Vec3d p = at(q);
        Vec3d d = Vec3d(std::round(p[0]), std::round(p[1]), std::round(p[2])) - sec.centre;
        d -= axis * d.dot(axis);
        sec.radius = std::max(sec.radius, d.length());
    }
    sec.areaMm2 = lobes[nearest]->areaMm2;
    sec.several = lobes.size() >= 2;
    return res;
}

}  // namespace

SectionShape examineBoneSections(const ChiGrid& chi, const MaskGrid& region, const Plane& start, const Plane& end,
                                 const openvdb::math::Transform& xform, double stepVoxels, double bridgeVoxels,
                                 const Coord& pickStart, const Coord& pickEnd, BoneProfile* profileOut) {
    SectionShape out;
    BoneProfile local;
    BoneProfile* profile = profileOut ? profileOut : &local;
    out.planesAngleDeg = std::acos(std::clamp(start.normal.unit().dot(end.normal.unit()), -1.0, 1.0)) * 180.0 / M_PI;
    Vec3d axis = start.normal + end.normal;
    if (!(axis.length() > 0.0) || region.empty()) return out;
    axis.normalize();
    profile->axis = axis;
    const Vec3d chord = (pickEnd - pickStart).asVec3d();
    if (chord.length() > 0.0)
        out.axisToPicksDeg = std::acos(std::clamp(std::abs(axis.dot(chord.unit())), 0.0, 1.0)) * 180.0 / M_PI;
    SectionFrame f;
    f.axis = axis;
    f.e1 = std::abs(axis[0]) < 0.9 ? Vec3d(1, 0, 0) : Vec3d(0, 1, 0);
    f.e1 = (f.e1 - axis * f.e1.dot(axis)).unit();
    f.e2 = axis.cross(f.e1);
    f.voxel = xform.voxelSize()[0];
    f.bridgeVoxels = bridgeVoxels;
    f.pickStart = pickStart.asVec3d();
    f.pickEnd = pickEnd.asVec3d();
    const double voxel = f.voxel;
    // M's voxels by station.
    std::vector<Vec3d> m;
    double lo = std::numeric_limits<double>::max(), hi = -lo;
    for (auto it = region.cbeginValueOn(); it; ++it) {
        const Vec3d x = it.getCoord().asVec3d();
        m.push_back(x);
        lo = std::min(lo, x.dot(axis));
        hi = std::max(hi, x.dot(axis));
    }
    const int n = int(std::floor((hi - lo) / stepVoxels));
    if (n < 1) return out;
    out.lengthMm = (hi - lo) * voxel;
    std::vector<std::vector<const Vec3d*>> near(static_cast<std::size_t>(n));
    for (const Vec3d& x : m) {
        const int k = int(std::lround((x.dot(axis) - lo) / stepVoxels - 0.5));
        if (k >= 0 && k < n) near[std::size_t(k)].push_back(&x);
    }
    std::vector<SectionResult> res(static_cast<std::size_t>(n));
    tbb::parallel_for(tbb::blocked_range<int>(0, n, 1), [&](const tbb::blocked_range<int>& range) {
        for (int k = range.begin(); k < range.end(); ++k)
            res[std::size_t(k)] = examineSection(chi, region, start, end, xform, f, lo + (k + 0.5) * stepVoxels,
                                                 near[std::size_t(k)]);
    });
    struct Row {
        double stationMm = 0.0;
        bool multi = false, bulge = false;
        std::ptrdiff_t profileIndex = -1;
    };
    std::vector<Row> rows;  // the examined sections in order
    bool haveExample = false;
    for (const SectionResult& r : res) {
        if (!r.examined) continue;
        ++out.sections;
        out.openSections += r.open;
        out.flatSections += r.flat;
        if (r.lobes >= 2) ++out.multiLobeSections;
        rows.push_back({(r.station - lo) * voxel, r.lobes >= 2, false, -1});
        if (r.hasBone) {
            rows.back().profileIndex = std::ptrdiff_t(profile->sections.size());
            profile->sections.push_back(r.bone);
        }
        const bool better = r.lobes > out.maxLobes || (!haveExample && (r.flat || r.open));
        out.maxLobes = std::max(out.maxLobes, r.lobes);
        if (better) {
            haveExample = true;
            out.exampleStationMm = (r.station - lo) * voxel;
            out.exampleAreasMm2 = r.lobeAreasMm2;
            out.exampleLps = r.lobeCentroidLps;
            out.exampleMinWidthMm = r.minWidthMm;
            out.exampleMaxWidthMm = r.maxWidthMm;
        }
    }
    // A bone joined to the picked one's side at the threshold: one piece, larger than the bone's
    // own sections and with its centre pulled off their axis.
    // The bone's typical section: where another piece stands apart from it, its piece is the bone
    // alone; with fewer than 3 such sections, the median of all.
    auto& secs = profile->sections;
    std::vector<double> apart, all;
    for (const auto& sec : secs) {
        if (sec.several) apart.push_back(sec.areaMm2);
        all.push_back(sec.areaMm2);
    }
    const double typical = median(apart.size() >= 3 ? apart : all);
    std::vector<std::pair<double, Vec3d>> clean;
    for (const auto& sec : secs)
        if (sec.areaMm2 <= 1.1 * typical) clean.emplace_back(sec.station, sec.centre);
    QuadraticFit fit;
    if (typical > 0.0 && fitQuadratic(clean, fit)) {
        double bulgeArea = 0.0;
        for (Row& row : rows) {
            if (row.multi || row.profileIndex < 0) continue;
            BoneProfile::Section& sec = secs[std::size_t(row.profileIndex)];
            if (!(sec.areaMm2 > 1.2 * typical)) continue;
            Vec3d off = sec.centre - fit.at(sec.station);
            off -= axis * off.dot(axis);
            if (off.length() * voxel <= std::max(1.0, 0.1 * sec.radius * voxel)) continue;
            sec.bulge = sec.several = true;
            row.multi = row.bulge = true;
            ++out.multiLobeSections;
            ++out.bulgeSections;
        }
        // A bulge longer than 10 mm with no piece apart anywhere is the bone's own shape (a
        // trochanter, a flare): a bone joined to it over so long cannot be told from it.
        const double step = stepVoxels * voxel;
        const bool apartAnywhere = std::any_of(rows.begin(), rows.end(), [](const Row& r) { return r.multi && !r.bulge; });
        for (std::size_t a = 0; a < rows.size();) {
            if (!rows[a].bulge) {
                ++a;
                continue;
            }
            std::size_t b = a;  // the run a..b, gaps of one section bridged
            while (b + 1 < rows.size() && (rows[b + 1].bulge || (b + 2 < rows.size() && rows[b + 2].bulge))) ++b;
            while (!rows[b].bulge) --b;
            if (!apartAnywhere && rows[b].stationMm - rows[a].stationMm + step > 10.0)
                for (std::size_t k = a; k <= b; ++k) {
                    if (!rows[k].bulge) continue;
                    BoneProfile::Section& sec = secs[std::size_t(rows[k].profileIndex)];
                    sec.bulge = sec.several = false;
                    rows[k].bulge = rows[k].multi = false;
                    --out.multiLobeSections;
                    --out.bulgeSections;
                }
            a = b + 1;
        }
        for (const Row& row : rows) {
            if (!row.bulge || out.maxLobes >= 2) continue;  // the example, unless pieces apart showed one
            const BoneProfile::Section& sec = secs[std::size_t(row.profileIndex)];
            if (sec.areaMm2 <= bulgeArea) continue;
            bulgeArea = sec.areaMm2;
            out.exampleStationMm = row.stationMm;
            out.exampleLps = xform.indexToWorld(sec.centre);
            out.exampleAreasMm2 = {sec.areaMm2, typical};
            out.exampleJoined = true;
        }
        if (out.bulgeSections > 0) out.maxLobes = std::max<std::size_t>(out.maxLobes, 2);
    }
    // The sections that tell the picked bone's own centre and radius: not joined to another
    // bone, not much larger than the bone's typical section, and with a radius on the trend the
    // clean sections' radii follow (a quadratic fit, refitted without the ones off it by more
    // than ½ voxel): a sliver of a touching bone inflates the largest distance long before the area.
    std::vector<std::pair<double, Vec3d>> radii;
    for (const auto& sec : secs)
        if (sec.areaMm2 <= 1.1 * typical) radii.emplace_back(sec.station, Vec3d(sec.radius, 0.0, 0.0));
    QuadraticFit radiusFit;
    bool haveRadiusFit = fitQuadratic(radii, radiusFit);
    if (haveRadiusFit) {
        std::vector<std::pair<double, Vec3d>> kept;
        for (const auto& r : radii)
            if (std::abs(r.second[0] - radiusFit.at(r.first)[0]) <= 0.5) kept.push_back(r);
        if (kept.size() < radii.size()) haveRadiusFit = fitQuadratic(kept, radiusFit);
    }
    for (auto& sec : secs)
        sec.trusted = !sec.bulge && sec.areaMm2 <= 1.2 * typical &&
                      (!haveRadiusFit || sec.radius <= radiusFit.at(sec.station)[0] + 0.5);
    std::size_t run = 0;
    bool first = true;
    for (const Row& row : rows) {
        run = row.multi ? run + 1 : 0;
        out.longestLobeRunMm = std::max(out.longestLobeRunMm, double(run) * stepVoxels * voxel);
        if (!row.multi) continue;
        if (first) out.firstLobeStationMm = row.stationMm;
        first = false;
        out.lastLobeStationMm = row.stationMm;
    }
    return out;
}

namespace {

/// The picked bone's axis and radius along it, from the trusted sections: interpolated linearly
/// between them and held past the first and the last.
class PickedBone {
public:
    explicit PickedBone(const BoneProfile& profile) : mAxis(profile.axis) {
        for (const auto& s : profile.sections)
            if (s.trusted) mRef.push_back(s);
        std::sort(mRef.begin(), mRef.end(), [](const auto& a, const auto& b) { return a.station < b.station; });
    }
    bool empty() const { return mRef.empty(); }
    /// Distance of x from the axis, ⊥ it, and the cut there (the radius + ½ voxel), in voxels.
    void measure(const Vec3d& x, double& distance, double& cut) const {
        const double st = x.dot(mAxis);
        Vec3d centre;
        double radius = 0.0;
        if (st <= mRef.front().station) {
            centre = mRef.front().centre + mAxis * (st - mRef.front().station);
            radius = mRef.front().radius;
        } else if (st >= mRef.back().station) {
            centre = mRef.back().centre + mAxis * (st - mRef.back().station);
            radius = mRef.back().radius;
        } else {
            const auto hi = std::lower_bound(mRef.begin(), mRef.end(), st,
                                             [](const auto& s, double v) { return s.station < v; });
            const auto lo = hi - 1;
            const double t = (st - lo->station) / std::max(1e-9, hi->station - lo->station);
            centre = lo->centre + (hi->centre - lo->centre) * t;
            radius = lo->radius + (hi->radius - lo->radius) * t;
        }
        Vec3d d = x - centre;
        d -= mAxis * d.dot(mAxis);
        distance = d.length();
        cut = radius + 0.5;
    }
    /// Where the wall stands for a cut: the farthest voxel centre in χ lies just inside it.
    static double wall(double cut) { return cut - 0.5 + kWallVoxels; }
    static constexpr double kWallVoxels = 0.1;

private:
    Vec3d mAxis;
    std::vector<BoneProfile::Section> mRef;
};

}  // namespace

MaskGrid::Ptr separateTouchingBone(const ChiGrid& chi, const MaskGrid& region, const Plane& start, const Plane& end,
                                   const BoneProfile& profile, double margin) {
    auto removed = MaskGrid::create(false);
    removed->setTransform(chi.transform().copy());
    removed->setName("separated");
    const bool beside = std::any_of(profile.sections.begin(), profile.sections.end(),
                                    [](const BoneProfile::Section& s) { return s.several; });
    if (!beside) return removed;
    const PickedBone bone(profile);
    if (bone.empty()) return removed;
    CoordBBox box = region.evalActiveVoxelBoundingBox();
    box.expand(int(std::ceil(margin)) + 2);
    auto out = removed->getAccessor();
    const auto consider = [&](const Coord& c) {
        if (!box.isInside(c)) return;
        if (start.signedDistance(c) < -margin || end.signedDistance(c) > margin) return;
        double distance = 0.0, cut = 0.0;
        bone.measure(c.asVec3d(), distance, cut);
        if (distance > cut) out.setValueOn(c, true);
    };
    // χ's active voxels in the box, leaf by leaf (and any active tile voxel by voxel).
    using LeafT = MaskGrid::TreeType::LeafNodeType;
    const int dim = int(LeafT::DIM);
    const Coord b0(box.min().x() & ~(dim - 1), box.min().y() & ~(dim - 1), box.min().z() & ~(dim - 1));
    auto in = chi.getConstAccessor();
    for (int z = b0.z(); z <= box.max().z(); z += dim)
        for (int y = b0.y(); y <= box.max().y(); y += dim)
            for (int x = b0.x(); x <= box.max().x(); x += dim) {
                const Coord origin(x, y, z);
                if (const LeafT* leaf = chi.tree().probeConstLeaf(origin)) {
                    for (auto v = leaf->cbeginValueOn(); v; ++v) consider(v.getCoord());
                } else if (in.isValueOn(origin)) {  // an active tile covers the block
                    const CoordBBox block(origin, origin.offsetBy(dim - 1));
                    for (auto v = block.begin(); v; ++v) consider(*v);
                }
            }
    // The contact face, one layer deeper: a kept voxel of χ beside a cut-off one and farther from
    // the axis than the wall (the radius + kWallVoxels, PickedBone::wall) belongs to the other
    // bone too; the picked bone's free wall has no cut-off neighbour and keeps every voxel.
    std::vector<Coord> face;
    for (auto it = removed->cbeginValueOn(); it; ++it)
        for (int n = 0; n < 6; ++n) {
            Coord k = it.getCoord();
            k[n / 2] += (n % 2) ? 1 : -1;
            if (!in.isValueOn(k) || out.isValueOn(k) || !box.isInside(k)) continue;
            if (start.signedDistance(k) < -margin || end.signedDistance(k) > margin) continue;
            double distance = 0.0, cut = 0.0;
            bone.measure(k.asVec3d(), distance, cut);
            if (distance > PickedBone::wall(cut)) face.push_back(k);
        }
    for (const Coord& k : face) out.setValueOn(k, true);
    return removed;
}

std::vector<std::pair<Coord, float>> cutOffValues(const CtGrid& ct, const ChiGrid& chi, const MaskGrid& removed,
                                                  const BoneProfile& profile, float threshold) {
    std::vector<std::pair<Coord, float>> out;
    const PickedBone bone(profile);
    const float deep = threshold - 500.0f, floor = threshold - 2000.0f;
    auto ctAcc = ct.getConstAccessor();
    auto chiAcc = chi.getConstAccessor();
    auto cutAcc = removed.getConstAccessor();
    for (auto it = removed.cbeginValueOn(); it; ++it) {
        const Coord r = it.getCoord();
        float value = deep;
        if (!bone.empty()) {
            double dr = 0.0, cut = 0.0;
            bone.measure(r.asVec3d(), dr, cut);
            for (int n = 0; n < 6; ++n) {
                Coord k = r;
                k[n / 2] += (n % 2) ? 1 : -1;
                if (!chiAcc.isValueOn(k) || cutAcc.isValueOn(k)) continue;  // a kept voxel of bone
                double dk = 0.0, cutK = 0.0;
                bone.measure(k.asVec3d(), dk, cutK);
                const double wall = PickedBone::wall(cut);
                if (!(dr > dk) || wall < dk) continue;  // only edges that run outward across the wall
                const double t = std::clamp((wall - dk) / (dr - dk), 0.0, 1.0);
                const float vk = ctAcc.getValue(k);
                // The linear crossing between k and r at fraction t: vr = vk − (vk − ρ0) / t.
                const float vr = t > 0.0 ? float(double(vk) - double(vk - threshold) / t) : floor;
                value = std::min(value, vr);
            }
        }
        out.emplace_back(r, std::clamp(value, floor, threshold - 1.0f));
    }
    return out;
}

}  // namespace engine
