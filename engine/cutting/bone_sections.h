// SPDX-License-Identifier: Apache-2.0
// The picked bone between the cutting planes, section by section: χ cut by planes ⊥ the bone
// axis, keeping the pieces that M (the picks' boundary points) reaches. One piece per section is
// one bone; two or more are bones that touch within the slab; a flat piece is not a shaft.
#pragma once

#include "engine/core/grid_types.h"
#include "engine/core/plane.h"

#include <vector>

namespace engine {

/// What the sections of the picked bone between the planes say.
struct SectionShape {
    std::size_t sections = 0;          ///< planes ⊥ axis examined (1 mm apart, margins left out)
    std::size_t multiLobeSections = 0; ///< with two or more pieces that count (lobes)
    std::size_t flatSections = 0;      ///< whose largest piece is a flat band (min/max caliper < 0.25)
    std::size_t openSections = 0;      ///< with no piece that counts
    std::size_t maxLobes = 0;
    /// The section with the most lobes (or the first flat/open one): its distance from the start
    /// of M along the axis, the lobes' mean centre, and their areas (largest first).
    double exampleStationMm = 0.0;
    Vec3d exampleLps{0.0};
    std::vector<double> exampleAreasMm2;
    double exampleMinWidthMm = 0.0, exampleMaxWidthMm = 0.0;
    bool multipleBones() const;  ///< lobes in at least 2 sections and 10 % of them
    bool notATube() const;       ///< flat or open in at least half of the sections
};

/// @brief Sections of χ ⊥ the mean of the planes' normals (index space; normals along the bone,
/// start → end), every `stepVoxels` from the start of M to its end, leaving out sections that a
/// cutting plane crosses within 2 voxels of the bone. χ is sampled at half-voxel spacing; a 2-D
/// piece counts when it holds a voxel of M, covers at least 3 mm² and a tenth of the section's
/// largest piece. Positions and areas in the result are in LPS mm (through `xform`).
SectionShape examineBoneSections(const ChiGrid& chi, const MaskGrid& region, const Plane& start, const Plane& end,
                                 const openvdb::math::Transform& xform, double stepVoxels);

/// The picked bone, section by section (index space): in each section the piece nearest the
/// segment between the picks, its centre, its radius (largest distance of its samples from the
/// centre) and its area; `several` if the section held other pieces too.
struct BoneProfile {
    struct Section {
        double station = 0.0;  ///< along the axis (voxels, x·axis)
        Vec3d centre{0.0};
        double radius = 0.0, areaMm2 = 0.0;
        bool several = false;
    };
    Vec3d axis{0.0, 0.0, 1.0};
    std::vector<Section> sections;
};
SectionShape examineBoneSections(const ChiGrid& chi, const MaskGrid& region, const Plane& start, const Plane& end,
                                 const openvdb::math::Transform& xform, double stepVoxels, const Coord& pickStart,
                                 const Coord& pickEnd, BoneProfile* profile);

/// @brief The bone that touches the picked one, cut off: the picked bone's centre and radius are
/// taken from the sections where it stands alone (with another piece beside it, or alone at no
/// more than 1.2 × the median area of those), interpolated along the axis across the contact;
/// χ's voxels between the planes (and `marginVoxels` beyond them) farther from that centre than
/// the radius + ½ voxel are the other bone (the radius already holds the partial-volume rim). Empty if no section showed another piece.
MaskGrid::Ptr separateTouchingBone(const ChiGrid& chi, const MaskGrid& region, const Plane& start, const Plane& end,
                                   const BoneProfile& profile, double marginVoxels);

}  // namespace engine
