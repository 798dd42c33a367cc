// SPDX-License-Identifier: Apache-2.0
#include "engine/io/vdb_io.h"

#include "engine/core/allocation_cap.h"
#include "engine/core/atomic_output.h"
#include "engine/core/errors.h"

#include <openvdb/io/File.h>

#include <cctype>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <ios>
#include <iterator>

namespace engine {

namespace {
/// OpenVDB stamps every file with a random UUID (36 ASCII characters in the header). Replace it
/// with one derived from the rest of the file, so equal grids give byte-identical files.
void makeUuidDeterministic(const std::string& path) {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    std::string head(128, '\0');
    f.read(&head[0], std::streamsize(head.size()));
    head.resize(std::size_t(f.gcount()));
    const auto isUuid = [&](std::size_t at) {
        if (at + 36 > head.size()) return false;
        for (std::size_t i = 0; i < 36; ++i) {
            const char c = head[at + i];
            const bool dash = i == 8 || i == 13 || i == 18 || i == 23;
            if (dash ? c != '-' : !std::isxdigit(static_cast<unsigned char>(c))) return false;
        }
        return true;
    };
    std::size_t at = 0;
    while (at + 36 <= head.size() && !isUuid(at)) ++at;
    if (at + 36 > head.size()) return;  // not found: leave the file as OpenVDB wrote it
    f.clear();
    f.seekg(0);
    std::string all{std::istreambuf_iterator<char>(f), {}};
    std::uint64_t h1 = 0xcbf29ce484222325ull, h2 = 0x9e3779b97f4a7c15ull;
    for (std::size_t i = 0; i < all.size(); ++i) {
        if (i >= at && i < at + 36) continue;
        const auto b = static_cast<unsigned char>(all[i]);
        h1 = (h1 ^ b) * 0x100000001b3ull;
        h2 = (h2 ^ b) * 0x100000001b3ull + 0x632be59bd9b4e019ull;
    }
    char uuid[40];
    std::snprintf(uuid, sizeof uuid, "%08x-%04x-5%03x-%04x-%012llx", unsigned(h1 >> 32), unsigned((h1 >> 16) & 0xffff),
                  unsigned(h1 & 0xfff), unsigned(0x8000 | (h2 >> 50)), (unsigned long long)(h2 & 0xffffffffffffull));
    f.clear();
    f.seekp(std::streamoff(at));
    f.write(uuid, 36);
}
}  // namespace

void writeVdb(const std::string& path, const openvdb::GridCPtrVec& grids, bool overwrite) {
    StagedOutput staged(path, StagedOutput::Kind::File, overwrite);
    try {
        openvdb::io::File file(staged.tempPath());
        unsigned compression = openvdb::io::COMPRESS_ACTIVE_MASK;
        if (openvdb::io::Archive::hasBloscCompression())
            compression |= openvdb::io::COMPRESS_BLOSC;
        else
            compression |= openvdb::io::COMPRESS_ZIP;
        file.setCompression(compression);
        file.write(grids);
        file.close();
        makeUuidDeterministic(staged.tempPath());
    } catch (const openvdb::Exception& e) {
        throw IoError(path, std::string("cannot write .vdb: ") + e.what());
    }
    staged.commit();
}

void guardedVdbRead(const std::string& path, const std::string& what, const std::function<void()>& read) {
    std::error_code ec;
    const std::uintmax_t size = std::filesystem::file_size(path, ec);
    const std::size_t bytes = ec ? 0 : std::size_t(size);
    AllocationCap cap = AllocationCap::forFileOfSize(bytes);
    try {
        read();
    } catch (const openvdb::Exception& e) {
        throw IoError(path, what + ": " + e.what());
    } catch (const std::ios_base::failure& e) {
        throw IoError(path, what + ": " + e.what());
    } catch (const std::bad_alloc&) {
        if (!cap.tripped()) throw;
        // A damaged size field (a string length, a compressed block size, a node count; found by
        // fuzz_vdb): the file asks for far more than its own size can fill.
        throw IoError(path, what + ": damaged file: it asks for " +
                                formatNumber(double(cap.refusedRequest()) / double(1 << 20)) +
                                " MiB at once, more than a .vdb of " + std::to_string(bytes) + " bytes can need");
    }
}

openvdb::GridPtrVec readVdb(const std::string& path) {
    openvdb::GridPtrVec grids;
    guardedVdbRead(path, "cannot read .vdb", [&] {
        openvdb::io::File file(path);
        file.open(false);
        grids = *file.getGrids();
        file.close();
    });
    return grids;
}

}  // namespace engine
