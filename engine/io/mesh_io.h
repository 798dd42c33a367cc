// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/core/mesh.h"

#include <string>
#include <utility>
#include <vector>

namespace engine {

enum class MeshFormat { Stl, Ply, Obj, ThreeMf };

/// Format from the extension (.stl, .ply, .obj, .3mf); throws InvalidInput for anything else.
MeshFormat meshFormatFromPath(const std::string& path);

/// What a mesh's coordinates are: patient space (LPS mm; STL, PLY and OBJ say `SPACE=LPS`, the
/// token 3D Slicer reads to place a model), or a model's own frame (a plate as designed, not yet
/// posed on a patient), which the files say instead.
enum class MeshSpace { PatientLps, Model, PrintBed };

/// What a file says about its part besides the geometry: 3MF gets `name` as the object's name
/// and each entry as model metadata (3MF's well-known names: Title, Application, Description,
/// CreationDate…); PLY and OBJ get them as comments; STL has no room for them.
struct MeshMetadata {
    std::string name;
    std::vector<std::pair<std::string, std::string>> entries;
};

/// @brief Write `mesh` (mm) as binary STL, binary little-endian PLY (with area-weighted vertex
/// normals), OBJ or 3MF (lib3mf, millimetres), atomically.
/// Output bytes depend only on the mesh (no dates), so equal meshes give equal files.
/// @throw IoError if the file exists (unless overwrite) or cannot be written.
void writeMesh(const std::string& path, const Mesh& mesh, bool overwrite = false,
               MeshSpace space = MeshSpace::PatientLps);
void writeMesh(const std::string& path, MeshFormat format, const Mesh& mesh, bool overwrite = false,
               MeshSpace space = MeshSpace::PatientLps, const MeshMetadata& metadata = {});

/// @brief Read a triangle mesh (STL ASCII or binary, OBJ, PLY through assimp; 3MF through
/// lib3mf), in the file's units taken as mm. Vertices at the same position are welded, so a
/// closed STL comes back as a closed indexed mesh; polygons are triangulated.
/// @throw IoError if unreadable; InvalidInput if the file holds no triangles or non-finite points.
Mesh readMesh(const std::string& path);

}  // namespace engine
