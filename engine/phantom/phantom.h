// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/io/ct_volume.h"

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace engine {

/// A hole through the cortex, drilled radially from the canal outwards (a nutrient foramen or,
/// when wide, a defect), or a blind pit in the outer wall.
struct PhantomHole {
    double stationMm = 0.0;  ///< position along the bone axis, from the axis centre
    double angleDeg = 0.0;   ///< around the axis, in the bone's cross-section frame
    double diameterMm = 1.5;
    double depthMm = 0.0;    ///< > 0: a blind pit this deep from the outer wall; 0: through to the canal
};

/// A long bone: a tube of cortical bone around a medullary canal, along a (gently curved)
/// axis with slowly varying radius.
struct LongBoneParams {
    Vec3d centreMm{0.0, 0.0, 0.0};  ///< LPS point on the axis (its middle)
    double tiltDeg = 15.0;          ///< angle between the axis and S (the scanner z)
    double azimuthDeg = 30.0;       ///< direction of the tilt, measured from L towards P
    double halfLengthMm = 200.0;    ///< the tube runs this far both ways (usually leaves the volume)
    double outerRadiusMm = 11.0;
    double cortexMm = 3.5;          ///< canal radius = outer radius − cortex
    /// An eccentric canal: its axis shifted this far (mm, < cortexMm) towards
    /// `canalOffsetAngleDeg` around the bone, so that the cortex is cortexMm − offset thick on
    /// that side and cortexMm + offset on the other.
    double canalOffsetMm = 0.0;
    double canalOffsetAngleDeg = 0.0;  ///< in the section frame of the foramina's angles
    double radiusVariation = 0.06;  ///< relative amplitude of the slow radius change
    double wavelengthMm = 90.0;
    double taperPerMm = 0.0;        ///< radius change per mm along the axis
    double bendMm = 0.0;            ///< sagitta of the axis curve over ±halfLength
    double bendAngleDeg = 0.0;      ///< turns the plane of the bend about the axis (0: towards S's side)
    double ellipticity = 0.0;       ///< elliptic section: radius × (1 + e·cos 2φ), φ from the bend direction
    bool hasCanal = true;
    std::vector<PhantomHole> holes;
    /// The +halfLength end is a rounded head (a hemisphere of the end's outer radius, the cortex
    /// closing the canal over it), not an open cut: the bone ends inside the volume at a joint.
    bool closedEnd = false;
    /// A joint's partner: a ball cut out of this bone's −halfLength end (its socket; radius 0 =
    /// none), and no material nearer than `clearanceMm` to the first bone's outer envelope.
    double socketRadiusMm = 0.0;
    Vec3d socketCentreMm{0.0, 0.0, 0.0};
    double clearanceMm = -1.0;  ///< < 0: no clearance kept
};

/// A bar with a square cross-section (sharp edges, the paper's Fig. 10 case).
struct BarParams {
    Vec3d centreMm{0.0, 0.0, 0.0};
    double tiltDeg = 20.0;
    double azimuthDeg = 30.0;
    double halfWidthMm = 8.0;
    double halfThicknessMm = 0.0;  ///< > 0: a flat plate this thin (half) across, not a square bar
    double halfLengthMm = 200.0;
};

struct SphereParams {
    Vec3d centreMm{0.0, 0.0, 0.0};
    double radiusMm = 15.0;
    double shellMm = 0.0;  ///< 0: solid; > 0: hollow shell of that thickness
};

/// How a voxel's value is taken from the continuous phantom.
enum class PhantomSampling {
    Point,  ///< the value at the voxel centre (the blur σ models the scanner's partial volume)
    Box,    ///< the mean over the voxel's box (4 × 4 × 4 sub-samples where an edge is near)
};

/// Everything that defines a generated CT phantom. Geometry is in LPS mm, independent of the
/// sampling grid, so the same bone can be sampled at any resolution and orientation.
struct PhantomParams {
    std::string preset = "long-bone";
    std::int64_t dims[3] = {128, 128, 160};
    Vec3d spacingMm{0.6, 0.6, 0.6};
    /// Rotation of the volume's axes about L (an oblique acquisition), degrees.
    double obliqueDeg = 0.0;
    /// LPS position of the volume centre.
    Vec3d volumeCentreMm{0.0, 0.0, 0.0};

    std::vector<LongBoneParams> longBones;
    std::vector<BarParams> bars;
    std::vector<SphereParams> spheres;

    /// A dense marker bead (landmark) in the soft tissue.
    bool hasBead = true;
    Vec3d beadCentreMm{0.0, 0.0, 0.0};
    double beadRadiusMm = 1.5;

    float boneHu = 1500.0f;
    float marrowHu = -30.0f;
    float softTissueHu = 50.0f;
    float airHu = -1000.0f;
    float beadHu = 3000.0f;
    /// Body: an elliptic cylinder along S filled with soft tissue; air outside. Semi-axes in mm,
    /// 0 = the whole volume is soft tissue.
    double bodySemiAxisLMm = 0.0;
    double bodySemiAxisPMm = 0.0;
    double blurMm = 0.5;    ///< partial-volume blur σ (Gaussian edge profile)
    double noiseHu = 15.0;  ///< σ of the additive noise
    PhantomSampling sampling = PhantomSampling::Point;
    /// Round every value to a whole HU, as scanners store them (int16): many voxels then hold
    /// exactly an integer threshold.
    bool integerHu = false;
    std::uint64_t seed = 1;

    /// Suggested picks (LPS mm, on the outer wall of the first long bone) and parameters.
    Vec3d pickStartMm{0.0, 0.0, 0.0};
    Vec3d pickEndMm{0.0, 0.0, 0.0};
    double pickStationMm = 0.0;  ///< long-bone presets: the picks lie on the first bone's outer wall at ∓ this station
    double contactLengthMm = 0.0;  ///< touching-bones: the analytic surfaces overlap over this length
    Vec3d contactLps{0.0};         ///< touching-bones, joint: where the bones touch
    double jointGapMm = 0.0;       ///< joint: the gap between the head and its partner's socket
    double flexionDeg = 0.0;       ///< joint: the angle between the two bones' axes
    double suggestedHoleDiameterMm = 2.5;
};

/// @brief Parameters of a named preset ("long-bone", "curved-bone", "bar", "sphere",
/// "hollow-sphere", "defect-bone", "full-body") scaled to a volume of `dims` voxels of
/// `spacingMm`. "full-body" is a skeleton-like set of bones in a body along S (made for
/// 512 × 512 × 2000 at 0.8 × 0.8 × 1 mm, phantomPresetDefaultGrid()); its first long bone, the
/// picked one, is the left femur.
/// @throw InvalidInput for an unknown preset.
PhantomParams phantomPreset(const std::string& preset, const std::int64_t dims[3],
                            const Vec3d& spacingMm);

/// The picked (first) long bone's shape, where it departs from a preset's: unset fields keep the
/// preset's value.
struct BoneShape {
    std::optional<double> radiusMm, radiusVariation, wavelengthMm, taperPerMm, halfLengthMm, bendMm, ellipticity;
    std::optional<double> pickDistanceMm;  ///< along the axis between the suggested picks
    std::optional<double> contactLengthMm; ///< touching-bones: length of the contact with the neighbour
    std::optional<double> jointGapMm;      ///< joint: gap between the head and the partner's socket
    std::optional<double> flexionDeg;      ///< joint: angle between the two bones' axes
    std::optional<double> barThicknessMm;  ///< bar: a flat plate this thick instead of a square bar
    bool empty() const {
        return !radiusMm && !radiusVariation && !wavelengthMm && !taperPerMm && !halfLengthMm && !bendMm &&
               !ellipticity && !pickDistanceMm && !contactLengthMm && !jointGapMm && !flexionDeg && !barThicknessMm;
    }
};
/// @brief Reshape the picked long bone of a long-bone preset; the neighbouring bone moves away by
/// as much as the bone grows, the suggested picks follow the bone.
/// @throw InvalidInput naming the option (--radius, --taper …) that is out of range.
void reshapePickedBone(PhantomParams& params, const BoneShape& shape);

/// The LPS point at `station` (mm along the axis from its centre) on a long bone's outer wall,
/// at `angleDeg` around the axis in its cross-section frame (the suggested picks use 90°).
Vec3d pointOnOuterWall(const LongBoneParams& bone, double station, double angleDeg = 90.0);

/// Names of the presets, for help texts.
std::vector<std::string> phantomPresetNames();

/// The grid a preset is made for when the user gives none: 128 × 128 × 160 at 0.6 mm, or
/// 512 × 512 × 2000 at 0.8 × 0.8 × 1.0 mm for "full-body".
void phantomPresetDefaultGrid(const std::string& preset, std::int64_t dims[3], Vec3d& spacingMm);

/// @brief A CT phantom with analytic ground truth. It is a SliceSource, so it streams into
/// the sparse loader or any writer without ever holding the dense volume.
class Phantom final : public SliceSource {
public:
    /// @throw InvalidInput on inconsistent parameters.
    explicit Phantom(PhantomParams params);
    ~Phantom() override;

    const CtHeader& header() const override { return mHeader; }
    void readSlice(std::int64_t k, float* out) override;

    const PhantomParams& params() const { return mParams; }
    /// ρ at an LPS point, without noise (the expected CT value).
    float expectedHu(const Vec3d& lps) const;
    /// ρ at voxel (i,j,k) of the phantom's own grid, by its sampling, with noise (rounded if integerHu).
    float sampleHu(std::int64_t i, std::int64_t j, std::int64_t k) const;

    /// Signed distance-like function to the outer wall of long bone `b` (< 0 inside its outer
    /// envelope; the canal and holes count as inside), in mm.
    double outerWallDistance(const Vec3d& lps, std::size_t b = 0) const;
    /// < 0 inside the medullary canal of long bone `b`, in mm.
    double canalDistance(const Vec3d& lps, std::size_t b = 0) const;
    /// < 0 inside bone material (all bones; holes and canals removed), in mm.
    double boneDistance(const Vec3d& lps) const;
    /// < 0 inside bone material of the picked (first) structure only.
    double firstBoneDistance(const Vec3d& lps) const;
    /// < 0 inside bone material of every structure but the first.
    double otherBonesDistance(const Vec3d& lps) const;
    /// Unit tangent of long bone `b`'s axis at the station closest to `lps`.
    Vec3d axisTangentAt(const Vec3d& lps, std::size_t b = 0) const;
    /// Axis station (mm from the axis centre) closest to `lps`.
    double stationOf(const Vec3d& lps, std::size_t b = 0) const;
    /// LPS centre of hole `h` of long bone `b` on the outer wall, and its axis direction.
    Vec3d holeCentreOnWall(std::size_t h, std::size_t b = 0) const;
    Vec3d holeDirection(std::size_t h, std::size_t b = 0) const;

    /// JSON description: grid, geometry, truth, suggested picks and parameters.
    std::string describeJson() const;

private:
    struct Impl;
    std::unique_ptr<Impl> mImpl;
    PhantomParams mParams;
    CtHeader mHeader;
};

}  // namespace engine
