// SPDX-License-Identifier: Apache-2.0
// The shape of R between the cutting planes, read from its sections: one closed band around one
// bone (a shaft), or several bones, or something that is not a tube.
#pragma once

#include "engine/core/grid_types.h"
#include "engine/core/mesh.h"

#include <string>
#include <vector>

namespace engine {

/// One closed (or open) polyline where a plane cuts a mesh.
struct SectionLoop {
    bool closed = false;
    bool outer = true;           ///< not inside another closed loop of the same section
    double areaMm2 = 0.0;        ///< closed loops: the enclosed area
    Vec3d centroid{0.0};         ///< of its points
    double minWidthMm = 0.0, maxWidthMm = 0.0;  ///< calipers across 36 directions in the plane
    std::size_t points = 0;
};

/// @brief The loops where the plane {x : x·normal = offset} cuts `mesh` (each triangle edge that
/// crosses it gives a point; a triangle's two points a segment; segments chained by shared edges).
std::vector<SectionLoop> sectionLoops(const Mesh& mesh, const Vec3d& normal, double offset);

/// What R's sections between the planes say.
struct SectionShape {
    std::size_t sections = 0;          ///< planes ⊥ axis examined (1 mm apart, margins left out)
    std::size_t multiLobeSections = 0; ///< with two or more significant outer closed loops
    std::size_t flatSections = 0;      ///< whose largest loop is a flat band (min/max caliper < 0.25)
    std::size_t openSections = 0;      ///< with no significant closed loop
    std::size_t maxLobes = 0;
    /// The section with the most lobes (or the first flat/open one): its distance from the start
    /// of the examined span along the axis, its centre, and its loops' areas (largest first).
    double exampleStationMm = 0.0;
    Vec3d exampleLps{0.0};
    std::vector<double> exampleAreasMm2;
    double exampleMinWidthMm = 0.0, exampleMaxWidthMm = 0.0;
    bool multipleBones() const;  ///< lobes in at least 2 sections and 10 % of them
    bool notATube() const;       ///< flat or open in at least half of the sections
};

/// @brief Sections of `r` by planes ⊥ `axis` every 1 mm from `fromMm` to `toMm` (positions
/// along the axis, in mm of x·axis). A loop counts when it is closed, outer, and at least 3 mm²
/// and a tenth of the section's largest.
SectionShape examineSections(const Mesh& r, const Vec3d& axis, double fromMm, double toMm);

/// @brief R's sections between the cutting planes (LPS points and normals; normals along the
/// bone, start → end): along the mean normal, from where R leaves the start plane to where it
/// reaches the end plane (R's boundary vertices within 1.5 voxels of each plane), 1 mm inside.
/// Without boundary vertices near a plane, R's extent along the axis, 2 mm inside.
SectionShape examineBetweenPlanes(const Mesh& r, const Vec3d& startPoint, const Vec3d& startNormal,
                                  const Vec3d& endPoint, const Vec3d& endNormal, double voxelMm);

}  // namespace engine
