// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <openvdb/openvdb.h>

#include <functional>
#include <string>

namespace engine {

/// @brief Write grids to a Blosc-compressed .vdb file, atomically (temp name, then rename).
/// @throw IoError if the file exists (unless `overwrite`) or cannot be written.
/// Writes `grids` (Blosc-compressed, deterministic UUID), with `fileMeta` as the file's metadata.
void writeVdb(const std::string& path, const openvdb::GridCPtrVec& grids, bool overwrite = false,
              const openvdb::MetaMap& fileMeta = openvdb::MetaMap());

/// @brief Read every grid of a .vdb file.
/// @throw IoError if the file cannot be read.
openvdb::GridPtrVec readVdb(const std::string& path);

/// @brief Run `read`, some OpenVDB reading of the file `path`, under an AllocationCap sized to
/// the file (engine/core/allocation_cap.h): a damaged size field can no longer make OpenVDB
/// allocate gigabytes for a small file. OpenVDB's exceptions and the refused allocation become
/// an IoError naming the file and `what` (e.g. "cannot read grid 'ct'"); a genuine lack of
/// memory stays a std::bad_alloc.
void guardedVdbRead(const std::string& path, const std::string& what, const std::function<void()>& read);

}  // namespace engine
