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
    /// Below 1: drawn translucent over the opaque layers (its nearest surface only), so what
    /// it hides stays visible.
    float opacity = 1.0f;
    std::string label;  ///< for a picture's legend
};

struct RenderParams {
    int width = 800, height = 600;
    /// Viewing direction (from the eye into the scene) and up vector, LPS.
    Vec3d viewDirection{0.0, 1.0, 0.0};  ///< looking posterior: the patient's front (anterior view)
    Vec3d up{0.0, 0.0, 1.0};             ///< superior up
    double marginFraction = 0.06;
    /// Layers framed: all when empty, else these (by index), so that the picture centres on them.
    std::vector<std::size_t> frameLayers;
};

/// A view's picture axes in LPS (unit): right and up on the screen, forward into the scene.
struct ViewAxes {
    Vec3d right, up, forward;
};
ViewAxes viewAxes(const RenderParams& params);

/// @brief Orthographic, flat-shaded (two-sided, headlight) render of the layers, framed to the
/// joint bounding box of the framed layers. `pixelsPerMm` receives the picture's scale.
Image renderMeshes(const std::vector<MeshLayer>& layers, const RenderParams& params = {},
                   double* pixelsPerMm = nullptr);

/// @brief A view that shows `mesh` (R) facing the viewer: looking against its area-weighted
/// mean normal when that is at least a quarter of its area (a patch), else across its principal
/// axis from the anterior side (a tube); superior up unless the view is along it.
RenderParams viewFacing(const Mesh& mesh, int width = 800, int height = 600);

/// An overlay for a slice picture: voxels of `mask` on the slice are tinted with `colour`.
struct MaskOverlay {
    const MaskGrid* mask = nullptr;
    Vec3f colour{1.0f, 0.0f, 0.0f};
    float opacity = 0.5f;
    bool outlineOnly = false;  ///< draw only the mask's boundary pixels
    std::string label;         ///< for the legend; overlays with the same label share one entry
};

/// A mesh drawn on a slice picture as its intersection with the slice plane (LPS mm points).
struct MeshSliceOverlay {
    const Mesh* mesh = nullptr;
    Vec3f colour{1.0f, 0.8f, 0.2f};
    std::string label;
};

/// @brief A slice of `ct` through index plane `index` of `axis` (0: sagittal i, 1: coronal j,
/// 2: axial k), windowed to [low, high] HU, with overlays; one pixel per voxel, scaled ×`zoom`.
/// Meshes are drawn last, as the curves where they cut the slice plane. With `window`, only
/// the part of the slice inside that index box (clipped to the volume) is drawn.
/// Which overlays and meshes a slice picture shows (drew at least one pixel of).
struct SliceContents {
    std::vector<bool> overlays, meshes;
};
Image renderSlice(const CtGrid& ct, int axis, int index, float low, float high,
                  const std::vector<MaskOverlay>& overlays = {}, int zoom = 2,
                  const std::vector<MeshSliceOverlay>& meshes = {}, const std::optional<CoordBBox>& window = {},
                  SliceContents* drawn = nullptr);

/// A pixel rectangle of a picture.
struct PixelBox {
    int x = 0, y = 0, width = 0, height = 0;
};

/// One legend entry: a swatch of `colour` (RGB 0–1) as drawn, and its words.
struct LegendEntry {
    Vec3f colour{0.0f, 0.0f, 0.0f};
    std::string label;
    bool outline = false;  ///< drawn as a line (an outline or a curve), not a filled swatch
};

/// What frames a picture: a title, the scale, the patient directions at its four edges.
struct PictureFrame {
    std::string title;
    std::string subtitle;              ///< e.g. the slice position
    double pixelsPerMm = 0.0;          ///< of the picture as given; 0: no scale bar
    std::string left, right, top, bottom;  ///< orientation letters (L/R, A/P, S/I), empty: none
    std::vector<LegendEntry> legend;
    int minShortSide = 0;  ///< the picture is enlarged (nearest neighbour, integer factor) to at least this
};

/// A framed picture and where its parts are (for tests and layout).
struct FramedPicture {
    Image image;
    PixelBox content;               ///< the (enlarged) picture inside the frame
    int scale = 1;                  ///< the enlargement factor
    std::vector<PixelBox> swatches; ///< one per legend entry, in order
    PixelBox scaleBar;              ///< the 10 mm bar (empty when there is no scale)
};

/// @brief `picture` enlarged to `frame.minShortSide`, with a title band above and, below, a
/// 10 mm scale bar and the legend; the orientation letters in the margins beside each edge.
/// Text is set with cairo in the system's sans-serif font (DejaVu Sans on Debian).
FramedPicture framePicture(const Image& picture, const PictureFrame& frame);

/// The letter of the patient direction nearest to `lps` (L, R, P, A, S, I): the largest component.
std::string directionLetter(const Vec3d& lps);

/// The legend entries of a slice's overlays and meshes, one per distinct label, in order.
std::vector<LegendEntry> sliceLegend(const std::vector<MaskOverlay>& overlays,
                                     const std::vector<MeshSliceOverlay>& meshes);

/// @brief The picture `renderSlice` draws, framed: the slice's name and position in mm (LPS),
/// orientation letters from the grid's axes, a 10 mm bar, the legend of what the slice shows;
/// enlarged so its short side has at least `minShortSide` pixels.
FramedPicture renderFramedSlice(const CtGrid& ct, int axis, int index, float low, float high,
                                const std::vector<MaskOverlay>& overlays,
                                const std::vector<MeshSliceOverlay>& meshes,
                                const std::optional<CoordBBox>& window, int minShortSide = 512);

/// The PNG encoding of `image` (fast settings: previews are on the write stage's critical path).
/// @throw IoError naming `name` (the file it is for) if libpng fails.
std::vector<std::uint8_t> encodePng(const Image& image, const std::string& name = "picture");

/// @throw IoError if the file cannot be written.
void writePng(const std::string& path, const Image& image);
/// Writes bytes `encodePng` made. @throw IoError if the file cannot be written.
void writeFile(const std::string& path, const std::vector<std::uint8_t>& bytes);

}  // namespace engine
