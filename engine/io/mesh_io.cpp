// SPDX-License-Identifier: Apache-2.0
#include "engine/io/mesh_io.h"

#include "engine/core/atomic_output.h"
#include "engine/core/errors.h"

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iomanip>

namespace engine {

MeshFormat meshFormatFromPath(const std::string& path) {
    std::string lower = path;
    std::transform(lower.begin(), lower.end(), lower.begin(),
                   [](unsigned char c) { return char(std::tolower(c)); });
    const auto endsWith = [&](const char* s) {
        const std::size_t n = std::strlen(s);
        return lower.size() >= n && lower.compare(lower.size() - n, n, s) == 0;
    };
    if (endsWith(".stl")) return MeshFormat::Stl;
    if (endsWith(".ply")) return MeshFormat::Ply;
    if (endsWith(".obj")) return MeshFormat::Obj;
    throw InvalidInput(path + ": unknown mesh format (expected .stl, .ply or .obj)");
}

namespace {
template <typename T>
void put(std::ofstream& out, T v) {
    out.write(reinterpret_cast<const char*>(&v), sizeof v);  // x86-64: little endian
}

void writeStl(std::ofstream& out, const Mesh& mesh) {
    char header[80] = {};
    std::snprintf(header, sizeof header, "ctfix binary STL, LPS millimetres");
    out.write(header, sizeof header);
    put<std::uint32_t>(out, std::uint32_t(mesh.triangles.size()));
    for (const auto& t : mesh.triangles) {
        const openvdb::Vec3d a(mesh.points[t[0]]), b(mesh.points[t[1]]), c(mesh.points[t[2]]);
        openvdb::Vec3d n = (b - a).cross(c - a);
        const double len = n.length();
        if (len > 0) n /= len;
        for (int k = 0; k < 3; ++k) put<float>(out, float(n[k]));
        for (const auto* p : {&a, &b, &c})
            for (int k = 0; k < 3; ++k) put<float>(out, float((*p)[k]));
        put<std::uint16_t>(out, 0);
    }
}

void writePly(std::ofstream& out, const Mesh& mesh) {
    out << "ply\nformat binary_little_endian 1.0\ncomment ctfix, LPS millimetres\n"
        << "element vertex " << mesh.points.size() << "\nproperty float x\nproperty float y\n"
        << "property float z\nelement face " << mesh.triangles.size()
        << "\nproperty list uchar int vertex_indices\nend_header\n";
    for (const auto& p : mesh.points)
        for (int k = 0; k < 3; ++k) put<float>(out, float(p[k]));
    for (const auto& t : mesh.triangles) {
        put<std::uint8_t>(out, 3);
        for (int k = 0; k < 3; ++k) put<std::int32_t>(out, std::int32_t(t[k]));
    }
}

void writeObj(std::ofstream& out, const Mesh& mesh) {
    out << "# ctfix, LPS millimetres\n" << std::setprecision(9);
    for (const auto& p : mesh.points) out << "v " << p[0] << ' ' << p[1] << ' ' << p[2] << '\n';
    for (const auto& t : mesh.triangles)
        out << "f " << t[0] + 1 << ' ' << t[1] + 1 << ' ' << t[2] + 1 << '\n';
}
}  // namespace

void writeMesh(const std::string& path, const Mesh& mesh, bool overwrite) {
    writeMesh(path, meshFormatFromPath(path), mesh, overwrite);
}

void writeMesh(const std::string& path, MeshFormat format, const Mesh& mesh, bool overwrite) {
    StagedOutput staged(path, StagedOutput::Kind::File, overwrite);
    {
        std::ofstream out(staged.tempPath(), std::ios::binary);
        if (!out) throw IoError(path, "cannot open for writing");
        switch (format) {
            case MeshFormat::Stl: writeStl(out, mesh); break;
            case MeshFormat::Ply: writePly(out, mesh); break;
            case MeshFormat::Obj: writeObj(out, mesh); break;
        }
        out.flush();
        if (!out) throw IoError(path, "write failed (disk full?)");
    }
    staged.commit();
}

}  // namespace engine
