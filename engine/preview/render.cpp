// SPDX-License-Identifier: Apache-2.0
#include "engine/preview/render.h"

#include "engine/core/errors.h"
#include "engine/core/volume_info.h"

#include <png.h>

#include <algorithm>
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

Image renderMeshes(const std::vector<MeshLayer>& layers, const RenderParams& params) {
    Vec3d forward = params.viewDirection;
    forward.normalize();
    Vec3d right = forward.cross(params.up);
    if (right.length() < 1e-9) right = forward.cross(Vec3d(1, 0, 0));
    right.normalize();
    const Vec3d upv = right.cross(forward);
    // Frame: the projected bounding box of all points.
    double lo[2] = {std::numeric_limits<double>::max(), std::numeric_limits<double>::max()};
    double hi[2] = {-lo[0], -lo[1]};
    for (const auto& layer : layers)
        for (const auto& p : layer.mesh->points) {
            const Vec3d q(p);
            const double u = q.dot(right), v = q.dot(upv);
            lo[0] = std::min(lo[0], u);
            hi[0] = std::max(hi[0], u);
            lo[1] = std::min(lo[1], v);
            hi[1] = std::max(hi[1], v);
        }
    Image img(params.width, params.height, 255);
    if (lo[0] > hi[0]) return img;
    const double spanU = hi[0] - lo[0], spanV = hi[1] - lo[1];
    const double usable = 1.0 - 2.0 * params.marginFraction;
    const double scale = std::min(params.width * usable / std::max(spanU, 1e-9),
                                  params.height * usable / std::max(spanV, 1e-9));
    const double cu = 0.5 * (lo[0] + hi[0]), cv = 0.5 * (lo[1] + hi[1]);
    std::vector<double> depth(std::size_t(params.width) * std::size_t(params.height),
                              std::numeric_limits<double>::max());
    for (const auto& layer : layers) {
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
                    double& d = depth[std::size_t(y) * std::size_t(params.width) + std::size_t(x)];
                    if (z >= d) continue;
                    d = z;
                    img.set(x, y, std::uint8_t(255.0 * shade * layer.colour[0]),
                            std::uint8_t(255.0 * shade * layer.colour[1]),
                            std::uint8_t(255.0 * shade * layer.colour[2]));
                }
        }
    }
    return img;
}

Image renderSlice(const CtGrid& ct, int axis, int index, float low, float high,
                  const std::vector<MaskOverlay>& overlays, int zoom, const std::vector<MeshSliceOverlay>& meshes,
                  const std::optional<CoordBBox>& window) {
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
    for (const auto& layer : meshes) {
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
            const int steps = std::max(1, int(std::ceil((p1 - p0).length() * 2.0)));
            for (int s = 0; s <= steps; ++s) {
                const Vec3d q = p0 + (p1 - p0) * (double(s) / steps);
                img.set(int(std::floor(q[0])), int(std::floor(q[1])), std::uint8_t(255 * layer.colour[0]),
                        std::uint8_t(255 * layer.colour[1]), std::uint8_t(255 * layer.colour[2]));
            }
        }
    }
    return img;
}

void writePng(const std::string& path, const Image& image) {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) throw IoError(path, "cannot open for writing");
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
    png_infop info = png ? png_create_info_struct(png) : nullptr;
    if (!png || !info || setjmp(png_jmpbuf(png))) {
        png_destroy_write_struct(&png, &info);
        std::fclose(f);
        throw IoError(path, "PNG encoding failed");
    }
    png_init_io(png, f);
    png_set_IHDR(png, info, png_uint_32(image.width), png_uint_32(image.height), 8, PNG_COLOR_TYPE_RGB,
                 PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    // Previews: fast zlib and one filter (Sub) for every row, not libpng's per-row trial of all five
    // (which took most of the encoding time); the files stay small, the write stage is on the
    // critical path.
    png_set_compression_level(png, 1);
    png_set_filter(png, PNG_FILTER_TYPE_BASE, PNG_FILTER_SUB);
    png_write_info(png, info);
    for (int y = 0; y < image.height; ++y)
        png_write_row(png, &image.rgb[std::size_t(y) * std::size_t(image.width) * 3]);
    png_write_end(png, nullptr);
    png_destroy_write_struct(&png, &info);
    if (std::fclose(f) != 0) throw IoError(path, "write failed");
}

}  // namespace engine
