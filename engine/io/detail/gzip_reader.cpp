// SPDX-License-Identifier: Apache-2.0
#include "engine/io/detail/gzip_reader.h"

#include "engine/core/errors.h"

#include <isa-l/igzip_lib.h>

#include <cstring>

namespace engine::detail {

GzipReader::GzipReader(const std::string& path)
    : mPath(path), mState(std::make_unique<inflate_state>()), mIn(std::size_t(1) << 20) {
    mFile = std::fopen(path.c_str(), "rb");
    if (!mFile) throw IoError(path, "cannot open the compressed voxel data");
    isal_inflate_init(mState.get());
    mState->crc_flag = ISAL_GZIP;
    mState->avail_in = 0;
}

GzipReader::~GzipReader() {
    if (mFile) std::fclose(mFile);
}

bool GzipReader::refill() {
    if (mEof) return false;
    const std::size_t got = std::fread(mIn.data(), 1, mIn.size(), mFile);
    if (got < mIn.size()) {
        if (std::ferror(mFile)) throw IoError(mPath, "read error in the compressed voxel data");
        mEof = true;
    }
    mState->next_in = mIn.data();
    mState->avail_in = std::uint32_t(got);
    return got > 0;
}

std::size_t GzipReader::read(void* dst, std::size_t n) {
    auto* out = static_cast<unsigned char*>(dst);
    std::size_t produced = 0;
    while (produced < n && !mDone) {
        if (mState->block_state == ISAL_BLOCK_FINISH) {
            // End of a member: another may follow (concatenated gzip); anything else after it
            // is ignored, as zlib's gzread does.
            if (mState->avail_in < 2) {
                if (mState->avail_in == 1) {  // keep the one byte in front of the next block
                    mIn[0] = *mState->next_in;
                    const std::size_t got = mEof ? 0 : std::fread(mIn.data() + 1, 1, mIn.size() - 1, mFile);
                    if (got < mIn.size() - 1) mEof = true;
                    mState->next_in = mIn.data();
                    mState->avail_in = std::uint32_t(got + 1);
                } else if (!refill()) {
                    mDone = true;
                    break;
                }
            }
            if (mState->avail_in < 2 || mState->next_in[0] != 0x1f || mState->next_in[1] != 0x8b) {
                mDone = true;
                break;
            }
            std::uint8_t* next = mState->next_in;
            const std::uint32_t avail = mState->avail_in;
            isal_inflate_reset(mState.get());
            mState->crc_flag = ISAL_GZIP;
            mState->next_in = next;
            mState->avail_in = avail;
        }
        if (mState->avail_in == 0 && !refill()) {
            // The input ended inside a member: truncated. The caller reports the missing slices.
            mDone = true;
            break;
        }
        const std::size_t want = n - produced;
        mState->next_out = out + produced;
        mState->avail_out = std::uint32_t(want > (std::size_t(1) << 30) ? (std::size_t(1) << 30) : want);
        const std::uint32_t before = mState->avail_out, inBefore = mState->avail_in;
        const int ret = isal_inflate(mState.get());
        produced += before - mState->avail_out;
        if (ret == ISAL_NEED_DICT || (ret >= 0 && mState->avail_out == before && mState->avail_in == inBefore &&
                                      mState->block_state != ISAL_BLOCK_FINISH && mState->avail_in > 0))
            throw IoError(mPath, "compressed voxel data: corrupt deflate data (no progress)");
        if (ret < 0) {
            const char* what = ret == ISAL_INCORRECT_CHECKSUM ? "its CRC-32 does not match (corrupt data)"
                               : ret == ISAL_INVALID_WRAPPER || ret == ISAL_UNSUPPORTED_METHOD
                                   ? "not a gzip stream (bad header)"
                                   : "corrupt deflate data";
            throw IoError(mPath, std::string("compressed voxel data: ") + what);
        }
    }
    return produced;
}

bool GzipReader::skip(std::size_t n) {
    std::vector<unsigned char> sink(std::size_t(1) << 16);
    while (n > 0) {
        const std::size_t step = n < sink.size() ? n : sink.size();
        if (read(sink.data(), step) != step) return false;
        n -= step;
    }
    return true;
}

}  // namespace engine::detail
