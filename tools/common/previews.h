// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/core/grid_types.h"
#include "engine/preview/render.h"

#include <string>
#include <vector>

namespace tools {

/// Axial, coronal and sagittal slices through `centre` (index space) of the CT with overlays,
/// written as `<dir>/<prefix>-axial.png` etc. Returns the file names written.
std::vector<std::string> writeSlicePreviews(const std::string& dir, const std::string& prefix,
                                            const engine::CtGrid& ct, const engine::Coord& centre,
                                            const std::vector<engine::MaskOverlay>& overlays,
                                            const std::vector<engine::MeshSliceOverlay>& meshes = {});

}  // namespace tools
