// SPDX-License-Identifier: Apache-2.0
#include "engine/io/mesh_io.h"

#include "engine/core/atomic_output.h"
#include "engine/core/errors.h"

#include <Model/COM/NMR_DLLInterfaces.h>
#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <vector>
#include <cstdlib>
#include <iterator>
#include <sstream>
#include <filesystem>
#include <unordered_map>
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
    if (endsWith(".3mf")) return MeshFormat::ThreeMf;
    throw InvalidInput(path + ": unknown mesh format (expected .stl, .ply, .obj or .3mf)");
}

namespace {
template <typename T>
void put(std::ofstream& out, T v) {
    out.write(reinterpret_cast<const char*>(&v), sizeof v);  // x86-64: little endian
}

/// The files' statement of their coordinates (SPACE=LPS is the token 3D Slicer reads).
const char* spaceText(MeshSpace space) {
    switch (space) {
        case MeshSpace::PatientLps: return "SPACE=LPS millimetres";
        case MeshSpace::Model: return "plate model frame (not patient space), millimetres";
        case MeshSpace::PrintBed: return "print bed frame (not patient space), millimetres";
    }
    return "";
}

void writeStl(std::ofstream& out, const Mesh& mesh, MeshSpace space) {
    char header[80] = {};
    std::snprintf(header, sizeof header, "ctfix binary STL %s", spaceText(space));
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

/// One line of text (a comment must not break the header).
std::string oneLine(std::string s) {
    for (char& c : s)
        if (c == '\n' || c == '\r') c = ' ';
    return s;
}

void writePly(std::ofstream& out, const Mesh& mesh, MeshSpace space, const MeshMetadata& meta) {
    out << "ply\nformat binary_little_endian 1.0\ncomment " << (space == MeshSpace::PatientLps ? "SPACE=LPS" : "ctfix")
        << "\ncomment ctfix, " << spaceText(space) << "\n";
    if (!meta.name.empty()) out << "comment name: " << oneLine(meta.name) << "\n";
    for (const auto& [k, v] : meta.entries) out << "comment " << oneLine(k) << ": " << oneLine(v) << "\n";
    out
        << "element vertex " << mesh.points.size() << "\nproperty float x\nproperty float y\n"
        << "property float z\nproperty float nx\nproperty float ny\nproperty float nz\nelement face "
        << mesh.triangles.size() << "\nproperty list uchar int vertex_indices\nend_header\n";
    // Vertex normals: the area-weighted sum of the triangles' normals around each vertex.
    std::vector<openvdb::Vec3d> normal(mesh.points.size(), openvdb::Vec3d(0.0));
    for (const auto& t : mesh.triangles) {
        const openvdb::Vec3d a(mesh.points[t[0]]), b(mesh.points[t[1]]), c(mesh.points[t[2]]);
        const openvdb::Vec3d n = (b - a).cross(c - a);  // length: twice the area
        for (int k = 0; k < 3; ++k) normal[t[k]] += n;
    }
    for (std::size_t i = 0; i < mesh.points.size(); ++i) {
        openvdb::Vec3d n = normal[i];
        const double len = n.length();
        if (len > 0) n /= len;
        for (int k = 0; k < 3; ++k) put<float>(out, float(mesh.points[i][k]));
        for (int k = 0; k < 3; ++k) put<float>(out, float(n[k]));
    }
    for (const auto& t : mesh.triangles) {
        put<std::uint8_t>(out, 3);
        for (int k = 0; k < 3; ++k) put<std::int32_t>(out, std::int32_t(t[k]));
    }
}

void writeObj(std::ofstream& out, const Mesh& mesh, MeshSpace space, const MeshMetadata& meta) {
    if (space == MeshSpace::PatientLps) out << "# SPACE=LPS\n";
    out << "# ctfix, " << spaceText(space) << "\n" << std::setprecision(9);
    for (const auto& [k, v] : meta.entries) out << "# " << oneLine(k) << ": " << oneLine(v) << "\n";
    if (!meta.name.empty()) out << "o " << oneLine(meta.name) << "\n";
    for (const auto& p : mesh.points) out << "v " << p[0] << ' ' << p[1] << ' ' << p[2] << '\n';
    for (const auto& t : mesh.triangles)
        out << "f " << t[0] + 1 << ' ' << t[1] + 1 << ' ' << t[2] + 1 << '\n';
}
/// Owns one lib3mf object.
struct Lib3mf {
    NMR::PLib3MFBase* p = nullptr;
    ~Lib3mf() {
        if (p) NMR::lib3mf_release(p);
    }
};

void check3mf(LIB3MFRESULT r, const std::string& path, const char* what) {
    if (r != LIB3MF_OK) throw IoError(path, std::string("3MF: ") + what + " failed");
}

/// A UUID derived from the mesh's bytes and a salt (FNV-1a, 2 × 64 bit), formatted as an RFC 4122
/// name-based UUID: equal meshes give equal files (lib3mf would otherwise draw random ones).
std::string contentUuid(const Mesh& mesh, std::uint64_t salt) {
    std::uint64_t h[2] = {0xcbf29ce484222325ull ^ salt, 0x84222325cbf29ce4ull + salt};
    const auto mix = [&](const void* data, std::size_t n) {
        const auto* b = static_cast<const unsigned char*>(data);
        for (std::size_t i = 0; i < n; ++i) {
            h[0] = (h[0] ^ b[i]) * 0x100000001b3ull;
            h[1] = (h[1] ^ b[i]) * 0x100000001b3ull + 0x9e3779b97f4a7c15ull;
        }
    };
    mix(mesh.points.data(), mesh.points.size() * sizeof(mesh.points[0]));
    mix(mesh.triangles.data(), mesh.triangles.size() * sizeof(mesh.triangles[0]));
    unsigned char u[16];
    for (int i = 0; i < 16; ++i) u[i] = (unsigned char)(h[i / 8] >> (8 * (i % 8)));
    u[6] = (unsigned char)((u[6] & 0x0f) | 0x50);  // version 5 (name-based)
    u[8] = (unsigned char)((u[8] & 0x3f) | 0x80);  // RFC 4122 variant
    char buf[40];
    std::snprintf(buf, sizeof buf, "%02x%02x%02x%02x-%02x%02x-%02x%02x-%02x%02x-%02x%02x%02x%02x%02x%02x", u[0], u[1],
                  u[2], u[3], u[4], u[5], u[6], u[7], u[8], u[9], u[10], u[11], u[12], u[13], u[14], u[15]);
    return buf;
}

void write3mf(const std::string& tempPath, const std::string& path, const Mesh& mesh, const MeshMetadata& meta) {
    Lib3mf model, object, item, writer;
    check3mf(NMR::lib3mf_createmodel(&model.p), path, "creating the model");
    check3mf(NMR::lib3mf_model_setunit(model.p, NMR::MODELUNIT_MILLIMETER), path, "setting the unit");
    check3mf(NMR::lib3mf_model_addmeshobject(model.p, &object.p),
             path, "adding the mesh");
    std::vector<NMR::MODELMESHVERTEX> v(mesh.points.size());
    for (std::size_t i = 0; i < v.size(); ++i)
        for (int k = 0; k < 3; ++k) v[i].m_fPosition[k] = mesh.points[i][k];
    std::vector<NMR::MODELMESHTRIANGLE> t(mesh.triangles.size());
    for (std::size_t i = 0; i < t.size(); ++i)
        for (int k = 0; k < 3; ++k) t[i].m_nIndices[k] = DWORD(mesh.triangles[i][k]);
    check3mf(NMR::lib3mf_meshobject_setgeometry(object.p, v.data(), DWORD(v.size()), t.data(), DWORD(t.size())),
             path, "setting the geometry");
    check3mf(NMR::lib3mf_model_addbuilditem(model.p, object.p, nullptr,
                                            &item.p),
             path, "adding the build item");
    check3mf(NMR::lib3mf_object_setuuidutf8(object.p, contentUuid(mesh, 1).c_str()), path, "setting the object UUID");
    check3mf(NMR::lib3mf_builditem_setuuidutf8(item.p, contentUuid(mesh, 2).c_str()), path, "setting the item UUID");
    check3mf(NMR::lib3mf_model_setbuilduuidutf8(model.p, contentUuid(mesh, 3).c_str()), path, "setting the build UUID");
    if (!meta.name.empty()) check3mf(NMR::lib3mf_object_setnameutf8(object.p, meta.name.c_str()), path, "naming the object");
    for (const auto& [k, v] : meta.entries)
        check3mf(NMR::lib3mf_model_addmetadatautf8(model.p, k.c_str(), v.c_str()), path, "adding metadata");
    check3mf(NMR::lib3mf_model_querywriter(model.p, "3mf", &writer.p),
             path, "creating the writer");
    check3mf(NMR::lib3mf_writer_writetofileutf8(writer.p, tempPath.c_str()), path, "writing");
}

Mesh read3mf(const std::string& path) {
    Lib3mf model, reader, iterator;
    check3mf(NMR::lib3mf_createmodel(&model.p), path, "creating the model");
    check3mf(NMR::lib3mf_model_queryreader(model.p, "3mf", &reader.p), path,
             "creating the reader");
    if (NMR::lib3mf_reader_readfromfileutf8(reader.p, path.c_str()) != LIB3MF_OK)
        throw IoError(path, "not a readable 3MF file");
    check3mf(NMR::lib3mf_model_getmeshobjects(model.p, &iterator.p),
             path, "listing the meshes");
    Mesh out;
    BOOL more = false;
    while (NMR::lib3mf_resourceiterator_movenext(iterator.p, &more) == LIB3MF_OK && more) {
        Lib3mf resource;
        check3mf(NMR::lib3mf_resourceiterator_getcurrent(iterator.p, &resource.p),
                 path, "reading a mesh");
        DWORD nv = 0, nt = 0;
        check3mf(NMR::lib3mf_meshobject_getvertexcount(resource.p, &nv), path, "counting vertices");
        check3mf(NMR::lib3mf_meshobject_gettrianglecount(resource.p, &nt), path, "counting triangles");
        std::vector<NMR::MODELMESHVERTEX> v(nv);
        std::vector<NMR::MODELMESHTRIANGLE> t(nt);
        if (nv) check3mf(NMR::lib3mf_meshobject_getvertices(resource.p, v.data(), nv, nullptr), path, "reading vertices");
        if (nt) check3mf(NMR::lib3mf_meshobject_gettriangleindices(resource.p, t.data(), nt, nullptr), path, "reading triangles");
        const std::uint32_t base = std::uint32_t(out.points.size());
        for (const auto& p : v) out.points.emplace_back(p.m_fPosition[0], p.m_fPosition[1], p.m_fPosition[2]);
        for (const auto& tri : t) {
            for (int k = 0; k < 3; ++k)
                if (tri.m_nIndices[k] >= nv) throw InvalidInput(path + ": a triangle refers to a missing vertex");
            out.triangles.emplace_back(base + tri.m_nIndices[0], base + tri.m_nIndices[1], base + tri.m_nIndices[2]);
        }
    }
    return out;
}

/// Weld vertices at bit-identical positions; drop triangles that collapse.
Mesh weld(const Mesh& in) {
    struct Hash {
        std::size_t operator()(const openvdb::Vec3f& p) const {
            std::uint32_t b[3];
            const float f[3] = {p[0], p[1], p[2]};
            std::memcpy(b, f, sizeof b);
            return std::size_t(b[0]) * 73856093u ^ std::size_t(b[1]) * 19349663u ^ std::size_t(b[2]) * 83492791u;
        }
    };
    std::unordered_map<openvdb::Vec3f, std::uint32_t, Hash> id;
    std::vector<std::uint32_t> remap(in.points.size());
    Mesh out;
    for (std::size_t i = 0; i < in.points.size(); ++i) {
        const openvdb::Vec3f p = in.points[i] + openvdb::Vec3f(0.0f);  // -0 == +0
        auto [it, fresh] = id.emplace(p, std::uint32_t(out.points.size()));
        if (fresh) out.points.push_back(p);
        remap[i] = it->second;
    }
    for (const auto& t : in.triangles) {
        const openvdb::Vec3I r(remap[t[0]], remap[t[1]], remap[t[2]]);
        if (r[0] == r[1] || r[1] == r[2] || r[0] == r[2]) continue;
        out.triangles.push_back(r);
    }
    return out;
}

}  // namespace

namespace {
/// @brief Our own PLY reader (ascii, binary little and big endian). It replaced assimp's PLY
/// importer, whose error paths crashed under fuzzing (a double fclose, out-of-range face indices
/// read in its triangulation, a loop on a header without its end). Every value is read as the
/// header describes it; the data must all be there, list lengths are bounded, and every face
/// index names an existing vertex. Vertices are the `x`, `y`, `z` properties of `vertex`;
/// polygons of `face` (`vertex_indices` or `vertex_index`) are split into fans.
Mesh readPlyBody(const std::string& path, const std::string& header) {
    struct Property {
        std::string name;
        int size = 0;          ///< bytes of the scalar, or of a list's items
        bool isFloat = false;
        int countSize = 0;     ///< > 0 for a list: bytes of its length
    };
    struct Element {
        std::string name;
        std::uint64_t count = 0;
        std::vector<Property> properties;
    };
    const auto typeSize = [&](const std::string& t, bool& isFloat) {
        isFloat = t == "float" || t == "float32" || t == "double" || t == "float64";
        if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
        if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
        if (t == "int" || t == "uint" || t == "int32" || t == "uint32" || t == "float" || t == "float32") return 4;
        if (t == "double" || t == "float64") return 8;
        throw InvalidInput(path + ": PLY property type '" + t + "' is unknown");
    };
    std::istringstream lines(header);
    std::string line, format;
    std::vector<Element> elements;
    while (std::getline(lines, line)) {
        std::istringstream words(line);
        std::string key;
        words >> key;
        if (key == "format") {
            words >> format;
        } else if (key == "element") {
            Element e;
            long double count = -1;
            if (!(words >> e.name >> count) || count < 0 || count > 1e9)
                throw InvalidInput(path + ": PLY element line '" + line + "' needs a name and a count up to 10^9");
            e.count = std::uint64_t(count);
            elements.push_back(e);
        } else if (key == "property") {
            if (elements.empty()) throw InvalidInput(path + ": PLY property before any element");
            Property prop;
            std::string type;
            words >> type;
            if (type == "list") {
                std::string countType, itemType;
                words >> countType >> itemType >> prop.name;
                bool ignored = false;
                prop.countSize = typeSize(countType, ignored);
                if (ignored) throw InvalidInput(path + ": PLY list length type must be an integer");
                prop.size = typeSize(itemType, prop.isFloat);
            } else {
                words >> prop.name;
                prop.size = typeSize(type, prop.isFloat);
            }
            elements.back().properties.push_back(prop);
        }
    }
    if (format != "ascii" && format != "binary_little_endian" && format != "binary_big_endian")
        throw InvalidInput(path + ": PLY format '" + format + "' is unknown");
    std::uint64_t vertices = 0;
    for (const auto& e : elements)
        if (e.name == "vertex") {
            vertices = e.count;
            for (const char* axis : {"x", "y", "z"})
                if (std::none_of(e.properties.begin(), e.properties.end(),
                                 [&](const Property& p) { return p.countSize == 0 && p.name == axis; }))
                    throw InvalidInput(path + ": PLY element 'vertex' has no scalar property '" + axis + "'");
        }

    std::ifstream in(path, std::ios::binary);
    std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::size_t pos = header.size();  // the 'end_header' line starts here
    pos = data.find('\n', pos);
    if (pos == std::string::npos) throw InvalidInput(path + ": PLY file ends in its header");
    ++pos;
    const bool ascii = format == "ascii";
    const bool swap = format == "binary_big_endian";
    const auto truncated = [&](const Element& e) {
        return InvalidInput(path + ": PLY data ends inside element '" + e.name + "' (truncated, or the header's counts are wrong)");
    };
    // One value: integer (for list lengths and indices) or any number.
    const auto readValue = [&](const Element& e, int size, bool isFloat, long double& value) {
        if (ascii) {
            while (pos < data.size() && std::isspace(static_cast<unsigned char>(data[pos]))) ++pos;
            const std::size_t start = pos;
            while (pos < data.size() && !std::isspace(static_cast<unsigned char>(data[pos]))) ++pos;
            if (start == pos) throw truncated(e);
            const std::string token = data.substr(start, pos - start);
            char* endp = nullptr;
            value = std::strtold(token.c_str(), &endp);
            if (endp != token.c_str() + token.size())
                throw InvalidInput(path + ": PLY element '" + e.name + "' has '" + token + "' where a number belongs");
            return;
        }
        if (pos + std::size_t(size) > data.size()) throw truncated(e);
        unsigned char b[8];
        for (int i = 0; i < size; ++i) b[i] = static_cast<unsigned char>(data[pos + std::size_t(swap ? size - 1 - i : i)]);
        pos += std::size_t(size);
        if (isFloat) {
            if (size == 4) {
                float f;
                std::memcpy(&f, b, 4);
                value = f;
            } else {
                double d;
                std::memcpy(&d, b, 8);
                value = d;
            }
        } else {
            std::uint64_t u = 0;
            std::memcpy(&u, b, std::size_t(size));
            value = (long double)u;  // signedness does not matter for the checks below (huge = bad)
            if (size < 8 && (u >> (8 * size - 1)) & 1u) value = (long double)u - std::ldexp(1.0L, 8 * size);  // as signed
        }
    };
    Mesh mesh;
    std::vector<std::uint32_t> polygon;
    for (const auto& e : elements) {
        const bool faces = e.name == "face";
        const bool isVertex = e.name == "vertex";
        for (std::uint64_t n = 0; n < e.count; ++n) {
            if (!ascii && pos >= data.size() && !e.properties.empty()) throw truncated(e);
            openvdb::Vec3f point(0.0f);
            for (const auto& prop : e.properties) {
                long double v = 0;
                if (prop.countSize == 0) {
                    readValue(e, prop.size, prop.isFloat, v);
                    if (isVertex && prop.name.size() == 1 && prop.name[0] >= 'x' && prop.name[0] <= 'z')
                        point[prop.name[0] - 'x'] = float(v);
                    continue;
                }
                readValue(e, prop.countSize, false, v);
                if (v < 0 || v > 1024)
                    throw InvalidInput(path + ": PLY element '" + e.name + "' " + std::to_string(n) + " has a list of " +
                                       formatNumber(double(v)) + " values (expected 0 … 1024)");
                const int items = int(v);
                const bool indices = faces && (prop.name == "vertex_indices" || prop.name == "vertex_index");
                polygon.clear();
                for (int i = 0; i < items; ++i) {
                    readValue(e, prop.size, prop.isFloat, v);
                    if (!indices) continue;
                    if (v < 0 || v >= (long double)vertices || v != std::floor(v))
                        throw InvalidInput(path + ": PLY face " + std::to_string(n) + " refers to vertex " +
                                           formatNumber(double(v)) + ", but the file has " + std::to_string(vertices) +
                                           " vertices");
                    polygon.push_back(std::uint32_t(v));
                }
                for (std::size_t i = 2; i < polygon.size(); ++i)  // a fan; points and lines give none
                    mesh.triangles.emplace_back(polygon[0], polygon[i - 1], polygon[i]);
            }
            if (isVertex) mesh.points.push_back(point);
        }
    }
    return mesh;
}

/// A PLY header must be printable text from "ply" to an "end_header" line within 64 KiB.
Mesh readPly(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::string head(65536, '\0');
    in.read(&head[0], std::streamsize(head.size()));
    head.resize(std::size_t(in.gcount()));
    if (head.compare(0, 3, "ply") != 0) throw InvalidInput(path + ": not a PLY file (no 'ply' magic)");
    // `end_header` as a line of its own.
    std::size_t end = std::string::npos;
    for (std::size_t at = head.find("\nend_header"); at != std::string::npos; at = head.find("\nend_header", at + 1)) {
        const std::size_t after = at + 11;
        if (after == head.size() || head[after] == '\n' || head[after] == '\r') {
            end = at + 1;
            break;
        }
    }
    if (end == std::string::npos) throw InvalidInput(path + ": PLY header without an 'end_header' line in its first 64 KiB");
    for (std::size_t i = 0; i < end; ++i) {
        const auto c = static_cast<unsigned char>(head[i]);
        if ((c < 0x20 && c != '\n' && c != '\r' && c != '\t') || c >= 0x7f)
            throw InvalidInput(path + ": the PLY header holds a non-text byte at offset " + std::to_string(i));
    }
    return readPlyBody(path, head.substr(0, end));
}
}  // namespace

Mesh readMesh(const std::string& path) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) throw IoError(path, "no such file");
    const MeshFormat format = meshFormatFromPath(path);
    Mesh raw;
    if (format == MeshFormat::ThreeMf) {
        raw = read3mf(path);
    } else if (format == MeshFormat::Ply) {
        raw = readPly(path);
    } else {
        Assimp::Importer importer;
        const aiScene* scene = importer.ReadFile(path, aiProcess_Triangulate | aiProcess_SortByPType);
        if (!scene || !scene->mRootNode)
            throw IoError(path, std::string("not a readable mesh: ") + importer.GetErrorString());
        for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
            const aiMesh* mesh = scene->mMeshes[m];
            const std::uint32_t base = std::uint32_t(raw.points.size());
            for (unsigned v = 0; v < mesh->mNumVertices; ++v)
                raw.points.emplace_back(mesh->mVertices[v].x, mesh->mVertices[v].y, mesh->mVertices[v].z);
            for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
                const aiFace& face = mesh->mFaces[f];
                if (face.mNumIndices != 3) continue;  // points and lines
                for (int k = 0; k < 3; ++k)
                    if (face.mIndices[k] >= mesh->mNumVertices)
                        throw InvalidInput(path + ": a face refers to a missing vertex");
                raw.triangles.emplace_back(base + face.mIndices[0], base + face.mIndices[1], base + face.mIndices[2]);
            }
        }
    }
    for (const auto& p : raw.points)
        if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
            throw InvalidInput(path + ": the mesh has a non-finite vertex coordinate");
    Mesh welded = weld(raw);
    if (welded.triangles.empty()) throw InvalidInput(path + ": the file holds no triangles");
    return welded;
}

void writeMesh(const std::string& path, const Mesh& mesh, bool overwrite, MeshSpace space) {
    writeMesh(path, meshFormatFromPath(path), mesh, overwrite, space);
}

void writeMesh(const std::string& path, MeshFormat format, const Mesh& mesh, bool overwrite, MeshSpace space,
               const MeshMetadata& meta) {
    StagedOutput staged(path, StagedOutput::Kind::File, overwrite);
    if (format == MeshFormat::ThreeMf) {
        write3mf(staged.tempPath(), path, mesh, meta);
        staged.commit();
        return;
    }
    {
        std::ofstream out(staged.tempPath(), std::ios::binary);
        if (!out) throw IoError(path, "cannot open for writing");
        switch (format) {
            case MeshFormat::Stl: writeStl(out, mesh, space); break;
            case MeshFormat::Ply: writePly(out, mesh, space, meta); break;
            case MeshFormat::Obj: writeObj(out, mesh, space, meta); break;
            case MeshFormat::ThreeMf: break;  // above
        }
        out.flush();
        if (!out) throw IoError(path, "write failed (disk full?)");
    }
    staged.commit();
}

}  // namespace engine
