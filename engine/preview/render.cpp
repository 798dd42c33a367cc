// SPDX-License-Identifier: Apache-2.0
#include "engine/preview/render.h"

#include "engine/core/errors.h"
#include "engine/core/volume_info.h"

#include <png.h>

#include <cairo.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>

namespace engine {

void Image::set(int x, int y, std::uint8_t r, std::uint8_t g, std::uint8_t b) {
    if (x < 0 || y < 0 || x >= width || y >= height) return;
    std::uint8_t* p = &rgb[(std::size_t(y) * std::size_t(width) + std::size_t(x)) * 3];
    p[0] = r;
    p[1] = g;
    p[2] = b;
}

ViewAxes viewAxes(const RenderParams& params) {
    ViewAxes a;
    a.forward = params.viewDirection;
    a.forward.normalize();
    a.right = a.forward.cross(params.up);
    if (a.right.length() < 1e-9) a.right = a.forward.cross(Vec3d(1, 0, 0));
    a.right.normalize();
    a.up = a.right.cross(a.forward);
    return a;
}

Image renderMeshes(const std::vector<MeshLayer>& layers, const RenderParams& params, double* pixelsPerMm) {
    const ViewAxes axes = viewAxes(params);
    const Vec3d &right = axes.right, &upv = axes.up, &forward = axes.forward;
    // Frame: the projected bounding box of the framed layers' points.
    double lo[2] = {std::numeric_limits<double>::max(), std::numeric_limits<double>::max()};
    double hi[2] = {-lo[0], -lo[1]};
    for (std::size_t l = 0; l < layers.size(); ++l) {
        if (!params.frameLayers.empty() &&
            std::find(params.frameLayers.begin(), params.frameLayers.end(), l) == params.frameLayers.end())
            continue;
        for (const auto& p : layers[l].mesh->points) {
            const Vec3d q(p);
            const double u = q.dot(right), v = q.dot(upv);
            lo[0] = std::min(lo[0], u);
            hi[0] = std::max(hi[0], u);
            lo[1] = std::min(lo[1], v);
            hi[1] = std::max(hi[1], v);
        }
    }
    Image img(params.width, params.height, 255);
    if (pixelsPerMm) *pixelsPerMm = 0.0;
    if (lo[0] > hi[0]) return img;
    const double spanU = hi[0] - lo[0], spanV = hi[1] - lo[1];
    const double usable = 1.0 - 2.0 * params.marginFraction;
    const double scale = std::min(params.width * usable / std::max(spanU, 1e-9),
                                  params.height * usable / std::max(spanV, 1e-9));
    if (pixelsPerMm) *pixelsPerMm = scale;
    const double cu = 0.5 * (lo[0] + hi[0]), cv = 0.5 * (lo[1] + hi[1]);
    const std::size_t pixels = std::size_t(params.width) * std::size_t(params.height);
    // Opaque layers first; then each pixel's nearest translucent fragment in front of them.
    std::vector<double> depth(pixels, std::numeric_limits<double>::max());
    std::vector<double> glassDepth(pixels, std::numeric_limits<double>::max());
    std::vector<std::array<float, 4>> glass(pixels, {0.0f, 0.0f, 0.0f, 0.0f});
    for (const bool translucentPass : {false, true})
        for (const auto& layer : layers) {
            if ((layer.opacity < 1.0f) != translucentPass) continue;
            const Mesh& m = *layer.mesh;
            for (const auto& t : m.triangles) {
                Vec3d w[3];
                double sx[3], sy[3], sz[3];
                for (int k = 0; k < 3; ++k) {
                    w[k] = Vec3d(m.points[t[k]]);
                    sx[k] = 0.5 * params.width + (w[k].dot(right) - cu) * scale;
                    sy[k] = 0.5 * params.height - (w[k].dot(upv) - cv) * scale;
                    sz[k] = w[k].dot(forward) - layer.depthBiasMm;
                }
                // The pixels whose centres (x + 0.5, y + 0.5) lie in the triangle's screen box: most
                // triangles of a CT surface cover a few pixels or none, so the box test comes first.
                const int x0 = std::max(0, int(std::ceil(std::min({sx[0], sx[1], sx[2]}) - 0.5)));
                const int x1 = std::min(params.width - 1, int(std::floor(std::max({sx[0], sx[1], sx[2]}) - 0.5)));
                const int y0 = std::max(0, int(std::ceil(std::min({sy[0], sy[1], sy[2]}) - 0.5)));
                const int y1 = std::min(params.height - 1, int(std::floor(std::max({sy[0], sy[1], sy[2]}) - 0.5)));
                if (x0 > x1 || y0 > y1) continue;
                Vec3d n = (w[1] - w[0]).cross(w[2] - w[0]);
                const double len = n.length();
                if (len <= 0) continue;
                n /= len;
                const double shade = 0.25 + 0.75 * std::abs(n.dot(forward));
                const double area = (sx[1] - sx[0]) * (sy[2] - sy[0]) - (sx[2] - sx[0]) * (sy[1] - sy[0]);
                if (std::abs(area) < 1e-12) continue;
                for (int y = y0; y <= y1; ++y)
                    for (int x = x0; x <= x1; ++x) {
                        const double px = x + 0.5, py = y + 0.5;
                        const double b0 = ((sx[1] - px) * (sy[2] - py) - (sx[2] - px) * (sy[1] - py)) / area;
                        const double b1 = ((sx[2] - px) * (sy[0] - py) - (sx[0] - px) * (sy[2] - py)) / area;
                        const double b2 = 1.0 - b0 - b1;
                        if (b0 < 0 || b1 < 0 || b2 < 0) continue;
                        const double z = b0 * sz[0] + b1 * sz[1] + b2 * sz[2];
                        const std::size_t at = std::size_t(y) * std::size_t(params.width) + std::size_t(x);
                        if (z >= depth[at]) continue;
                        if (translucentPass) {
                            if (z >= glassDepth[at]) continue;
                            glassDepth[at] = z;
                            glass[at] = {float(shade) * layer.colour[0], float(shade) * layer.colour[1],
                                         float(shade) * layer.colour[2], layer.opacity};
                            continue;
                        }
                        depth[at] = z;
                        img.set(x, y, std::uint8_t(255.0 * shade * layer.colour[0]),
                                std::uint8_t(255.0 * shade * layer.colour[1]),
                                std::uint8_t(255.0 * shade * layer.colour[2]));
                    }
            }
        }
    for (std::size_t at = 0; at < pixels; ++at) {
        const float a = glass[at][3];
        if (a <= 0.0f) continue;
        std::uint8_t* p = &img.rgb[at * 3];
        for (int k = 0; k < 3; ++k) p[k] = std::uint8_t(std::lround((1.0f - a) * p[k] + a * 255.0f * glass[at][std::size_t(k)]));
    }
    return img;
}

RenderParams viewFacing(const Mesh& mesh, int width, int height) {
    RenderParams params;
    params.width = width;
    params.height = height;
    Vec3d normalSum(0.0), centroid(0.0);
    double area = 0.0;
    for (const auto& t : mesh.triangles) {
        const Vec3d a(mesh.points[t[0]]), b(mesh.points[t[1]]), c(mesh.points[t[2]]);
        const Vec3d n = (b - a).cross(c - a) * 0.5;
        const double ta = n.length();
        normalSum += n;
        centroid += (a + b + c) * (ta / 3.0);
        area += ta;
    }
    if (area <= 0.0) return params;
    centroid /= area;
    const Vec3d superior(0.0, 0.0, 1.0), anterior(0.0, -1.0, 0.0);
    Vec3d eyeSide;  // unit direction from R's centroid towards the eye
    if (normalSum.length() >= 0.25 * area) {
        eyeSide = normalSum / normalSum.length();
    } else {
        // A tube: its principal axis (area-weighted covariance of the triangle centres), and the
        // anterior side of it (or the left, for a tube along A–P).
        openvdb::math::Mat3d cov = openvdb::math::Mat3d::zero();
        for (const auto& t : mesh.triangles) {
            const Vec3d a(mesh.points[t[0]]), b(mesh.points[t[1]]), c(mesh.points[t[2]]);
            const double ta = 0.5 * (b - a).cross(c - a).length();
            const Vec3d d = (a + b + c) / 3.0 - centroid;
            for (int i = 0; i < 3; ++i)
                for (int j = 0; j < 3; ++j) cov(i, j) += ta * d[i] * d[j];
        }
        openvdb::math::Mat3d vectors;
        Vec3d values;
        openvdb::math::diagonalizeSymmetricMatrix(cov, vectors, values);
        int major = 0;
        for (int i = 1; i < 3; ++i)
            if (values[i] > values[major]) major = i;
        const Vec3d axis = vectors.col(major).unit();
        eyeSide = anterior - axis * anterior.dot(axis);
        if (eyeSide.length() < 0.3) eyeSide = Vec3d(1.0, 0.0, 0.0) - axis * axis[0];
        eyeSide.normalize();
    }
    params.viewDirection = -eyeSide;
    params.up = std::abs(eyeSide.dot(superior)) > 0.95 ? anterior : superior;
    return params;
}

Image renderSlice(const CtGrid& ct, int axis, int index, float low, float high,
                  const std::vector<MaskOverlay>& overlays, int zoom, const std::vector<MeshSliceOverlay>& meshes,
                  const std::optional<CoordBBox>& window, SliceContents* drawn) {
    if (drawn) {
        drawn->overlays.assign(overlays.size(), false);
        drawn->meshes.assign(meshes.size(), false);
    }
    CoordBBox box = volumeIndexBox(ct);
    if (window) box.intersect(*window);
    if (box.empty()) throw InvalidInput("preview: the slice window lies outside the volume");
    const int ua = axis == 0 ? 1 : 0, va = axis == 2 ? 1 : 2;  // image x and y axes
    const int nu = box.dim()[ua], nv = box.dim()[va];
    Image img(nu * zoom, nv * zoom, 0);
    auto acc = ct.getConstAccessor();
    std::vector<MaskGrid::ConstAccessor> masks;
    for (const auto& o : overlays) masks.push_back(o.mask->getConstAccessor());
    const auto voxel = [&](int u, int v) {
        Coord c;
        c[axis] = index;
        c[ua] = box.min()[ua] + u;
        c[va] = box.max()[va] - v;  // superior/posterior up
        return c;
    };
    for (int v = 0; v < nv; ++v)
        for (int u = 0; u < nu; ++u) {
            const Coord c = voxel(u, v);
            const float g = std::clamp((acc.getValue(c) - low) / (high - low), 0.0f, 1.0f);
            float rgb[3] = {g, g, g};
            for (std::size_t o = 0; o < overlays.size(); ++o) {
                if (!masks[o].isValueOn(c)) continue;
                if (overlays[o].outlineOnly) {
                    bool edge = false;
                    for (const Coord d : {Coord(1, 0, 0), Coord(-1, 0, 0), Coord(0, 1, 0), Coord(0, -1, 0),
                                          Coord(0, 0, 1), Coord(0, 0, -1)}) {
                        if (d[axis] != 0) continue;
                        edge |= !masks[o].isValueOn(c + d);
                    }
                    if (!edge) continue;
                }
                const float a = overlays[o].outlineOnly ? 1.0f : overlays[o].opacity;
                for (int k = 0; k < 3; ++k) rgb[k] = (1 - a) * rgb[k] + a * overlays[o].colour[k];
                if (drawn) drawn->overlays[o] = true;
            }
            for (int dy = 0; dy < zoom; ++dy)
                for (int dx = 0; dx < zoom; ++dx)
                    img.set(u * zoom + dx, v * zoom + dy, std::uint8_t(255 * rgb[0]),
                            std::uint8_t(255 * rgb[1]), std::uint8_t(255 * rgb[2]));
        }
    // Mesh curves: each triangle that straddles the plane gives one segment, in index space;
    // pixel (u, v) covers voxel centre (min[ua] + u, max[va] - v).
    const auto toPixel = [&](const Vec3d& idx) {
        return Vec3d((idx[ua] - box.min()[ua] + 0.5) * zoom, (box.max()[va] - idx[va] + 0.5) * zoom, 0.0);
    };
    const auto& xf = ct.transform();
    const int pen = std::max(1, zoom / 3);
    for (std::size_t l = 0; l < meshes.size(); ++l) {
        const auto& layer = meshes[l];
        const Mesh& m = *layer.mesh;
        std::vector<Vec3d> idx(m.points.size());
        for (std::size_t i = 0; i < m.points.size(); ++i) idx[i] = xf.worldToIndex(Vec3d(m.points[i]));
        for (const auto& t : m.triangles) {
            Vec3d ends[2];
            int n = 0;
            for (int e = 0; e < 3 && n < 2; ++e) {
                const Vec3d& a = idx[t[e]];
                const Vec3d& b = idx[t[(e + 1) % 3]];
                const double da = a[axis] - index, db = b[axis] - index;
                if ((da < 0) == (db < 0)) continue;  // both on one side (a vertex on the plane counts as above)
                const double f = da / (da - db);
                ends[n++] = a + (b - a) * f;
            }
            if (n < 2) continue;
            const Vec3d p0 = toPixel(ends[0]), p1 = toPixel(ends[1]);
            if (drawn && std::max(p0[0], p1[0]) >= 0 && std::min(p0[0], p1[0]) < img.width &&
                std::max(p0[1], p1[1]) >= 0 && std::min(p0[1], p1[1]) < img.height)
                drawn->meshes[l] = true;
            const int steps = std::max(1, int(std::ceil((p1 - p0).length() * 2.0)));
            for (int s = 0; s <= steps; ++s) {
                const Vec3d q = p0 + (p1 - p0) * (double(s) / steps);
                // A line about a third of a voxel wide, at least a pixel.
                for (int dy = -pen / 2; dy <= (pen - 1) / 2; ++dy)
                    for (int dx = -pen / 2; dx <= (pen - 1) / 2; ++dx)
                        img.set(int(std::floor(q[0])) + dx, int(std::floor(q[1])) + dy,
                                std::uint8_t(255 * layer.colour[0]), std::uint8_t(255 * layer.colour[1]),
                                std::uint8_t(255 * layer.colour[2]));
            }
        }
    }
    return img;
}

namespace {

constexpr int kMargin = 26;      // beside the picture: room for the orientation letters
constexpr int kTitleBand = 50;   // title and subtitle above
constexpr int kRowHeight = 26;   // one row of the legend below
constexpr double kTitleSize = 17.0, kTextSize = 13.0, kLetterSize = 16.0;

void useFont(cairo_t* cr, double size, bool bold) {
    cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL,
                           bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
    cairo_set_font_size(cr, size);
}

double textWidth(cairo_t* cr, const std::string& text) {
    cairo_text_extents_t e;
    cairo_text_extents(cr, text.c_str(), &e);
    return e.x_advance;
}

/// Text centred on (x, y) (its ink box's centre).
void centredText(cairo_t* cr, const std::string& text, double x, double y) {
    cairo_text_extents_t e;
    cairo_text_extents(cr, text.c_str(), &e);
    cairo_move_to(cr, x - e.x_bearing - 0.5 * e.width, y - e.y_bearing - 0.5 * e.height);
    cairo_show_text(cr, text.c_str());
}

/// A legend item's width: swatch, gap, words, spacing.
double legendItemWidth(cairo_t* cr, const LegendEntry& e) { return 18 + 6 + textWidth(cr, e.label) + 20; }

}  // namespace

std::string directionLetter(const Vec3d& lps) {
    int a = 0;
    for (int k = 1; k < 3; ++k)
        if (std::abs(lps[k]) > std::abs(lps[a])) a = k;
    static const char* positive[3] = {"L", "P", "S"};
    static const char* negative[3] = {"R", "A", "I"};
    return lps[a] >= 0 ? positive[a] : negative[a];
}

FramedPicture framePicture(const Image& picture, const PictureFrame& frame) {
    FramedPicture out;
    const int shortSide = std::max(1, std::min(picture.width, picture.height));
    out.scale = frame.minShortSide > shortSide ? (frame.minShortSide + shortSide - 1) / shortSide : 1;
    const int cw = picture.width * out.scale, ch = picture.height * out.scale;
    // Layout first (text widths from a scratch surface), then draw.
    cairo_surface_t* scratch = cairo_image_surface_create(CAIRO_FORMAT_RGB24, 1, 1);
    cairo_t* measure = cairo_create(scratch);
    useFont(measure, kTextSize, false);
    const int width = std::max(cw + 2 * kMargin, 360);
    const double barPx = frame.pixelsPerMm > 0.0 ? 10.0 * frame.pixelsPerMm * out.scale : 0.0;
    double x = kMargin + (barPx > 0.0 ? barPx + 16 + textWidth(measure, "10 mm") + 24 : 0.0);
    int rows = (barPx > 0.0 || !frame.legend.empty()) ? 1 : 0;
    std::vector<std::pair<double, int>> itemAt;  // (x, row)
    for (const auto& e : frame.legend) {
        const double w = legendItemWidth(measure, e);
        if (x + w > width - kMargin && x > kMargin) {
            x = kMargin;
            ++rows;
        }
        itemAt.emplace_back(x, rows - 1);
        x += w;
    }
    cairo_destroy(measure);
    cairo_surface_destroy(scratch);
    const int contentY = kTitleBand + kMargin;
    const int legendY = contentY + ch + kMargin;
    const int height = legendY + rows * kRowHeight + 8;
    out.content = {(width - cw) / 2, contentY, cw, ch};

    cairo_surface_t* surface = cairo_image_surface_create(CAIRO_FORMAT_RGB24, width, height);
    if (cairo_surface_status(surface) != CAIRO_STATUS_SUCCESS) {
        cairo_surface_destroy(surface);
        throw InvalidInput("preview: a picture of " + std::to_string(width) + " x " + std::to_string(height) +
                           " pixels is too large to frame");
    }
    cairo_t* cr = cairo_create(surface);
    cairo_set_source_rgb(cr, 1, 1, 1);
    cairo_paint(cr);
    cairo_surface_flush(surface);
    // The picture, enlarged by whole pixels (nearest neighbour: masks stay crisp).
    unsigned char* data = cairo_image_surface_get_data(surface);
    const int stride = cairo_image_surface_get_stride(surface);
    for (int y = 0; y < ch; ++y) {
        auto* row = reinterpret_cast<std::uint32_t*>(data + std::size_t(out.content.y + y) * std::size_t(stride));
        const std::uint8_t* src = &picture.rgb[std::size_t(y / out.scale) * std::size_t(picture.width) * 3];
        for (int xx = 0; xx < cw; ++xx) {
            const std::uint8_t* p = src + std::size_t(xx / out.scale) * 3;
            row[out.content.x + xx] = (std::uint32_t(p[0]) << 16) | (std::uint32_t(p[1]) << 8) | std::uint32_t(p[2]);
        }
    }
    cairo_surface_mark_dirty(surface);
    cairo_set_source_rgb(cr, 0.55, 0.55, 0.55);
    cairo_set_line_width(cr, 1.0);
    cairo_rectangle(cr, out.content.x - 0.5, out.content.y - 0.5, cw + 1, ch + 1);
    cairo_stroke(cr);
    // Title and subtitle.
    cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
    useFont(cr, kTitleSize, true);
    cairo_move_to(cr, kMargin, 24);
    cairo_show_text(cr, frame.title.c_str());
    useFont(cr, kTextSize, false);
    cairo_move_to(cr, kMargin, 43);
    cairo_show_text(cr, frame.subtitle.c_str());
    // Orientation letters, centred beside each edge.
    useFont(cr, kLetterSize, true);
    cairo_set_source_rgb(cr, 0.75, 0.1, 0.1);
    const double mx = out.content.x + 0.5 * cw, my = out.content.y + 0.5 * ch;
    if (!frame.left.empty()) centredText(cr, frame.left, out.content.x - 0.5 * kMargin, my);
    if (!frame.right.empty()) centredText(cr, frame.right, out.content.x + cw + 0.5 * kMargin, my);
    if (!frame.top.empty()) centredText(cr, frame.top, mx, out.content.y - 0.5 * kMargin);
    if (!frame.bottom.empty()) centredText(cr, frame.bottom, mx, out.content.y + ch + 0.5 * kMargin);
    // The 10 mm bar and the legend.
    const double rowMid = legendY + 0.5 * kRowHeight;
    useFont(cr, kTextSize, false);
    if (barPx > 0.0) {
        const int bx = kMargin, by = int(rowMid) - 3;
        out.scaleBar = {bx, by, int(std::lround(barPx)), 6};
        cairo_set_source_rgb(cr, 0, 0, 0);
        cairo_rectangle(cr, bx, by, barPx, 6);
        cairo_fill(cr);
        cairo_move_to(cr, bx + barPx + 8, rowMid + 4.5);
        cairo_show_text(cr, "10 mm");
    }
    for (std::size_t i = 0; i < frame.legend.size(); ++i) {
        const auto& e = frame.legend[i];
        const double ix = itemAt[i].first, iy = legendY + itemAt[i].second * kRowHeight + 0.5 * kRowHeight;
        const PixelBox sw{int(ix), int(iy) - 9, 18, 18};
        out.swatches.push_back(sw);
        cairo_set_source_rgb(cr, 0.3, 0.3, 0.3);
        cairo_rectangle(cr, sw.x, sw.y, sw.width, sw.height);
        cairo_fill(cr);
        cairo_set_source_rgb(cr, e.colour[0], e.colour[1], e.colour[2]);
        cairo_rectangle(cr, sw.x + 1, sw.y + 1, sw.width - 2, sw.height - 2);
        cairo_fill(cr);
        cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
        cairo_move_to(cr, ix + 24, iy + 4.5);
        cairo_show_text(cr, e.label.c_str());
    }
    cairo_destroy(cr);
    cairo_surface_flush(surface);
    out.image = Image(width, height, 255);
    data = cairo_image_surface_get_data(surface);
    for (int y = 0; y < height; ++y) {
        const auto* row = reinterpret_cast<const std::uint32_t*>(data + std::size_t(y) * std::size_t(stride));
        for (int xx = 0; xx < width; ++xx)
            out.image.set(xx, y, std::uint8_t(row[xx] >> 16), std::uint8_t(row[xx] >> 8), std::uint8_t(row[xx]));
    }
    cairo_surface_destroy(surface);
    return out;
}

std::vector<LegendEntry> sliceLegend(const std::vector<MaskOverlay>& overlays,
                                     const std::vector<MeshSliceOverlay>& meshes) {
    std::vector<LegendEntry> legend;
    const auto add = [&](const Vec3f& colour, const std::string& label, bool outline) {
        if (label.empty()) return;
        for (const auto& e : legend)
            if (e.label == label) return;
        legend.push_back({colour, label, outline});
    };
    for (const auto& o : overlays) add(o.colour, o.label, o.outlineOnly);
    for (const auto& m : meshes) add(m.colour, m.label, true);
    return legend;
}

FramedPicture renderFramedSlice(const CtGrid& ct, int axis, int index, float low, float high,
                                const std::vector<MaskOverlay>& overlays,
                                const std::vector<MeshSliceOverlay>& meshes,
                                const std::optional<CoordBBox>& window, int minShortSide) {
    CoordBBox box = volumeIndexBox(ct);
    if (window) box.intersect(*window);
    if (box.empty()) throw InvalidInput("preview: the slice window lies outside the volume");
    const int ua = axis == 0 ? 1 : 0, va = axis == 2 ? 1 : 2;
    const int shortSide = std::max(1, std::min(box.dim()[ua], box.dim()[va]));
    // Drawn at the final size (thin mesh curves); enlarged afterwards only past a zoom of 16.
    const int zoom = std::clamp((minShortSide + shortSide - 1) / shortSide, 1, 16);
    SliceContents drawn;
    const Image slice = renderSlice(ct, axis, index, low, high, overlays, zoom, meshes, window, &drawn);
    const auto& xf = ct.transform();
    const Coord c(box.min().x(), box.min().y(), box.min().z());
    const auto direction = [&](int a) {
        Coord d = c;
        d[a] += 1;
        return xf.indexToWorld(d) - xf.indexToWorld(c);
    };
    const Vec3d u = direction(ua), v = direction(va), n = direction(axis);
    PictureFrame frame;
    static const char* names[3] = {"Sagittal", "Coronal", "Axial"};
    static const char* letters[3] = {"i", "j", "k"};
    frame.title = std::string(names[axis]) + " slice";
    // The slice's position: the patient coordinate along the LPS axis nearest its normal.
    Coord onSlice = box.min();
    onSlice[axis] = index;
    const Vec3d p = xf.indexToWorld(onSlice);
    int a = 0;
    for (int k = 1; k < 3; ++k)
        if (std::abs(n[k]) > std::abs(n[a])) a = k;
    static const char* lpsAxis[3] = {"x", "y", "z"};
    char position[160];
    std::snprintf(position, sizeof position, "%s = %d, %s = %.1f mm (LPS); %.2f mm voxels; window %.0f to %.0f HU",
                  letters[axis], index, lpsAxis[a], p[a], n.length(), double(low), double(high));
    frame.subtitle = position;
    frame.pixelsPerMm = zoom / u.length();
    frame.right = directionLetter(u);
    frame.left = directionLetter(-u);
    frame.top = directionLetter(v);  // the top row is the box's largest index along va
    frame.bottom = directionLetter(-v);
    // The legend: what this slice shows (a stage the slice does not cross is left out).
    std::vector<MaskOverlay> shownOverlays;
    std::vector<MeshSliceOverlay> shownMeshes;
    for (std::size_t o = 0; o < overlays.size(); ++o)
        if (drawn.overlays[o]) shownOverlays.push_back(overlays[o]);
    for (std::size_t l = 0; l < meshes.size(); ++l)
        if (drawn.meshes[l]) shownMeshes.push_back(meshes[l]);
    frame.legend = sliceLegend(shownOverlays, shownMeshes);
    frame.minShortSide = minShortSide;
    FramedPicture framed = framePicture(slice, frame);
    framed.scale *= zoom;  // drawn at `zoom`, enlarged further only when the zoom hit its cap
    return framed;
}

namespace {
void appendPngBytes(png_structp png, png_bytep data, png_size_t length) {
    auto* out = static_cast<std::vector<std::uint8_t>*>(png_get_io_ptr(png));
    out->insert(out->end(), data, data + length);
}
}  // namespace

std::vector<std::uint8_t> encodePng(const Image& image, const std::string& name) {
    std::vector<std::uint8_t> bytes;
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
    png_infop info = png ? png_create_info_struct(png) : nullptr;
    if (!png || !info || setjmp(png_jmpbuf(png))) {
        png_destroy_write_struct(&png, &info);
        throw IoError(name, "PNG encoding failed");
    }
    png_set_write_fn(png, &bytes, appendPngBytes, nullptr);
    png_set_IHDR(png, info, png_uint_32(image.width), png_uint_32(image.height), 8, PNG_COLOR_TYPE_RGB,
                 PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    // Fast zlib and one filter (Sub) for every row, not libpng's per-row trial of all five
    // (which took most of the encoding time); the files stay small.
    png_set_compression_level(png, 1);
    png_set_filter(png, PNG_FILTER_TYPE_BASE, PNG_FILTER_SUB);
    png_write_info(png, info);
    for (int y = 0; y < image.height; ++y)
        png_write_row(png, &image.rgb[std::size_t(y) * std::size_t(image.width) * 3]);
    png_write_end(png, nullptr);
    png_destroy_write_struct(&png, &info);
    return bytes;
}

void writeFile(const std::string& path, const std::vector<std::uint8_t>& bytes) {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) throw IoError(path, "cannot open for writing");
    const bool ok = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
    if (std::fclose(f) != 0 || !ok) throw IoError(path, "write failed");
}

void writePng(const std::string& path, const Image& image) { writeFile(path, encodePng(image, path)); }

}  // namespace engine
