// SPDX-License-Identifier: Apache-2.0
#include "engine/core/errors.h"
#include "engine/core/volume_info.h"
#include "engine/preview/render.h"

#include <gtest/gtest.h>

using namespace engine;

namespace {

/// A CT grid of 40×30×20 voxels with a value pattern (so that a shifted crop would show).
CtGrid::Ptr patternGrid() {
    auto ct = CtGrid::create(-1000.0f);
    auto acc = ct->getAccessor();
    for (int x = 0; x < 40; ++x)
        for (int y = 0; y < 30; ++y)
            for (int z = 0; z < 20; ++z) acc.setValue(Coord(x, y, z), float(-200 + 37 * x + 11 * y + 5 * z));
    setVolumeIndexBox(*ct, CoordBBox(Coord(0), Coord(39, 29, 19)));
    return ct;
}

}  // namespace

// A windowed slice is exactly the matching part of the whole slice: same pixels, its size the
// window's (clipped to the volume), for every axis.
TEST(Preview, WindowedSliceIsTheCropOfTheWholeSlice) {
    const auto ct = patternGrid();
    const CoordBBox window(Coord(5, -10, 3), Coord(30, 12, 15));  // y reaches outside the volume
    for (int axis = 0; axis < 3; ++axis) {
        const int index = 7;
        const Image whole = renderSlice(*ct, axis, index, -200.0f, 1800.0f, {}, 2);
        const Image part = renderSlice(*ct, axis, index, -200.0f, 1800.0f, {}, 2, {}, window);
        CoordBBox clipped = window;
        clipped.intersect(CoordBBox(Coord(0), Coord(39, 29, 19)));
        const int ua = axis == 0 ? 1 : 0, va = axis == 2 ? 1 : 2;
        ASSERT_EQ(part.width, clipped.dim()[ua] * 2) << axis;
        ASSERT_EQ(part.height, clipped.dim()[va] * 2) << axis;
        // Pixel (u, v) of the crop is pixel (u + du, v + dv) of the whole slice (v runs down
        // from the box's maximum).
        const int du = clipped.min()[ua] * 2, dv = ((axis == 2 ? 29 : 19) - clipped.max()[va]) * 2;
        for (int v = 0; v < part.height; ++v)
            for (int u = 0; u < part.width; ++u)
                for (int c = 0; c < 3; ++c)
                    ASSERT_EQ(part.rgb[(std::size_t(v) * part.width + u) * 3 + c],
                              whole.rgb[(std::size_t(v + dv) * whole.width + (u + du)) * 3 + c])
                        << "axis " << axis << " pixel " << u << "," << v;
    }
    EXPECT_THROW(renderSlice(*ct, 2, 5, -200.0f, 1800.0f, {}, 2, {}, CoordBBox(Coord(100), Coord(120))), InvalidInput);
}
