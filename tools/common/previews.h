// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/core/grid_types.h"
#include "engine/preview/render.h"

#include <optional>
#include <string>
#include <vector>

namespace tools {

/// Axial, coronal and sagittal slices through `centre` (index space) of the CT with overlays,
/// written as `<dir>/<prefix>-axial.png` etc. Returns the file names written. With `window`,
/// each slice shows only that index box (e.g. the region worked on, not a whole-body scan).
std::vector<std::string> writeSlicePreviews(const std::string& dir, const std::string& prefix,
                                            const engine::CtGrid& ct, const engine::Coord& centre,
                                            const std::vector<engine::MaskOverlay>& overlays,
                                            const std::vector<engine::MeshSliceOverlay>& meshes = {},
                                            const std::optional<engine::CoordBBox>& window = {});

}  // namespace tools
