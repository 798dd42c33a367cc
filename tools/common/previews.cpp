// SPDX-License-Identifier: Apache-2.0
#include "tools/common/previews.h"

#include "engine/core/volume_info.h"

#include <tbb/parallel_for.h>

namespace tools {

std::vector<std::string> writeSlicePreviews(const std::string& dir, const std::string& prefix,
                                            const engine::CtGrid& ct, const engine::Coord& centre,
                                            const std::vector<engine::MaskOverlay>& overlays,
                                            const std::vector<engine::MeshSliceOverlay>& meshes,
                                            const std::optional<engine::CoordBBox>& window) {
    const char* names[3] = {"sagittal", "coronal", "axial"};
    std::vector<std::string> written(3);
    const engine::CoordBBox box = engine::volumeIndexBox(ct);
    // The three planes at once: each reads the grids and meshes only, and writes its own file.
    tbb::parallel_for(0, 3, [&](int axis) {
        const int index = std::min(std::max(centre[axis], box.min()[axis]), box.max()[axis]);
        const std::string name = prefix + "-" + names[axis] + ".png";
        engine::writePng(dir + "/" + name, engine::renderSlice(ct, axis, index, -200.0f, 1800.0f, overlays, 3, meshes, window));
        written[std::size_t(axis)] = name;
    });
    return written;
}

}  // namespace tools
