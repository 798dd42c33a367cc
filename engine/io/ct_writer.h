// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/core/progress.h"
#include "engine/io/ct_volume.h"

#include <cstdint>
#include <string>

namespace engine {

enum class DicomCompression { None, JpegLossless, Jpeg2000Lossless };

struct CtWriteOptions {
    DicomCompression dicomCompression = DicomCompression::None;
    /// DICOM: give the files random names and no order (readers must sort by position); in a
    /// multi-frame file, store the frames in random order.
    bool shuffleDicomNames = false;
    /// DICOM: one Enhanced CT Image Storage file holding every slice as a frame (positions in the
    /// per-frame functional groups), instead of one CT Image Storage file per slice.
    bool dicomMultiFrame = false;
    std::uint64_t seed = 1;
    /// Replace an existing output.
    bool overwrite = false;
};

/// @brief Write a CT volume from `source` (values rounded to int16 HU) in `format`:
/// NIfTI-1 (`.nii`/`.nii.gz`, sform+qform in RAS), NRRD, MetaImage, a DICOM series folder
/// (one CT Image Storage file per slice, or one Enhanced CT multi-frame file), or `.vdb` (float grid "ct", Blosc).
/// The output appears only when complete.
/// @throw IoError if `path` exists (unless overwrite) or cannot be written.
void writeCtVolume(const std::string& path, CtFormat format, SliceSource& source,
                   const CtWriteOptions& options = {}, Progress& progress = Progress::none());

/// Format from a file name's extension (".nii", ".nii.gz", ".nrrd", ".nhdr", ".mha", ".mhd",
/// ".vdb"; anything else: DICOM folder).
CtFormat formatFromPath(const std::string& path);

}  // namespace engine
