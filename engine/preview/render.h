// SPDX-License-Identifier: Apache-2.0
// Preview pictures: a software rasteriser for meshes and CT slices with overlays, written as PNG.
#pragma once

#include "engine/core/grid_types.h"
#include "engine/core/mesh.h"

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace engine {

/// An RGB image.
struct Image {
    int width = 0, height = 0;
    std::vector<std::uint8_t> rgb;  ///< row-major, 3 bytes per pixel
    Image() = default;
    Image(int w, int h, std::uint8_t grey = 255)
        : width(w), height(h), rgb(std::size_t(w) * std::size_t(h) * 3, grey) {}
    void set(int x, int y, std::uint8_t r, std::uint8_t g, std::uint8_t b);
};

/// A mesh to draw, with its colour (RGB 0–1).
struct MeshLayer {
    const Mesh* mesh = nullptr;
    Vec3f colour{0.9f, 0.85f, 0.75f};
    /// Drawn this many mm nearer the eye: wins over a coincident layer (R over the bone's T).
    double depthBiasMm = 0.0;
};

struct RenderParams {
    int width = 800, height = 600;
    /// Viewing direction (from the eye into the scene) and up vector, LPS.
    Vec3d viewDirection{0.0, 1.0, 0.0};  ///< looking posterior: the patient's front (anterior view)
    Vec3d up{0.0, 0.0, 1.0};             ///< superior up
    double marginFraction = 0.06;
};

/// @brief Orthographic, flat-shaded (two-sided, headlight) render of the layers, framed to their
/// joint bounding box.
Image renderMeshes(const std::vector<MeshLayer>& layers, const RenderParams& params = {});

/// An overlay for a slice picture: voxels of `mask` on the slice are tinted with `colour`.
struct MaskOverlay {
    const MaskGrid* mask = nullptr;
    Vec3f colour{1.0f, 0.0f, 0.0f};
    float opacity = 0.5f;
    bool outlineOnly = false;  ///< draw only the mask's boundary pixels
};

/// A mesh drawn on a slice picture as its intersection with the slice plane (LPS mm points).
struct MeshSliceOverlay {
    const Mesh* mesh = nullptr;
    Vec3f colour{1.0f, 0.8f, 0.2f};
};

/// @brief A slice of `ct` through index plane `index` of `axis` (0: sagittal i, 1: coronal j,
/// 2: axial k), windowed to [low, high] HU, with overlays; one pixel per voxel, scaled ×`zoom`.
/// Meshes are drawn last, as the curves where they cut the slice plane. With `window`, only
/// the part of the slice inside that index box (clipped to the volume) is drawn.
Image renderSlice(const CtGrid& ct, int axis, int index, float low, float high,
                  const std::vector<MaskOverlay>& overlays = {}, int zoom = 2,
                  const std::vector<MeshSliceOverlay>& meshes = {}, const std::optional<CoordBBox>& window = {});

/// @throw IoError if the file cannot be written.
void writePng(const std::string& path, const Image& image);

}  // namespace engine
