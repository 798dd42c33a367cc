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

namespace {

/// Hue in degrees of an RGB colour (0–255 each), and its saturation (max−min)/max.
std::pair<double, double> hueSaturation(const std::uint8_t* p) {
    const double r = p[0], g = p[1], b = p[2];
    const double mx = std::max({r, g, b}), mn = std::min({r, g, b});
    if (mx <= 0.0 || mx == mn) return {0.0, 0.0};
    double h = 0.0;
    if (mx == r) h = 60.0 * std::fmod((g - b) / (mx - mn), 6.0);
    else if (mx == g) h = 60.0 * ((b - r) / (mx - mn) + 2.0);
    else h = 60.0 * ((r - g) / (mx - mn) + 4.0);
    if (h < 0.0) h += 360.0;
    return {h, (mx - mn) / mx};
}

double hueDistance(double a, double b) {
    const double d = std::abs(a - b);
    return std::min(d, 360.0 - d);
}

const std::uint8_t* pixel(const Image& img, int x, int y) {
    return &img.rgb[(std::size_t(y) * std::size_t(img.width) + std::size_t(x)) * 3];
}

}  // namespace

// A slice of a 100-voxel-wide crop is enlarged to at least 512 px on its short side; its legend
// has one swatch per stage, and each swatch's colour is the colour the stage is drawn in on the
// slice (read back from the picture: a filled voxel's hue, or the outline's exact colour); the
// 10 mm bar is 10 mm of the slice's pixels; the edges carry the patient directions.
TEST(Preview, FramedSliceIsLargeAndItsLegendMatchesTheDrawnStages) {
    auto ct = CtGrid::create(-1000.0f);
    ct->setTransform(openvdb::math::Transform::createLinearTransform(0.5));
    auto fill = MaskGrid::create(false), line = MaskGrid::create(false), patch = MaskGrid::create(false);
    {
        auto a = ct->getAccessor();
        auto f = fill->getAccessor(), l = line->getAccessor(), q = patch->getAccessor();
        for (int x = 0; x < 100; ++x)
            for (int y = 0; y < 120; ++y)
                for (int z = 0; z < 8; ++z) {
                    const double d = std::hypot(x - 50.0, y - 60.0);
                    a.setValue(Coord(x, y, z), d < 30.0 ? 1200.0f : -50.0f);
                    if (d < 30.0 && x < 50) f.setValueOn(Coord(x, y, z));
                    if (d < 20.0) l.setValueOn(Coord(x, y, z));
                    if (x >= 70 && x < 76 && y >= 55 && y < 65) q.setValueOn(Coord(x, y, z));
                }
    }
    setVolumeIndexBox(*ct, CoordBBox(Coord(0), Coord(99, 119, 7)));
    auto elsewhere = MaskGrid::create(false);  // a stage on another slice only
    elsewhere->tree().setValueOn(Coord(10, 10, 7));
    const std::vector<MaskOverlay> overlays{{fill.get(), {0.1f, 0.8f, 0.2f}, 0.35f, false, "caps"},
                                            {line.get(), {1.0f, 0.85f, 0.0f}, 1.0f, true, "front (outline)"},
                                            {patch.get(), {0.2f, 0.5f, 1.0f}, 1.0f, false, "hole patch"},
                                            {elsewhere.get(), {0.9f, 0.1f, 0.9f}, 1.0f, false, "not in this slice"}};
    const FramedPicture framed = renderFramedSlice(*ct, 2, 4, -200.0f, 1800.0f, overlays, {}, std::nullopt, 512);
    EXPECT_GE(std::min(framed.content.width, framed.content.height), 512);
    EXPECT_GE(std::min(framed.image.width, framed.image.height), 512);
    EXPECT_EQ(framed.content.width, 100 * framed.scale);
    ASSERT_EQ(framed.swatches.size(), 3u) << "the legend lists what the slice shows, not the stage it does not cross";
    EXPECT_NEAR(framed.scaleBar.width, 10.0 / 0.5 * framed.scale, 1.0);
    // The pixel at the centre of voxel (x, y) of the axial slice (top row: the largest y).
    const auto at = [&](int x, int y) {
        return pixel(framed.image, framed.content.x + int((x + 0.5) * framed.scale),
                     framed.content.y + int((119 - y + 0.5) * framed.scale));
    };
    const auto swatch = [&](std::size_t i) {
        const PixelBox& b = framed.swatches[i];
        return pixel(framed.image, b.x + b.width / 2, b.y + b.height / 2);
    };
    for (std::size_t i = 0; i < 3; ++i)
        for (int c = 0; c < 3; ++c)
            EXPECT_NEAR(swatch(i)[c], 255.0 * overlays[i].colour[c], 1.0) << "swatch " << i << " is its stage's colour";
    // The translucent fill (inside the bone, left half, away from the outline): the swatch's hue.
    EXPECT_LT(hueDistance(hueSaturation(at(25, 60)).first, hueSaturation(swatch(0)).first), 8.0);
    EXPECT_GT(hueSaturation(at(25, 60)).second, 0.2);
    // The outline (the disc r < 20's leftmost voxel on row y = 60) and the opaque patch: the swatch's colour.
    const std::uint8_t* edge = at(50 - 19, 60);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(edge[c], swatch(1)[c], 1.0);
    const std::uint8_t* blue = at(72, 60);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(blue[c], swatch(2)[c], 1.0);
    // Identity axes: i → L, j → P, k → S.
    EXPECT_EQ(directionLetter(Vec3d(1, 0, 0)), "L");
    EXPECT_EQ(directionLetter(Vec3d(-0.2, -0.9, 0.1)), "A");
    EXPECT_EQ(directionLetter(Vec3d(0.1, 0.3, -0.8)), "I");
    // The frame draws the letters: the right margin holds dark-red ink, the left too.
    const auto inkIn = [&](int x0, int x1) {
        int ink = 0;
        for (int y = framed.content.y; y < framed.content.y + framed.content.height; ++y)
            for (int x = x0; x < x1; ++x) ink += pixel(framed.image, x, y)[0] > 120 && pixel(framed.image, x, y)[1] < 90;
        return ink;
    };
    EXPECT_GT(inkIn(framed.content.x + framed.content.width + 2, framed.image.width), 10);
    EXPECT_GT(inkIn(0, framed.content.x - 2), 10);
}

