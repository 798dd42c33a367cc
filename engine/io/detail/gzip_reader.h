// SPDX-License-Identifier: Apache-2.0
#pragma once
/// @file gzip_reader.h
/// @brief Streaming gzip decompression through Intel's ISA-L (`isal_inflate`, Debian
/// `libisal-dev`), about three times as fast as zlib's inflate: `.nii.gz` volumes of a full body
/// are 1 GiB and more once inflated, and zlib alone took most of their load time. Header and
/// CRC-32/size trailer are checked (ISAL_GZIP); concatenated members are read one after another.
#include <cstddef>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

struct inflate_state;

namespace engine::detail {

class GzipReader {
public:
    /// @throw IoError if the file cannot be opened.
    explicit GzipReader(const std::string& path);
    ~GzipReader();
    GzipReader(const GzipReader&) = delete;
    GzipReader& operator=(const GzipReader&) = delete;

    /// Up to `n` bytes of the inflated stream into `dst`; fewer only at its end.
    /// @throw IoError on damaged data (naming the file).
    std::size_t read(void* dst, std::size_t n);
    /// Skip `n` inflated bytes; false if the stream ends first.
    bool skip(std::size_t n);

private:
    bool refill();
    std::string mPath;
    std::FILE* mFile = nullptr;
    std::unique_ptr<inflate_state> mState;
    std::vector<unsigned char> mIn;
    bool mEof = false;
    bool mDone = false;
};

}  // namespace engine::detail
