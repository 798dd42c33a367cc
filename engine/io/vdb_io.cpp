// SPDX-License-Identifier: Apache-2.0
#include "engine/io/vdb_io.h"

#include "engine/core/atomic_output.h"
#include "engine/core/errors.h"

#include <openvdb/io/File.h>

namespace engine {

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
    } catch (const openvdb::Exception& e) {
        throw IoError(path, std::string("cannot write .vdb: ") + e.what());
    }
    staged.commit();
}

openvdb::GridPtrVec readVdb(const std::string& path) {
    try {
        openvdb::io::File file(path);
        file.open(false);
        auto grids = file.getGrids();
        file.close();
        return *grids;
    } catch (const openvdb::Exception& e) {
        throw IoError(path, std::string("cannot read .vdb: ") + e.what());
    }
}

}  // namespace engine
