// SPDX-License-Identifier: Apache-2.0
#include "tests/support/level_set_case.h"

#include "engine/core/dense_mask.h"
#include "engine/core/volume_info.h"
#include "engine/volume/bone_mask.h"
#include "tests/support/surface_truth.h"
#include "tests/support/test_support.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <map>
#include <sstream>

using namespace engine;

namespace testing_support {

namespace {

/// A number in [0, 1) from the seed and a stream index (splitmix64).
double unitHash(std::uint64_t seed, std::uint64_t stream) {
    std::uint64_t x = seed * 0x9e3779b97f4a7c15ULL + stream * 0xbf58476d1ce4e5b9ULL + 0x94d049bb133111ebULL;
    x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
    x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
    x ^= x >> 31;
    return double(x >> 11) * 0x1.0p-53;
}

std::string format(double v, int digits) {
    char b[32];
    std::snprintf(b, sizeof b, "%.*f", digits, v);
    return b;
}

constexpr double kPickStationMm = 12.0;

}  // namespace

std::string LevelSetCase::name() const {
    std::ostringstream s;
    s << family << "_h" << format(voxelMm, 2);
    if (family == "tube") s << "_c" << format(cortexMm, 1);
    s << (sampling == PhantomSampling::Box ? "_box" : "_point") << "_s" << seed;
    if (!defectsMm.empty()) s << "_defect" << format(defectsMm[0], 1);
    if (!pitsMm.empty()) s << "_pit" << format(pitsMm[0], 1);
    if (tubeRadiusMm != 11.0) s << "_r" << format(tubeRadiusMm, 1);
    if (canalOffsetMm != 0.0) s << "_e" << format(canalOffsetMm, 2);
    if (deltaMm != 2.5) s << "_d" << format(deltaMm, 1);
    if (resampleMm) s << "_resampled" << format(*resampleMm, 3);
    return s.str();
}

PhantomParams phantomOf(const LevelSetCase& c) {
    const double h = c.voxelMm;
    PhantomParams p;
    if (c.family == "long-bone") {
        // The default grid's extent (127 × 127 × 159 intervals of 0.6 mm) at this voxel size.
        const std::int64_t n = std::int64_t(std::lround(76.2 / h)) + 1, nz = std::int64_t(std::lround(95.4 / h)) + 1;
        p = presetParams("long-bone", n, n, nz, Vec3d(h));
    } else {
        LongBoneParams bone;
        bone.outerRadiusMm = c.tubeRadiusMm;
        bone.cortexMm = c.cortexMm;
        bone.canalOffsetMm = c.canalOffsetMm;
        bone.canalOffsetAngleDeg = 220.0;
        bone.tiltDeg = 15.0;
        bone.azimuthDeg = 30.0 + 37.0 * double(c.seed - 1);
        bone.radiusVariation = 0.06;
        bone.wavelengthMm = 90.0;
        const double angles[] = {150.0, 220.0, 300.0};
        const double stations[] = {-0.45, 0.0, 0.45};
        for (std::size_t i = 0; i < c.foraminaMm.size(); ++i)
            bone.holes.push_back({stations[i % 3] * kPickStationMm, angles[i % 3], c.foraminaMm[i]});
        for (const double d : c.defectsMm) bone.holes.push_back({0.05 * kPickStationMm, 40.0, d});
        for (std::size_t i = 0; i < c.pitsMm.size(); ++i)
            bone.holes.push_back({(0.25 - 0.5 * double(i)) * kPickStationMm, 80.0 + 45.0 * double(i), c.pitsMm[i], 1.5});
        p.longBones = {bone};
        // Room for the bone's 15° tilt across the volume and for the initial sphere's cut.
        const double lateral = 2.0 * (c.tubeRadiusMm + 11.0), length = 50.0;
        p.dims[0] = p.dims[1] = std::int64_t(std::lround(lateral / h)) + 1;
        p.dims[2] = std::int64_t(std::lround(length / h)) + 1;
        p.spacingMm = Vec3d(h);
        p.hasBead = false;
        p.blurMm = std::max(0.5, 0.45 * h);
        p.pickStartMm = pointOnOuterWall(bone, -kPickStationMm);
        p.pickEndMm = pointOnOuterWall(bone, kPickStationMm);
        p.suggestedHoleDiameterMm = c.deltaMm;
    }
    p.seed = c.seed;
    p.sampling = c.sampling;
    p.integerHu = c.integerHu;
    if (c.sampling == PhantomSampling::Box) p.blurMm = 0.0;  // partial volume from the box alone
    // Where the grid falls on the bone: a sub-voxel shift of the volume.
    p.volumeCentreMm += Vec3d(unitHash(c.seed, 1) - 0.5, unitHash(c.seed, 2) - 0.5, unitHash(c.seed, 3) - 0.5) * h;
    return p;
}

LevelSetScene::LevelSetScene(const LevelSetCase& c)
    : input(c), params(phantomOf(c)), phantom(std::make_unique<Phantom>(params)) {
    threshold = suggestedThreshold(params);
    deltaMm = c.family == "long-bone" ? params.suggestedHoleDiameterMm : c.deltaMm;
    CtLoadParams load;
    load.boneBandThreshold = threshold;
    load.voxelSize = c.resampleMm;
    volume.ct = loadPhantom(*phantom, load);
    ThresholdParams t;
    t.boneThreshold = threshold;
    volume.chi = engine::threshold(*volume.ct, t);
    volume.boundary = boundaryPoints(*volume.chi);
    voxelMm = uniformVoxelSize(*volume.ct, "sweep");
    StageLog log;
    CuttingParams cp;
    cp.holeDiameterMm = deltaMm;
    cut = runCut(volume, params.pickStartMm, params.pickEndMm, cp, log, Progress::none());
}

OuterFrontParams LevelSetScene::frontParams() const {
    OuterFrontParams fp;
    fp.holeDiameterMm = deltaMm;
    fp.keepInitialPhi = false;
    fp.normalRadiusMm = input.normalRadiusMm;
    return fp;
}

LevelSetVerdict runLevelSetCase(const LevelSetCase& c, FrontEngine engine, bool diagnose) {
    const auto t0 = std::chrono::steady_clock::now();
    LevelSetVerdict v;
    v.input = c;
    const LevelSetScene scene(c);
    const PhantomParams& p = scene.params;
    const Phantom& phantom = *scene.phantom;
    const float rho0 = scene.threshold;
    const double delta = scene.deltaMm;
    const VolumeStages& volume = scene.volume;
    const double h = scene.voxelMm;
    const CutResult& cut = scene.cut;
    StageLog log;
    OuterFrontParams fp = scene.frontParams();
    if (diagnose) fp.snapshotEvery = 10;
    const auto t1 = std::chrono::steady_clock::now();
    const FrontStageResult front = runOuterFront(volume, cut, fp, engine, log, Progress::none());
    v.levelSetSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
    HoleFillingParams hp;
    hp.boneThreshold = rho0;
    hp.holeDiameterMm = delta;
    const OuterSurfaceResult surface = runOuterSurface(volume, cut, front, hp, {}, log, Progress::none());

    const OuterFrontResult& f = front.front;
    v.steps = f.iterations;
    v.converged = f.converged;
    v.tauMax = f.params.tauMax;
    v.speedMm = f.params.speedMm;
    v.leaks = front.leaks;
    v.erodedFraction = front.erosion.fraction();
    v.boneWidthMm = front.erosion.boneWidthMm;
    if (v.erodedFraction > kErodedRegionWarning) v.warnings.push_back("bone_eroded");
    for (const auto& w : cut.warnings) {
        (void)w;
        v.warnings.push_back("cutting");
    }
    if (!f.converged) v.warnings.push_back("iteration_cap");
    for (std::size_t i = 0; i < front.leaks.size(); ++i) v.warnings.push_back("front_leak");

    const auto& xf = volume.ct->transform();
    // The landing distance: how far the sphere's front travels to the farthest point of the
    // true outer wall between the planes it must reach (the wall points of M).
    double landing = 0.0;
    for (auto it = cut.region->cbeginValueOn(); it; ++it) {
        const Vec3d x = xf.indexToWorld(it.getCoord());
        if (std::abs(phantom.outerWallDistance(x)) > h) continue;
        landing = std::max(landing, f.sphere.radiusVoxels - (it.getCoord().asVec3d() - f.sphere.centre).length());
    }
    v.landingMm = landing * h;
    v.expectedSteps = int(std::ceil(v.landingMm / v.speedMm)) + v.tauMax + 1;

    // The canal between the planes must stay inside; no final front point may lie on its wall.
    const Plane& ps = cut.planeStart.plane;
    const Plane& pe = cut.planeEnd.plane;
    const auto between = [&](const Coord& q) { return ps.signedDistance(q) >= 0.0 && pe.signedDistance(q) <= 0.0; };
    CoordBBox box = cut.region->evalActiveVoxelBoundingBox();
    box.expand(2);
    auto inside = f.inside->getConstAccessor();
    for (int x = box.min().x(); x <= box.max().x(); ++x)
        for (int y = box.min().y(); y <= box.max().y(); ++y)
            for (int z = box.min().z(); z <= box.max().z(); ++z) {
                const Coord q(x, y, z);
                if (!between(q) || phantom.canalDistance(xf.indexToWorld(q)) >= -0.5 * h) continue;
                ++v.canalVoxels;
                v.canalLost += !inside.isValueOn(q);
            }
    // A front point on the inner surface: in the canal, or with an outside face neighbour in it
    // (the front faces the canal). On a cortex thinner than two voxels the outer wall's front
    // points lie within a voxel of the canal wall, so nearness alone does not tell.
    for (auto it = f.front->cbeginValueOn(); it; ++it) {
        const Coord q = it.getCoord();
        if (!between(q)) continue;
        bool faces = phantom.canalDistance(xf.indexToWorld(q)) < 0.0;
        for (const Coord& d : neighbours6())
            if (!faces && !inside.isValueOn(q + d)) faces = phantom.canalDistance(xf.indexToWorld(q + d)) < 0.0;
        v.frontOnInner += faces;
    }

    if (diagnose && f.snapshots.size() > 2) {
        // Points that left the inside between successive snapshots from the landing on: where.
        const int landed = int(std::ceil(v.landingMm / v.speedMm));
        for (std::size_t i = 1; i < f.snapshots.size(); ++i) {
            if (f.snapshots[i].step < landed) continue;
            auto before = f.snapshots[i - 1].phi->getConstAccessor();
            std::size_t n = 0, bone = 0, betweenN = 0, caps = 0, nearWall = 0, nearCanal = 0;
            double dsMin = 1e9, dsMax = -1e9, deMin = 1e9, deMax = -1e9;
            for (auto it = f.snapshots[i].phi->cbeginValueOn(); it; ++it) {
                if (*it < 0.0f) continue;
                const Coord q = it.getCoord();
                if (!(before.getValue(q) < 0.0f)) continue;
                ++n;
                const Vec3d x = xf.indexToWorld(q);
                bone += volume.chi->tree().isValueOn(q);
                betweenN += between(q);
                caps += cut.capStart->tree().isValueOn(q) || cut.capEnd->tree().isValueOn(q);
                nearWall += std::abs(phantom.outerWallDistance(x)) < 2.0 * h;
                nearCanal += phantom.canalDistance(x) < 2.0 * h;
                const double ds = ps.signedDistance(q) * h, de = pe.signedDistance(q) * h;
                const bool watched = front.watch->tree().isValueOn(q);
                if (watched)
                    std::fprintf(stderr, "  watched: %d %d %d  dis to pi_s %.2f, to pi_e %.2f mm, outer wall %.2f, canal %.2f mm, bone %d\n",
                                 q.x(), q.y(), q.z(), ds, de, phantom.outerWallDistance(x), phantom.canalDistance(x),
                                 int(volume.chi->tree().isValueOn(q)));
                dsMin = std::min(dsMin, ds);
                dsMax = std::max(dsMax, ds);
                deMin = std::min(deMin, de);
                deMax = std::max(deMax, de);
            }
            if (n == 0) continue;
            std::fprintf(stderr,
                         "steps %d-%d: %zu flipped (bone %zu, between planes %zu, caps %zu, near outer wall %zu, near "
                         "canal %zu); dis to pi_s [%.1f, %.1f] mm, to pi_e [%.1f, %.1f] mm\n",
                         f.snapshots[i - 1].step, f.snapshots[i].step, n, bone, betweenN, caps, nearWall, nearCanal, dsMin,
                         dsMax, deMin, deMax);
        }
    }
    if (diagnose) {
        for (const FrontLeak& l : v.leaks)
            std::fprintf(stderr, "  leak: %zu points around (%.2f, %.2f, %.2f), opening %s %.2f mm at (%.2f, %.2f, %.2f), chamber %.2f mm\n",
                         l.points, l.positionLps[0], l.positionLps[1], l.positionLps[2], l.openingFound ? "found" : "not found",
                         l.openingDiameterMm, l.openingLps[0], l.openingLps[1], l.openingLps[2], l.chamberDiameterMm);
        for (const Vec3d& pick : {p.pickStartMm, p.pickEndMm})
            std::fprintf(stderr, "  pick (%.2f, %.2f, %.2f)\n", pick[0], pick[1], pick[2]);
        const Vec3d axis = phantom.axisTangentAt(p.pickStartMm);
        for (const CuttingPlane* cp : {&cut.planeStart, &cut.planeEnd}) {
            const Vec3d nrm = cp->plane.normal;
            std::fprintf(stderr, "  plane normal (index) (%.3f, %.3f, %.3f), axis (%.3f, %.3f, %.3f): %.1f deg, |N| %zu, evaluations %d\n",
                         nrm[0], nrm[1], nrm[2], axis[0], axis[1], axis[2],
                         std::acos(std::min(1.0, std::abs(nrm.dot(axis)) / nrm.length())) * 180.0 / M_PI, cp->neighbourhoodSize, cp->evaluations);
        }
        for (const auto& w : cut.warnings) std::fprintf(stderr, "  cut warning: %s\n", w.c_str());
        for (std::size_t i = 0; i < p.longBones[0].holes.size(); ++i) {
            const Vec3d c = phantom.holeCentreOnWall(i);
            std::fprintf(stderr, "  hole %zu (%.2f mm) at (%.2f, %.2f, %.2f)\n", i, p.longBones[0].holes[i].diameterMm, c[0],
                         c[1], c[2]);
            // The final front and R along the hole's axis, from outside to the canal.
            const Vec3d e = phantom.holeDirection(i);
            for (double t = 1.0; t >= -p.longBones[0].cortexMm - 1.0; t -= 0.5 * h) {
                const Vec3d x = c + e * t;
                const Coord q = Coord::round(xf.worldToIndex(x));
                const auto on = [&](const engine::MaskGrid::Ptr& g) { return int(g && g->tree().isValueOn(q)); };
                std::fprintf(stderr,
                             "    t %+.2f: chi %d inside %d front %d patch %d removed %d added %d layer %d ct %.0f\n", t,
                             int(volume.chi->tree().isValueOn(q)), int(f.inside->tree().isValueOn(q)),
                             int(f.front->tree().isValueOn(q)), on(surface.holes.holePatch),
                             on(surface.holes.patchRemoved), on(surface.holes.patchAdded), on(surface.holes.surfaceLayer),
                             volume.ct->tree().getValue(q));
            }
        }
        for (const auto& pt : surface.surface.mesh.points) {
            const Vec3d x(pt);
            if (phantom.canalDistance(x) < std::min(h, std::abs(phantom.outerWallDistance(x))))
                std::fprintf(stderr, "  R vertex near the canal: (%.2f, %.2f, %.2f) canal %.2f, outer wall %.2f mm\n", x[0],
                             x[1], x[2], phantom.canalDistance(x), phantom.outerWallDistance(x));
        }
    }
    if (diagnose) {
        // R's boundary vertices off the planes (a hole in R, or an edge of the band).
        int shown = 0;
        const Mesh& m = surface.surface.mesh;
        for (std::uint32_t b : boundaryVertices(m)) {
            const Vec3d x(m.points[b]);
            const Vec3d i = xf.worldToIndex(x);
            const double ds = cut.planeStart.plane.signedDistance(i) * h, de = cut.planeEnd.plane.signedDistance(i) * h;
            if (std::min(std::abs(ds), std::abs(de)) <= 0.01 || ++shown > 40) continue;
            const Coord q = Coord::round(i);
            std::fprintf(stderr, "  R boundary off the planes: (%.2f, %.2f, %.2f) dis to pi_s %.2f, pi_e %.2f mm, outer wall %.2f, canal %.2f mm, voxel (%d, %d, %d) layer %d cap %d%d restored %d\n",
                         x[0], x[1], x[2], ds, de, phantom.outerWallDistance(x), phantom.canalDistance(x), q.x(), q.y(), q.z(),
                         int(surface.holes.surfaceLayer->tree().isValueOn(q)), int(cut.capStart->tree().isValueOn(q)),
                         int(cut.capEnd->tree().isValueOn(q)),
                         surface.holes.airRestored ? int(surface.holes.airRestored->tree().isValueOn(q)) : -1);
        }
    }
    if (diagnose) {
        // R's boundary loops: size, centre and distance to the planes.
        const Mesh& m = surface.surface.mesh;
        std::map<std::pair<std::uint32_t, std::uint32_t>, int> uses;
        for (const auto& t : m.triangles)
            for (int k = 0; k < 3; ++k) ++uses[{std::min(t[k], t[(k + 1) % 3]), std::max(t[k], t[(k + 1) % 3])}];
        std::map<std::uint32_t, std::uint32_t> parent;
        const std::function<std::uint32_t(std::uint32_t)> find = [&](std::uint32_t x) {
            return parent[x] == x ? x : parent[x] = find(parent[x]);
        };
        for (const auto& [e, n] : uses)
            if (n == 1) {
                parent.emplace(e.first, e.first);
                parent.emplace(e.second, e.second);
                parent[find(e.first)] = find(e.second);
            }
        std::map<std::uint32_t, std::vector<std::uint32_t>> loops;
        for (const auto& [x, _] : parent) loops[find(x)].push_back(x);
        for (const auto& [root, vs] : loops) {
            Vec3d c(0.0);
            double ds = 0, de = 0;
            for (std::uint32_t x : vs) {
                c += Vec3d(m.points[x]);
                const Vec3d i = xf.worldToIndex(Vec3d(m.points[x]));
                ds += cut.planeStart.plane.signedDistance(i) * h / double(vs.size());
                de += cut.planeEnd.plane.signedDistance(i) * h / double(vs.size());
            }
            c /= double(vs.size());
            std::fprintf(stderr, "  R boundary loop: %zu vertices around (%.2f, %.2f, %.2f), mean dis to pi_s %.3f, pi_e %.3f mm\n",
                         vs.size(), c[0], c[1], c[2], ds, de);
        }
    }
    const MeshQuality& q = surface.quality;
    v.components = q.components;
    v.boundaryLoops = q.boundaryLoops;
    v.nonManifold = q.nonManifoldEdges + q.nonManifoldVertices;
    v.eulerCharacteristic = long(q.eulerCharacteristic);
    if (q.components != 1 || q.boundaryLoops != 2 || !q.isManifold()) v.warnings.push_back("surface_topology");
    const WallStats w = wallStats(surface.surface.mesh, phantom, h);
    v.wallMean = w.mean;
    v.wallP99 = w.p99;
    v.coverage = wallCoverage(surface.surface.mesh, phantom, xf, h, delta);
    v.boundaryOffPlaneMm = surface.boundaryOffPlaneMm;
    v.selfIntersections = surface.selfIntersections;
    const StrayVertices s = strayVertices(surface.surface.mesh, phantom, h);
    v.onCanal = s.onCanal;
    v.onOtherBone = s.onOtherBone;
    v.deepestInCanalMm = s.deepestInCanalMm;
    v.wall = surface.holes.wall;
    if (v.wall.thin()) v.warnings.push_back("thin_wall");
    if (diagnose) std::fprintf(stderr, "  R's deepest vertex inside the canal: %.2f mm\n", s.deepestInCanalMm);
    v.caseSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return v;
}

std::string LevelSetVerdict::failures() const {
    std::ostringstream f;
    const auto add = [&](const std::string& what) { f << (f.tellp() > 0 ? "; " : "") << what; };
    if (canalLost > 0) add("canal lost " + std::to_string(canalLost) + " of " + std::to_string(canalVoxels) + " voxels");
    if (frontOnInner > 0) add(std::to_string(frontOnInner) + " front points on the canal wall");
    if (!leaks.empty()) add(std::to_string(leaks.size()) + " front_leak");
    if (erodedFraction > kErodedRegionWarning) add("bone_eroded (" + format(100.0 * erodedFraction, 1) + " % of M)");
    if (!converged) add("iteration cap");
    const double bound = 1.5 * (landingMm / speedMm + tauMax);
    if (double(steps) > bound) add(std::to_string(steps) + " steps > 1.5 (landing/γ + τ_max) = " + format(bound, 0));
    if (components != 1 || boundaryLoops != 2 || nonManifold != 0 || eulerCharacteristic != 0)
        add("R: " + std::to_string(components) + " components, " + std::to_string(boundaryLoops) + " loops, χ = " +
            std::to_string(eulerCharacteristic) + ", " + std::to_string(nonManifold) + " non-manifold");
    if (wallMean > 0.25 || wallP99 > 0.6) add("R off the wall: mean " + format(wallMean, 2) + ", p99 " + format(wallP99, 2) + " voxels");
    if (coverage < 0.99) add("R covers " + format(100.0 * coverage, 1) + " % of the wall");
    if (!(boundaryOffPlaneMm <= 0.01)) add("R's boundary " + format(boundaryOffPlaneMm, 3) + " mm off the planes");
    if (selfIntersections > 0) add("R has " + std::to_string(selfIntersections) + " self-intersecting triangle pairs");
    if (onCanal > 0 || onOtherBone > 0)
        add("R vertices on the canal " + std::to_string(onCanal) + ", on another bone " + std::to_string(onOtherBone));
    return f.str();
}

std::string LevelSetVerdict::header() {
    return "case\tfamily\tvoxel_mm\tcortex_mm\tsampling\tseed\tsteps\texpected_steps\tlanding_mm\tconverged\tcanal_lost\t"
           "front_on_inner\tleaks\teroded_pct\tcomponents\tloops\teuler\twall_mean_vox\twall_p99_vox\tcoverage\tboundary_off_plane_mm\tself_intersections\twall_under_r_vox\tthinnest_stretch_vox\tthin_wall\tlevel_set_s\tcase_s\t"
           "failures";
}

std::string LevelSetVerdict::row() const {
    std::ostringstream r;
    r << input.name() << '\t' << input.family << '\t' << format(input.voxelMm, 2) << '\t'
      << (input.family == "tube" ? format(input.cortexMm, 1) : "-") << '\t'
      << (input.sampling == PhantomSampling::Box ? "box" : "point") << '\t' << input.seed << '\t' << steps << '\t'
      << expectedSteps << '\t' << format(landingMm, 2) << '\t' << (converged ? 1 : 0) << '\t' << canalLost << '\t'
      << frontOnInner << '\t' << leaks.size() << '\t' << format(100.0 * erodedFraction, 2) << '\t' << components << '\t' << boundaryLoops << '\t'
      << eulerCharacteristic << '\t' << format(wallMean, 3) << '\t' << format(wallP99, 3) << '\t' << format(coverage, 4)
      << '\t' << format(boundaryOffPlaneMm, 6) << '\t' << selfIntersections << '\t' << format(wall.medianVoxels, 2) << '\t' << format(wall.thinnestVoxels, 2) << '\t' << (wall.thin() ? 1 : 0) << '\t' << format(levelSetSeconds, 3) << '\t' << format(caseSeconds, 2) << '\t' << failures();
    return r.str();
}

std::vector<LevelSetCase> fullSweep() {
    std::vector<LevelSetCase> cases;
    for (int i = 0; i <= 15; ++i) {
        const double h = 0.25 + 0.05 * i;
        for (const double cortex : {1.5, 2.0, 2.6, 3.2, 4.2})
            for (const PhantomSampling s : {PhantomSampling::Point, PhantomSampling::Box})
                for (std::uint64_t seed = 1; seed <= 3; ++seed) {
                    LevelSetCase c;
                    c.voxelMm = h;
                    c.cortexMm = cortex;
                    c.sampling = s;
                    c.seed = seed;
                    cases.push_back(c);
                }
    }
    for (int i = 0; i <= 15; ++i)
        for (std::uint64_t seed = 1; seed <= 3; ++seed) {
            LevelSetCase c;
            c.family = "long-bone";
            c.voxelMm = 0.25 + 0.05 * i;
            c.seed = seed;
            cases.push_back(c);
        }
    return cases;
}

}  // namespace testing_support