namespace {

/// A square of side `s` in the plane y = `y`, oriented with its normal along `normalSign`·y.
Mesh square(double s, double y, double normalSign) {
    Mesh m;
    m.points = {Vec3f(-s, float(y), -s), Vec3f(s, float(y), -s), Vec3f(s, float(y), s), Vec3f(-s, float(y), s)};
    if (normalSign > 0) m.triangles = {openvdb::Vec3I(0, 2, 1), openvdb::Vec3I(0, 3, 2)};
    else m.triangles = {openvdb::Vec3I(0, 1, 2), openvdb::Vec3I(0, 2, 3)};
    return m;
}

}  // namespace

// R faces the viewer: a patch is seen against its outward normal; a tube across its axis.
TEST(Preview, TheViewOfRFacesIt) {
    for (const double sign : {1.0, -1.0}) {
        const Mesh patch = square(10.0, 0.0, sign);
        Vec3d n(0.0);
        for (const auto& t : patch.triangles)
            n += (Vec3d(patch.points[t[1]]) - Vec3d(patch.points[t[0]])).cross(Vec3d(patch.points[t[2]]) - Vec3d(patch.points[t[0]]));
        const RenderParams v = viewFacing(patch);
        EXPECT_LT(v.viewDirection.unit().dot(n.unit()), -0.99) << "looking against the outward normal";
    }
    // A tube along S: the view is across it, from the anterior side.
    Mesh tube;
    const int around = 48;
    for (int k = 0; k < 2; ++k)
        for (int i = 0; i < around; ++i) {
            const double a = 2.0 * M_PI * i / around;
            tube.points.emplace_back(float(10 * std::cos(a)), float(10 * std::sin(a)), float(k * 60));
        }
    for (int i = 0; i < around; ++i) {
        const unsigned a = unsigned(i), b = unsigned((i + 1) % around);
        tube.triangles.emplace_back(a, b, b + around);
        tube.triangles.emplace_back(a, b + around, a + around);
    }
    const RenderParams v = viewFacing(tube);
    EXPECT_LT(std::abs(v.viewDirection.unit().z()), 1e-6);
    EXPECT_GT(v.viewDirection.unit().y(), 0.99) << "from the anterior side, looking posterior";
}

// A translucent layer in front leaves what it hides visible (tinted); an opaque one hides it.
TEST(Preview, ATranslucentLayerShowsTheSurfaceBehindIt) {
    const Mesh front = square(20.0, -5.0, -1.0), back = square(5.0, 0.0, -1.0);
    const auto centre = [&](float opacity) {
        RenderParams p;
        p.width = 200;
        p.height = 200;
        const Image img = renderMeshes({{&front, {0.8f, 0.8f, 0.8f}, 0.0, opacity, ""}, {&back, {1.0f, 0.5f, 0.0f}, 0.0, 1.0f, ""}}, p);
        const std::uint8_t* c = pixel(img, 100, 100);
        return std::array<int, 3>{c[0], c[1], c[2]};
    };
    const auto glass = centre(0.4f), wall = centre(1.0f);
    EXPECT_GT(glass[0] - glass[2], 80) << "orange shows through";
    EXPECT_LT(std::abs(wall[0] - wall[2]), 3) << "grey hides it";
}
