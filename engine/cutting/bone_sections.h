// SPDX-License-Identifier: Apache-2.0
// The picked bone between the cutting planes, section by section: χ cut by planes ⊥ the bone
// axis, keeping the pieces that M (the picks' boundary points) reaches. One piece per section is
// one bone; two or more are bones that touch within the slab; a flat piece is not a shaft.
#pragma once

#include "engine/core/grid_types.h"
#include "engine/core/plane.h"

#include <utility>
#include <vector>

namespace engine {

/// What the sections of the picked bone between the planes say.
struct SectionShape {
    std::size_t sections = 0;          ///< planes ⊥ axis examined (margins left out)
    std::size_t multiLobeSections = 0; ///< with two or more pieces that count (lobes)
    std::size_t flatSections = 0;      ///< whose largest piece is a flat band (min/max caliper < 0.25)
    std::size_t openSections = 0;      ///< with no piece that counts
    std::size_t maxLobes = 0;
    std::size_t bulgeSections = 0;   ///< of the multi-lobe ones: one piece with a bone joined to its side
    double longestLobeRunMm = 0.0;   ///< longest stretch of consecutive sections with several lobes
    /// Where the sections with several lobes lie: from and to (mm from the start of M along the
    /// axis), and M's length along it.
    double firstLobeStationMm = 0.0, lastLobeStationMm = 0.0, lengthMm = 0.0;
    /// The section with the most lobes (or the first flat/open one): its distance from the start
    /// of M along the axis, the lobes' mean centre, and their areas (largest first).
    double exampleStationMm = 0.0;
    Vec3d exampleLps{0.0};
    std::vector<double> exampleAreasMm2;
    double exampleMinWidthMm = 0.0, exampleMaxWidthMm = 0.0;
    /// The example is one piece with a bone joined to its side: its area, then the bone's own.
    bool exampleJoined = false;
    /// The angle between the cutting planes' normals (both along the bone, start → end), and the
    /// angle between their mean and the line between the picks, degrees.
    double planesAngleDeg = 0.0, axisToPicksDeg = 0.0;
    /// The planes do not bound a stretch of shaft: more than 40° apart, or more than 20° while
    /// their mean is more than 15° off the line between the picks (a bowed shaft keeps its chord
    /// along that line; picks on two bones, or on a trochanter where the plane search finds no
    /// cross-section, do not). The sections ⊥ the mean normal then cut the bone obliquely and say
    /// nothing about bones.
    bool planesDiverge() const;
    bool multipleBones() const;  ///< lobes along 1 mm (consecutive sections), or in at least 2 and 10 % of them; never when the planes diverge
    bool notATube() const;       ///< the planes diverge, or flat or open in at least half of the sections
};

/// The picked bone, section by section (index space): in each section the piece nearest the
/// segment between the picks, its centre, its radius (largest distance ⊥ the axis from the
/// centre of a χ voxel centre its samples fell in) and its area; `several` if the section held other pieces too; `bulge` if that piece
/// is one with a bone joined to its side (see examineBoneSections).
struct BoneProfile {
    struct Section {
        double station = 0.0;  ///< along the axis (voxels, x·axis)
        Vec3d centre{0.0};
        double radius = 0.0, areaMm2 = 0.0;
        bool several = false, bulge = false;
        bool trusted = false;  ///< tells the bone's own centre and radius (separateTouchingBone's reference)
    };
    Vec3d axis{0.0, 0.0, 1.0};
    std::vector<Section> sections;
};

/// @brief Sections of χ ⊥ the mean of the planes' normals (index space; normals along the bone,
/// start → end), every `stepVoxels` from the start of M to its end, leaving out sections that a
/// cutting plane crosses within a voxel of the bone. χ is sampled at half-voxel spacing; a 2-D
/// piece counts (a lobe) when it holds a voxel of M, or lies nearer than `bridgeVoxels` (δ) to a
/// piece that does (the level set would bridge the gap and R wrap both), and covers at least
/// 3 mm² and a tenth of the section's largest piece. The picked bone's piece (nearest the
/// segment between the picks) also counts as two lobes where a bone is joined to its side at the
/// threshold: its area above 1.2 × the median and its centre off the axis that the other sections'
/// centres follow (a quadratic fit) by more than max(1 mm, a tenth of the radius); a bone that
/// widens evenly keeps its centre. Positions and areas in the result are in LPS mm (through
/// `xform`); `profile`, if given, receives the picked bone's sections.
SectionShape examineBoneSections(const ChiGrid& chi, const MaskGrid& region, const Plane& start, const Plane& end,
                                 const openvdb::math::Transform& xform, double stepVoxels, double bridgeVoxels,
                                 const Coord& pickStart, const Coord& pickEnd, BoneProfile* profile = nullptr);

/// @brief The bone that touches the picked one, cut off: the picked bone's centre and radius are
/// taken from the sections where it stands alone (`trusted`: another bone beside it but not
/// joined to it, or none, its area at most 1.2 × the typical one and its radius on the trend of
/// the clean sections), interpolated along the axis across the contact and held past the last;
/// χ's voxels between the planes (and `marginVoxels` beyond them) farther from that centre than
/// the radius + ½ voxel are the other bone (the radius already holds the partial-volume rim). Empty if
/// no section showed another bone, beside or joined.
MaskGrid::Ptr separateTouchingBone(const ChiGrid& chi, const MaskGrid& region, const Plane& start, const Plane& end,
                                   const BoneProfile& profile, double marginVoxels);

/// @brief The CT values the cut-off voxels (`removed`) take: below ρ0 (`threshold`) by enough that,
/// on an edge from a kept voxel of bone outward across the cut (the picked bone's radius + ½
/// voxel from its axis), the iso-surface crosses at the cut, so that the cut face stands where
/// the picked bone's wall is, not a fraction of a voxel beyond it; ρ0 − 500 where no such edge
/// meets the voxel, never below ρ0 − 2000.
std::vector<std::pair<Coord, float>> cutOffValues(const CtGrid& ct, const ChiGrid& chi, const MaskGrid& removed,
                                                  const BoneProfile& profile, float threshold);

}  // namespace engine
