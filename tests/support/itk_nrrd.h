// SPDX-License-Identifier: Apache-2.0
// A NRRD file as ITK reads it (itk::NrrdImageIO, the reader 3D Slicer and ITK-SNAP use): what
// the tests compare ctfix's NRRD outputs against. ITK's headers stay in itk_nrrd.cpp.
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <vector>

namespace testing_support {

struct ItkNrrd {
    unsigned dimensions = 0;   ///< spatial axes
    unsigned components = 0;   ///< values per voxel (a list axis becomes components)
    std::string componentType; ///< ITK's name of the stored type ("unsigned_char", "short", …)
    std::vector<std::size_t> size;
    std::array<double, 3> origin{};                   ///< LPS mm
    std::array<double, 3> spacing{};                  ///< mm
    std::array<std::array<double, 3>, 3> direction{}; ///< direction[a]: LPS unit vector of axis a
    std::vector<unsigned char> bytes;                 ///< the voxels as stored, components fastest
};

/// @brief Reads `path` with ITK's NRRD reader; ADD_FAILURE and an empty result if it cannot.
ItkNrrd readNrrdWithItk(const std::string& path);

}  // namespace testing_support
