// SPDX-License-Identifier: Apache-2.0
#include "engine/cutting/bone_sections.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace engine {

bool SectionShape::multipleBones() const {
    return multiLobeSections >= 2 && double(multiLobeSections) >= 0.1 * double(sections);
}

bool SectionShape::notATube() const {
    return sections > 0 && double(flatSections + openSections) >= 0.5 * double(sections);
}


SectionShape examineBoneSections(const ChiGrid& chi, const MaskGrid& region, const Plane& start, const Plane& end,
                                 const openvdb::math::Transform& xform, double stepVoxels) {
    return examineBoneSections(chi, region, start, end, xform, stepVoxels, Coord(), Coord(), nullptr);
}

SectionShape examineBoneSections(const ChiGrid& chi, const MaskGrid& region, const Plane& start, const Plane& end,
                                 const openvdb::math::Transform& xform, double stepVoxels, const Coord& pickStart,
                                 const Coord& pickEnd, BoneProfile* profile) {
    SectionShape out;
    Vec3d axis = start.normal + end.normal;
    if (!(axis.length() > 0.0) || region.empty()) return out;
    axis.normalize();
    if (profile) profile->axis = axis;
    Vec3d e1 = std::abs(axis[0]) < 0.9 ? Vec3d(1, 0, 0) : Vec3d(0, 1, 0);
    e1 = (e1 - axis * e1.dot(axis)).unit();
    const Vec3d e2 = axis.cross(e1);
    const double voxel = xform.voxelSize()[0];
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
    std::vector<std::vector<const Vec3d*>> near(static_cast<std::size_t>(n));
    for (const Vec3d& x : m) {
        const int k = int(std::lround((x.dot(axis) - lo) / stepVoxels - 0.5));
        if (k >= 0 && k < n) near[std::size_t(k)].push_back(&x);
    }
    auto chiAcc = chi.getConstAccessor();
    auto mAcc = region.getConstAccessor();
    const double h = 0.5;  // sample spacing, voxels
    const double cellMm2 = h * h * voxel * voxel;
    bool haveExample = false;
    for (int k = 0; k < n; ++k) {
        const auto& pts = near[std::size_t(k)];
        if (pts.empty()) continue;
        const double station = lo + (k + 0.5) * stepVoxels;
        // A section a cutting plane crosses near the bone is partial: left out.
        bool partial = false;
        double u0 = std::numeric_limits<double>::max(), u1 = -u0, v0 = u0, v1 = -u0;
        for (const Vec3d* p : pts) {
            if (start.signedDistance(*p) < 2.0 || end.signedDistance(*p) > -2.0) partial = true;
            u0 = std::min(u0, p->dot(e1));
            u1 = std::max(u1, p->dot(e1));
            v0 = std::min(v0, p->dot(e2));
            v1 = std::max(v1, p->dot(e2));
        }
        if (partial) continue;
        u0 -= 3.0, v0 -= 3.0, u1 += 3.0, v1 += 3.0;
        const int nu = int(std::ceil((u1 - u0) / h)) + 1, nv = int(std::ceil((v1 - v0) / h)) + 1;
        if (std::int64_t(nu) * nv > 16'000'000) continue;  // a section far wider than any bone
        std::vector<unsigned char> bone(std::size_t(nu) * std::size_t(nv), 0), onM(bone.size(), 0);
        const auto at = [&](int i, int j) { return axis * station + e1 * (u0 + i * h) + e2 * (v0 + j * h); };
        for (int j = 0; j < nv; ++j)
            for (int i = 0; i < nu; ++i) {
                const Vec3d p = at(i, j);
                const Coord c(int(std::lround(p[0])), int(std::lround(p[1])), int(std::lround(p[2])));
                const std::size_t idx = std::size_t(j) * std::size_t(nu) + std::size_t(i);
                bone[idx] = chiAcc.isValueOn(c);
                onM[idx] = bone[idx] && mAcc.isValueOn(c);
            }
        // 2-D pieces (4-connected), the ones M reaches.
        std::vector<int> label(bone.size(), -1);
        struct Piece {
            double areaMm2 = 0.0;
            bool picked = false;
            Vec3d centroid{0.0};
            double minW = 0.0, maxW = 0.0;
            std::vector<std::size_t> samples;  ///< kept when the profile is wanted
        };
        std::vector<Piece> pieces;
        std::vector<std::size_t> stack, members;
        for (std::size_t s0 = 0; s0 < bone.size(); ++s0) {
            if (!bone[s0] || label[s0] >= 0) continue;
            const int id = int(pieces.size());
            Piece piece;
            members.clear();
            stack.assign(1, s0);
            label[s0] = id;
            while (!stack.empty()) {
                const std::size_t s = stack.back();
                stack.pop_back();
                members.push_back(s);
                piece.picked |= onM[s] != 0;
                const int i = int(s % std::size_t(nu)), j = int(s / std::size_t(nu));
                const int di[4] = {1, -1, 0, 0}, dj[4] = {0, 0, 1, -1};
                for (int q = 0; q < 4; ++q) {
                    const int x = i + di[q], y = j + dj[q];
                    if (x < 0 || y < 0 || x >= nu || y >= nv) continue;
                    const std::size_t t = std::size_t(y) * std::size_t(nu) + std::size_t(x);
                    if (bone[t] && label[t] < 0) {
                        label[t] = id;
                        stack.push_back(t);
                    }
                }
            }
            piece.areaMm2 = double(members.size()) * cellMm2;
            Vec3d c(0.0);
            for (std::size_t s : members) c += at(int(s % std::size_t(nu)), int(s / std::size_t(nu)));
            piece.centroid = xform.indexToWorld(c / double(members.size()));
            piece.minW = std::numeric_limits<double>::max();
            for (int a = 0; a < 36; ++a) {
                const double ang = M_PI * a / 36.0, cu = std::cos(ang), sv = std::sin(ang);
                double l = std::numeric_limits<double>::max(), r = -l;
                for (std::size_t s : members) {
                    const double x = (s % std::size_t(nu)) * h * cu + (s / std::size_t(nu)) * h * sv;
                    l = std::min(l, x);
                    r = std::max(r, x);
                }
                piece.minW = std::min(piece.minW, (r - l + h) * voxel);
                piece.maxW = std::max(piece.maxW, (r - l + h) * voxel);
            }
            if (profile) piece.samples = members;
            pieces.push_back(std::move(piece));
        }
        double largest = 0.0;
        for (const Piece& p : pieces)
            if (p.picked) largest = std::max(largest, p.areaMm2);
        std::vector<const Piece*> lobes;
        for (const Piece& p : pieces)
            if (p.picked && p.areaMm2 >= 3.0 && p.areaMm2 >= 0.1 * largest) lobes.push_back(&p);
        std::sort(lobes.begin(), lobes.end(), [](const Piece* a, const Piece* b) { return a->areaMm2 > b->areaMm2; });
        ++out.sections;
        const bool open = lobes.empty();
        const bool flat = !open && lobes.front()->minW < 0.25 * lobes.front()->maxW;
        out.openSections += open;
        out.flatSections += flat;
        if (lobes.size() >= 2) ++out.multiLobeSections;
        if (profile && !lobes.empty()) {
            // The picked bone's piece: the one nearest the segment between the picks.
            const Vec3d a = pickStart.asVec3d(), b = pickEnd.asVec3d();
            const auto segDist = [&](const Vec3d& x) {
                const Vec3d ab = b - a;
                const double t = std::clamp((x - a).dot(ab) / std::max(1e-12, ab.lengthSqr()), 0.0, 1.0);
                return (x - (a + ab * t)).length();
            };
            std::size_t nearest = 0;
            double best = std::numeric_limits<double>::max();
            for (std::size_t l = 0; l < lobes.size(); ++l)
                for (std::size_t smp : lobes[l]->samples) {
                    const double d = segDist(at(int(smp % std::size_t(nu)), int(smp / std::size_t(nu))));
                    if (d < best) {
                        best = d;
                        nearest = l;
                    }
                }
            BoneProfile::Section sec;
            sec.station = station;
            for (std::size_t smp : lobes[nearest]->samples) sec.centre += at(int(smp % std::size_t(nu)), int(smp / std::size_t(nu)));
            sec.centre /= double(lobes[nearest]->samples.size());
            for (std::size_t smp : lobes[nearest]->samples)
                sec.radius = std::max(sec.radius, (at(int(smp % std::size_t(nu)), int(smp / std::size_t(nu))) - sec.centre).length());
            sec.areaMm2 = lobes[nearest]->areaMm2;
            sec.several = lobes.size() >= 2;
            profile->sections.push_back(sec);
        }
        const bool better = lobes.size() > out.maxLobes || (!haveExample && (flat || open));
        out.maxLobes = std::max(out.maxLobes, lobes.size());
        if (better) {
            haveExample = true;
            out.exampleStationMm = (station - lo) * voxel;
            out.exampleAreasMm2.clear();
            Vec3d c(0.0);
            for (const Piece* p : lobes) {
                out.exampleAreasMm2.push_back(p->areaMm2);
                c += p->centroid;
            }
            out.exampleLps = lobes.empty() ? xform.indexToWorld(axis * station + e1 * (0.5 * (u0 + u1)) +
                                                                e2 * (0.5 * (v0 + v1)))
                                           : c / double(lobes.size());
            out.exampleMinWidthMm = lobes.empty() ? 0.0 : lobes.front()->minW;
            out.exampleMaxWidthMm = lobes.empty() ? 0.0 : lobes.front()->maxW;
        }
    }
    return out;
}

