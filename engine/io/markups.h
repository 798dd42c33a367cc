// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/core/grid_types.h"

#include <string>
#include <vector>

namespace engine {

/// A control point of a 3D Slicer markups file, in LPS mm.
struct MarkupPoint {
    std::string label;
    Vec3d lps{0.0};
};

/// @brief The control points of the first markup with at least `minPoints` of them in a 3D
/// Slicer `.mrk.json` file, converted to LPS according to its `coordinateSystem` ("LPS" or
/// "RAS"; older files without it are RAS, as Slicer wrote them).
/// @throw IoError if unreadable, InvalidInput if it is not a markups file or has too few points.
std::vector<MarkupPoint> readSlicerMarkups(const std::string& path, std::size_t minPoints = 2);

/// Write points as a Slicer markups file (fiducials, LPS).
void writeSlicerMarkups(const std::string& path, const std::vector<MarkupPoint>& points,
                        bool overwrite = false);

}  // namespace engine
