// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/core/grid_types.h"
#include "engine/core/progress.h"

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace engine {

/// File formats a CT volume can come in.
enum class CtFormat { Dicom, Nifti, Nrrd, MetaImage, Vdb };
const char* toString(CtFormat format);

/// @brief Sampling geometry of a voxel volume in the patient system (LPS, mm).
/// world(i,j,k) = origin + direction · diag(spacing) · (i,j,k)ᵀ, at voxel centres.
struct VolumeGeometry {
    std::int64_t dims[3] = {0, 0, 0};       ///< voxels along i, j, k
    Vec3d spacing{1.0, 1.0, 1.0};           ///< mm along i, j, k
    Vec3d origin{0.0, 0.0, 0.0};            ///< LPS mm of voxel (0,0,0)
    openvdb::Mat3d direction = openvdb::Mat3d::identity();  ///< column a: LPS unit vector of axis a

    std::int64_t voxelCount() const { return dims[0] * dims[1] * dims[2]; }
    Vec3d indexToWorld(const Vec3d& ijk) const;
    /// @throw InvalidInput (prefixed with `where`) on non-positive sizes, non-finite or zero
    /// spacing, or a direction matrix that is not orthonormal.
    void validate(const std::string& where) const;
};

/// What the reader found in the file(s), before resampling.
struct CtHeader {
    std::string path;
    CtFormat format = CtFormat::Nifti;
    VolumeGeometry geometry;
    std::string storedType;        ///< e.g. "int16"
    std::string seriesUid;         ///< DICOM only
    std::string description;       ///< series description / NIfTI descrip
    std::string orientationSource; ///< "sform", "qform", "pixdim", "IOP", "space directions" …
    std::int64_t fileCount = 1;
    std::vector<std::string> notes;  ///< non-fatal remarks (other series found, …)
};

/// @brief A source of CT slices (HU, float), read in increasing k. Readers and the phantom
/// generator implement it, so every consumer streams and never needs the dense volume.
class SliceSource {
public:
    virtual ~SliceSource() = default;
    virtual const CtHeader& header() const = 0;
    /// Fill `out` (dims[0]·dims[1] values, i fastest) with slice k in HU.
    /// Calls come with k = 0, 1, 2 … (a source may be re-read from the start).
    /// @throw InvalidInput / IoError on bad data (naming the file and slice).
    virtual void readSlice(std::int64_t k, float* out) = 0;
};

/// Slices of a float grid over an index box (its volume box when `box` is empty), in the grid's
/// own geometry: a .vdb read back, or a stage grid (the edited CT) written as a volume file.
class GridSliceSource final : public SliceSource {
public:
    GridSliceSource(CtGrid::ConstPtr grid, const CoordBBox& box, const std::string& path);
    const CtHeader& header() const override { return mHeader; }
    void readSlice(std::int64_t k, float* out) override;

private:
    CtGrid::ConstPtr mGrid;
    CoordBBox mBox;
    CtHeader mHeader;
};

/// How much of the CT to keep as active voxels.
struct CtLoadParams {
    /// Cubic output voxel size Δg [mm]; default: the smallest input spacing.
    std::optional<double> voxelSize;
    /// Keep policy 1 (no bone threshold known): voxels with ρ ≥ airCutoff [HU] are kept.
    float airCutoff = -500.0f;
    /// Keep policy 2: if set to ρ0, keep only bone (ρ ≥ ρ0) and a band of `bandVoxels` voxels
    /// around it; all other voxels become background. Enough for every stage (docs/design.md).
    std::optional<float> boneBandThreshold;
    int bandVoxels = 3;
    /// DICOM: the SeriesInstanceUID to load; default: the largest CT series in the folder.
    std::string seriesUid;
    /// Refuse volumes whose dense float copy would exceed this many bytes before reading them.
    std::uint64_t maxDenseBytes = std::uint64_t(64) << 30;
};

/// CT value of inactive voxels (air), HU.
inline constexpr float kBackgroundHu = -1000.0f;

/// @brief Detect the format of `path` (a folder → DICOM) and open a streaming slice source.
/// @throw IoError if the path does not exist or cannot be read, InvalidInput on bad headers.
std::unique_ptr<SliceSource> openCtSource(const std::string& path, const CtLoadParams& params);

/// @brief Header of the CT at `path` without reading voxels (VDB: the grid's metadata).
CtHeader readCtHeader(const std::string& path, const CtLoadParams& params = {});

/// @brief Load a CT volume into a sparse OpenVDB grid named "ct" (HU, index → LPS mm,
/// cubic voxels, volume box in metadata), streaming slice by slice.
/// Anisotropic input is resampled trilinearly onto cubic voxels (see docs/design.md).
CtGrid::Ptr loadCt(const std::string& path, const CtLoadParams& params = {},
                   Progress& progress = Progress::none());

/// @brief The same from any slice source (used by loadCt and the phantom generator).
CtGrid::Ptr buildCtGrid(SliceSource& source, const CtLoadParams& params,
                        Progress& progress = Progress::none());

/// Geometry of the cubic grid that buildCtGrid produces from `geometry`.
VolumeGeometry resampledGeometry(const VolumeGeometry& geometry, double voxelSize);

/// The OpenVDB transform (index → LPS mm) of a cubic-voxel geometry.
openvdb::math::Transform::Ptr makeTransform(const VolumeGeometry& cubic);

/// Memory of a grid's tree in bytes next to its dense float size.
struct GridMemory {
    std::uint64_t treeBytes = 0;
    std::uint64_t denseFloatBytes = 0;
    std::uint64_t denseInt16Bytes = 0;
    std::uint64_t activeVoxels = 0;
};
GridMemory gridMemory(const CtGrid& ct);

}  // namespace engine
