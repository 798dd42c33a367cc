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

/// @brief The placed control points of the first markup with at least `minPoints` of them, read
/// as 3D Slicer 5 reads them. `.mrk.json`: points whose `positionStatus` is "defined" or absent
/// (Slicer's unplaced "undefined" and "preview" points are left out); `coordinateSystem` "LPS"
/// (the schema's default when absent) or "RAS"; `coordinateUnits` "mm" (default) or "um".
/// `.fcsv` (Slicer 4's fiducial lists): `# CoordinateSystem` LPS/1 or RAS/0, RAS when absent;
/// the `# columns` header, else id,x,y,z,…,label. Returned in LPS mm.
/// @throw IoError if unreadable, InvalidInput naming the file and the point if it is not a
/// markups file, a point is malformed, or there are too few placed points.
std::vector<MarkupPoint> readSlicerMarkups(const std::string& path, std::size_t minPoints = 2);

/// Write points as a Slicer markups file (fiducials, LPS).
void writeSlicerMarkups(const std::string& path, const std::vector<MarkupPoint>& points,
                        bool overwrite = false);

/// A plane for a Slicer plane markup: through `centre` with unit `normal` (LPS), shown as a
/// square of side `sizeMm`.
struct MarkupPlane {
    std::string label;
    Vec3d centre{0.0}, normal{0.0, 0.0, 1.0};
    double sizeMm = 50.0;
};

/// @brief Write a plane as a 3D Slicer plane markup ("pointNormal": one control point, the
/// centre; the plane's axes and centre in `baseToNode`, LPS; its square in `size` and
/// `planeBounds`), one plane per file as Slicer loads one markups node per file. Every number
/// is written as a floating-point value (Slicer's older readers take no integers there).
/// @throw InvalidInput for a zero normal, IoError if the file cannot be written.
void writeSlicerPlane(const std::string& path, const MarkupPlane& plane, bool overwrite = false);

}  // namespace engine