MaskGrid::Ptr separateTouchingBone(const ChiGrid& chi, const MaskGrid& region, const Plane& start, const Plane& end,
                                   const BoneProfile& profile, double margin) {
    auto removed = MaskGrid::create(false);
    removed->setTransform(chi.transform().copy());
    removed->setName("separated");
    std::vector<double> alone;
    for (const auto& s : profile.sections)
        if (s.several) alone.push_back(s.areaMm2);
    if (alone.empty()) return removed;
    std::nth_element(alone.begin(), alone.begin() + std::ptrdiff_t(alone.size() / 2), alone.end());
    const double median = alone[alone.size() / 2];
    std::vector<BoneProfile::Section> ref;  // the sections where the picked bone stands alone
    for (const auto& s : profile.sections)
        if (s.several || s.areaMm2 <= 1.2 * median) ref.push_back(s);
    std::sort(ref.begin(), ref.end(), [](const auto& a, const auto& b) { return a.station < b.station; });
    const Vec3d axis = profile.axis;
    const auto bone = [&](double st, Vec3d& centre, double& radius) {  // interpolated, held at the ends
        if (st <= ref.front().station) {
            centre = ref.front().centre + axis * (st - ref.front().station);
            radius = ref.front().radius;
            return;
        }
        if (st >= ref.back().station) {
            centre = ref.back().centre + axis * (st - ref.back().station);
            radius = ref.back().radius;
            return;
        }
        const auto hi = std::lower_bound(ref.begin(), ref.end(), st, [](const auto& s, double v) { return s.station < v; });
        const auto lo = hi - 1;
        const double t = (st - lo->station) / std::max(1e-9, hi->station - lo->station);
        centre = lo->centre + (hi->centre - lo->centre) * t;
        radius = lo->radius + (hi->radius - lo->radius) * t;
    };
    CoordBBox box = region.evalActiveVoxelBoundingBox();
    box.expand(int(std::ceil(margin)) + 2);
    auto out = removed->getAccessor();
    const auto consider = [&](const Coord& c) {
        if (!box.isInside(c)) return;
        if (start.signedDistance(c) < -margin || end.signedDistance(c) > margin) return;
        const Vec3d x = c.asVec3d();
        Vec3d centre;
        double radius = 0.0;
        bone(x.dot(axis), centre, radius);
        Vec3d d = x - centre;
        d -= axis * d.dot(axis);
        if (d.length() > radius + 0.5) out.setValueOn(c, true);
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
    return removed;
}

}  // namespace engine
