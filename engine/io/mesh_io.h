// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/core/mesh.h"

#include <string>

namespace engine {

enum class MeshFormat { Stl, Ply, Obj };

/// Format from the extension (.stl, .ply, .obj); throws InvalidInput for anything else.
MeshFormat meshFormatFromPath(const std::string& path);

/// @brief Write `mesh` (LPS mm) as binary STL, binary little-endian PLY or OBJ, atomically.
/// Output bytes depend only on the mesh (no dates), so equal meshes give equal files.
/// @throw IoError if the file exists (unless overwrite) or cannot be written.
void writeMesh(const std::string& path, const Mesh& mesh, bool overwrite = false);
void writeMesh(const std::string& path, MeshFormat format, const Mesh& mesh, bool overwrite = false);

}  // namespace engine
