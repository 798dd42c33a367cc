// SPDX-License-Identifier: Apache-2.0
// report.html: the report of an extract, fixture or run as one self-contained page (no network):
// the inputs and parameters, timings and memory, every warning with what to do, the quality
// numbers, the preview pictures, and an interactive 3D view (three.js, embedded).
#pragma once

#include "engine/core/grid_types.h"
#include "engine/meshing/display_mesh.h"
#include "engine/preview/render.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace tools {

/// A mesh of the 3D view, toggled by its `name` (several meshes may share one).
struct PageMesh {
    std::string name;   ///< the toggle: "R", "bone", "plate", "fixture"
    std::string label;  ///< the toggle's words
    engine::DisplayMesh display;
    engine::Vec3f colour{0.8f, 0.8f, 0.8f};
    float opacity = 1.0f;
    bool onTop = false;   ///< wins over a coincident surface (R on the bone's surface)
    bool shown = true;    ///< visible when the page opens
    bool framed = false;  ///< the view opens centred on the framed meshes
};

/// A cutting plane, drawn as a translucent square of side `size` mm centred on `point`.
struct PagePlane {
    std::string label;
    engine::Vec3d point, normal;
    double size = 40.0;
    engine::Vec3f colour{0.2f, 0.75f, 0.3f};
};

/// A pick, drawn as a ball.
struct PageMarker {
    std::string label;
    engine::Vec3d point;
    engine::Vec3f colour{0.85f, 0.1f, 0.1f};
    double radius = 1.0;
};

/// A picture shown on the page (a PNG, embedded), also written as `file` beside it.
struct PagePicture {
    std::string file;  ///< e.g. "preview/stages-axial.png"
    std::string caption;
    std::vector<std::uint8_t> png;
};

/// What the page shows besides report.json.
struct PageContent {
    bool viewer = true;  ///< false: text only (no 3D view, no pictures: --no-preview)
    std::vector<PageMesh> meshes;
    std::vector<PagePlane> planes;
    std::vector<PageMarker> markers;
    std::vector<PagePicture> pictures;
    /// The direction the view opens with; none: facing R (engine::viewFacing of the framed meshes).
    std::optional<engine::RenderParams> view;
};

/// @brief The display copy of a mesh for the page: at most `maxTriangles` triangles (vertex
/// clustering from cells of `cellMm`, growing), with its colour and toggle.
PageMesh pageMesh(const std::string& name, const std::string& label, const engine::Mesh& mesh,
                  std::size_t maxTriangles, double cellMm, const engine::Vec3f& colour, float opacity = 1.0f);

/// The page's HTML for `report` (report.json's content) and `content`.
std::string reportPageHtml(const nlohmann::json& report, const PageContent& content);

/// Writes reportPageHtml to `path`. @throw engine::IoError if it cannot be written.
void writeReportPage(const std::string& path, const nlohmann::json& report, const PageContent& content);

/// The words docs/errors.md gives for a warning: what it means and what to do (the entry whose
/// quoted words best match `message`, for codes with several); empty strings when it has none.
std::pair<std::string, std::string> warningAdvice(const std::string& code, const std::string& message);

}  // namespace tools
