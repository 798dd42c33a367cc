// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/io/ct_volume.h"
#include "engine/io/ct_writer.h"

#include <memory>
#include <optional>
#include <string>

namespace engine::detail {

std::unique_ptr<SliceSource> openNiftiSource(const std::string& path);
/// NRRD (.nrrd, .nhdr) through ITK.
std::unique_ptr<SliceSource> openItkSource(const std::string& path, CtFormat format);
/// MetaImage (.mha, .mhd) through our own reader (metaimage_io.cpp), not ITK's MetaIO.
std::unique_ptr<SliceSource> openMetaImageSource(const std::string& path);
/// `voxelSize`: the load's cubic voxel size (--voxel-size), for the regular stack a tilted or
/// irregularly spaced series is resampled onto (default: its finest spacing).
std::unique_ptr<SliceSource> openDicomSource(const std::string& path, const std::string& seriesUid,
                                             std::optional<double> voxelSize = std::nullopt);

void writeNifti(const std::string& path, SliceSource& source, Progress& progress);
void writeItk(const std::string& path, CtFormat format, SliceSource& source, Progress& progress);
void writeDicom(const std::string& folder, SliceSource& source, const CtWriteOptions& options,
                Progress& progress);

/// Convert one slice of stored values to HU with slope/intercept; throws on non-finite values.
void storedToHu(const void* stored, const std::string& type, std::int64_t count, double slope,
                double intercept, float* out, const std::string& where);
/// Bytes per stored value for a type name ("int16", "uint8", "float32" …); 0 if unknown.
int storedTypeSize(const std::string& type);

/// Round HU to int16 for storage (clamped).
std::int16_t huToInt16(float hu);

}  // namespace engine::detail
