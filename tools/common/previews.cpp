// SPDX-License-Identifier: Apache-2.0
#include "tools/common/previews.h"

#include "engine/core/volume_info.h"

#include <tbb/parallel_for.h>

#include <map>

namespace tools {

std::vector<PagePicture> writeSlicePreviews(const std::string& dir, const std::string& prefix,
                                            const engine::CtGrid& ct, const engine::Coord& centre,
                                            const std::vector<engine::MaskOverlay>& overlays,
                                            const std::vector<engine::MeshSliceOverlay>& meshes,
                                            const std::optional<engine::CoordBBox>& window, const std::string& caption) {
    const char* names[3] = {"sagittal", "coronal", "axial"};
    std::vector<PagePicture> written(3);
    const engine::CoordBBox box = engine::volumeIndexBox(ct);
    // The three planes at once: each reads the grids and meshes only, and writes its own file.
    tbb::parallel_for(0, 3, [&](int axis) {
        const int index = std::min(std::max(centre[axis], box.min()[axis]), box.max()[axis]);
        const std::string name = prefix + "-" + names[axis] + ".png";
        PagePicture& p = written[std::size_t(axis)];
        p.png = engine::encodePng(
            engine::renderFramedSlice(ct, axis, index, -200.0f, 1800.0f, overlays, meshes, window, kPreviewShortSide).image,
            dir + "/" + name);
        engine::writeFile(dir + "/" + name, p.png);
        p.file = "preview/" + name;
        p.caption = caption;
    });
    return written;
}

PagePicture writeMeshPreview(const std::string& dir, const std::string& name, const std::string& title,
                             const std::vector<engine::MeshLayer>& layers, const engine::RenderParams& view,
                             const std::string& caption) {
    double pixelsPerMm = 0.0;
    const engine::Image image = engine::renderMeshes(layers, view, &pixelsPerMm);
    const engine::ViewAxes axes = engine::viewAxes(view);
    engine::PictureFrame frame;
    frame.title = title;
    const std::string from = engine::directionLetter(-axes.forward);
    const std::map<std::string, std::string> side{{"L", "left"},      {"R", "right"},    {"A", "anterior"},
                                                  {"P", "posterior"}, {"S", "superior"}, {"I", "inferior"}};
    frame.subtitle = "seen from the patient's " + side.at(from) + " side (" + from + "); orthographic, LPS mm";
    frame.pixelsPerMm = pixelsPerMm;
    frame.right = engine::directionLetter(axes.right);
    frame.left = engine::directionLetter(-axes.right);
    frame.top = engine::directionLetter(axes.up);
    frame.bottom = engine::directionLetter(-axes.up);
    for (const auto& l : layers)
        if (!l.label.empty()) frame.legend.push_back({l.colour, l.label, false});
    PagePicture p;
    p.png = engine::encodePng(engine::framePicture(image, frame).image, dir + "/" + name);
    engine::writeFile(dir + "/" + name, p.png);
    p.file = "preview/" + name;
    p.caption = caption;
    return p;
}

}  // namespace tools
