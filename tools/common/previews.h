// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/core/grid_types.h"
#include "engine/preview/render.h"
#include "tools/common/report_page.h"

#include <optional>
#include <string>
#include <vector>

namespace tools {

/// Short side of every preview picture, in pixels (slices are enlarged to it, whole pixels).
inline constexpr int kPreviewShortSide = 512;

/// @brief Axial, coronal and sagittal slices through `centre` (index space) of the CT with
/// overlays, framed (title and position, orientation letters, 10 mm bar, legend) and written as
/// `<dir>/<prefix>-axial.png` etc. Returns them (for report.html; `file` relative to `dir`'s
/// parent, "preview/<prefix>-axial.png"). With `window`, each slice shows only that index box
/// (the region worked on, not a whole-body scan).
std::vector<PagePicture> writeSlicePreviews(const std::string& dir, const std::string& prefix,
                                            const engine::CtGrid& ct, const engine::Coord& centre,
                                            const std::vector<engine::MaskOverlay>& overlays,
                                            const std::vector<engine::MeshSliceOverlay>& meshes = {},
                                            const std::optional<engine::CoordBBox>& window = {},
                                            const std::string& caption = {});

/// @brief A framed render of `layers` from `view` (title, orientation letters from the view's
/// axes, 10 mm bar, a legend of the labelled layers), written to `<dir>/<name>` and returned.
PagePicture writeMeshPreview(const std::string& dir, const std::string& name, const std::string& title,
                             const std::vector<engine::MeshLayer>& layers, const engine::RenderParams& view,
                             const std::string& caption);

}  // namespace tools
