// SPDX-License-Identifier: Apache-2.0
#include "engine/cutting/region.h"

#include "engine/core/dense_mask.h"
#include "engine/core/errors.h"
#include "engine/core/mask_ops.h"
#include "engine/core/volume_info.h"

#include <cmath>
#include <deque>

namespace engine {

RegionResult extractRegion(const MaskGrid& boundary, const PlaneNeighbourhood& start,
                           const PlaneNeighbourhood& end, const Pick& pickStart, const Pick& pickEnd,
                           const CuttingParams& params) {
    const double h = uniformVoxelSize(boundary, "region");
    // Work in a dense box spanned by the picks and the search radius (the bone between the
    // planes lies within it unless it is wider than the search box; then we say so).
    CoordBBox box(Coord::minComponent(pickStart.voxel, pickEnd.voxel),
                  Coord::maxComponent(pickStart.voxel, pickEnd.voxel));
    box.expand(int(std::ceil(params.searchRadiusMm / h)));
    box.intersect(volumeIndexBox(boundary));
    DenseMask b(box), visited(box);
    b.load(boundary);
    // The barrier: N−(π_s) ∪ N+(π_e), marked visited so the propagation never enters them.
    for (const Coord& c : start.back) visited.set(c);
    for (const Coord& c : end.front) visited.set(c);
    RegionResult out;
    DenseMask region(box);
    std::deque<Coord> queue;
    for (const Coord& c : start.front)
        if (visited.testAndSet(c)) queue.push_back(c);
    while (!queue.empty()) {
        const Coord x = queue.front();
        queue.pop_front();
        region.set(x);
        for (const Coord& d : neighbours26()) {
            const Coord y = x + d;
            if (!box.isInside(y)) {
                out.reachedWorkBox = true;
                continue;
            }
            if (b.test(y) && visited.testAndSet(y)) queue.push_back(y);
        }
    }
    out.region = region.toGrid(boundary, "region");
    return out;
}

MaskGrid::Ptr endCap(const openvdb::GridBase& like, const std::vector<Coord>& seeds, const Plane& plane,
                     double delta, bool back, const std::string& name) {
    if (seeds.empty()) return emptyMaskLike(like, name);
    CoordBBox hull;  // H: the axis-aligned box of the seeds
    for (const Coord& c : seeds) hull.expand(c);
    const auto inSlab = [&](const Coord& c) {
        const double d = plane.signedDistance(c);
        return back ? (d > -delta && d < 0.0) : (d > 0.0 && d < delta);
    };
    DenseMask cap(hull);
    std::deque<Coord> queue;
    for (const Coord& c : seeds)
        if (cap.testAndSet(c)) queue.push_back(c);
    while (!queue.empty()) {
        const Coord x = queue.front();
        queue.pop_front();
        for (const Coord& d : neighbours6()) {
            const Coord y = x + d;
            if (hull.isInside(y) && inSlab(y) && cap.testAndSet(y)) queue.push_back(y);
        }
    }
    return cap.toGrid(like, name);
}

}  // namespace engine
