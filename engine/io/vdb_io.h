// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <openvdb/openvdb.h>

#include <string>

namespace engine {

/// @brief Write grids to a Blosc-compressed .vdb file, atomically (temp name, then rename).
/// @throw IoError if the file exists (unless `overwrite`) or cannot be written.
void writeVdb(const std::string& path, const openvdb::GridCPtrVec& grids, bool overwrite = false);

/// @brief Read every grid of a .vdb file.
/// @throw IoError if the file cannot be read.
openvdb::GridPtrVec readVdb(const std::string& path);

}  // namespace engine
