// SPDX-License-Identifier: Apache-2.0
// Transforms for 3D Slicer and ITK: ITK's text transform file (.tfm).
#pragma once

#include "engine/core/grid_types.h"

#include <openvdb/math/Mat3.h>

#include <string>

namespace engine {

/// @brief Write the rigid or affine motion p ↦ `matrix`·p + `translation` (LPS mm) as an ITK
/// transform file (`AffineTransform_double_3_3`, through ITK's TxtTransformIO), so that 3D Slicer,
/// applying it to a model in LPS, moves the model by that motion. ITK files hold the resampling
/// direction (Slicer's "from parent"), so the file's matrix and translation are the motion's
/// inverse: `matrix`⁻¹ and −`matrix`⁻¹·`translation`, centre 0.
/// @throw InvalidInput if `matrix` is singular, IoError if the file cannot be written.
void writeItkTransform(const std::string& path, const openvdb::math::Mat3d& matrix, const Vec3d& translation,
                       bool overwrite = false);

}  // namespace engine
