// SPDX-License-Identifier: Apache-2.0
// MetaImage (.mha with LOCAL data, .mhd with a detached data file): our own strict reader, in
// place of ITK's MetaIO, which copies names and values into fixed buffers and corrupted its heap
// under fuzz_metaimage. The header is `Key = Value` lines up to ElementDataFile; raw data is read
// in slabs of slices, zlib (or gzip) data is inflated slice by slice. MetaImage geometry is LPS,
// as ours. Writing .mha stays with ITK (itk_io.cpp).
#include "engine/core/errors.h"
#include "engine/io/detail/readers.h"

#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string_view>
#include <vector>

namespace fs = std::filesystem;

namespace engine::detail {

namespace {

constexpr std::size_t kHeaderLimit = 65536;   ///< the header must end within this many bytes
constexpr std::size_t kLineLimit = 4096;      ///< characters per header line
constexpr std::int64_t kMaxDim = 2147483647;  ///< voxels per axis (OpenVDB coordinates are int32)
constexpr std::uint64_t kMaxDataBytes = std::uint64_t(1) << 62;
constexpr std::int64_t kSlabSlices = 16;                     ///< raw data: slices per read …
constexpr std::uint64_t kSlabBytes = std::uint64_t(32) << 20;  ///< … and at most this many bytes
constexpr std::size_t kInflateChunk = std::size_t(1) << 16;  ///< compressed bytes per file read
/// deflate compresses by at most 1032:1, so fewer compressed bytes cannot hold the volume.
constexpr std::uint64_t kMaxDeflateRatio = 1032;
constexpr bool kHostIsMsb = __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__;

/// A known header field as the file spells it.
struct Field {
    std::string key;    ///< e.g. "Position" for the origin
    std::string value;  ///< without surrounding blanks
    int line = 0;
};

/// The header's fields, before they are interpreted.
struct RawHeader {
    std::map<std::string, Field> fields;  ///< known fields, by canonical name
    Field dataFile;                       ///< ElementDataFile, the last field
    std::uint64_t dataOffset = 0;         ///< first byte after the ElementDataFile line
    bool headerLineAfterLocal = false;    ///< LOCAL data that starts like another `Key =` line
};

/// Canonical name of a field we interpret (synonyms as MetaIO reads them); nullptr for fields
/// that are accepted and ignored (AnatomicalOrientation, CenterOfRotation, Comment, any other).
/// Keys are case-sensitive, as in MetaIO.
const char* canonicalKey(std::string_view key) {
    static const std::map<std::string_view, const char*> names = {
        {"ObjectType", "ObjectType"},
        {"NDims", "NDims"},
        {"DimSize", "DimSize"},
        {"ElementSpacing", "ElementSpacing"},
        {"ElementSize", "ElementSize"},
        {"Offset", "Offset"},
        {"Position", "Offset"},
        {"Origin", "Offset"},
        {"TransformMatrix", "TransformMatrix"},
        {"Rotation", "TransformMatrix"},
        {"Orientation", "TransformMatrix"},
        {"ElementType", "ElementType"},
        {"ElementNumberOfChannels", "ElementNumberOfChannels"},
        {"ElementByteOrderMSB", "ElementByteOrderMSB"},
        {"BinaryDataByteOrderMSB", "ElementByteOrderMSB"},
        {"BinaryData", "BinaryData"},
        {"CompressedData", "CompressedData"},
        {"CompressedDataSize", "CompressedDataSize"},
        {"HeaderSize", "HeaderSize"},
    };
    const auto it = names.find(key);
    return it == names.end() ? nullptr : it->second;
}

/// Our type name for a MetaImage ElementType; nullptr if not a supported scalar type.
const char* storedTypeOf(const std::string& elementType) {
    static const std::map<std::string, const char*> types = {
        {"MET_UCHAR", "uint8"}, {"MET_CHAR", "int8"},   {"MET_USHORT", "uint16"}, {"MET_SHORT", "int16"},
        {"MET_UINT", "uint32"}, {"MET_INT", "int32"},   {"MET_FLOAT", "float32"}, {"MET_DOUBLE", "float64"},
    };
    const auto it = types.find(elementType);
    return it == types.end() ? nullptr : it->second;
}

bool isBlank(char c) { return c == ' ' || c == '\t'; }

std::string_view trim(std::string_view s) {
    while (!s.empty() && isBlank(s.front())) s.remove_prefix(1);
    while (!s.empty() && isBlank(s.back())) s.remove_suffix(1);
    return s;
}

std::vector<std::string_view> tokens(std::string_view s) {
    std::vector<std::string_view> out;
    std::size_t i = 0;
    while (i < s.size()) {
        while (i < s.size() && isBlank(s[i])) ++i;
        std::size_t j = i;
        while (j < s.size() && !isBlank(s[j])) ++j;
        if (j > i) out.push_back(s.substr(i, j - i));
        i = j;
    }
    return out;
}

std::string upper(std::string_view s) {
    std::string u(s);
    for (char& c : u) c = char(std::toupper(static_cast<unsigned char>(c)));
    return u;
}

/// A value for a message: quoted, cut to a readable length.
std::string quote(std::string_view v) {
    constexpr std::size_t kShown = 60;
    return "'" + std::string(v.substr(0, kShown)) + (v.size() > kShown ? "…'" : "'");
}

bool parseDouble(std::string_view t, double& out) {
    if (!t.empty() && t.front() == '+') t.remove_prefix(1);
    const auto r = std::from_chars(t.data(), t.data() + t.size(), out);
    return !t.empty() && r.ec == std::errc() && r.ptr == t.data() + t.size();
}

bool parseInt(std::string_view t, long long& out) {
    if (!t.empty() && t.front() == '+') t.remove_prefix(1);
    const auto r = std::from_chars(t.data(), t.data() + t.size(), out);
    return !t.empty() && r.ec == std::errc() && r.ptr == t.data() + t.size();
}

/// A field name as MetaIO writes them: letters, digits and '_'.
bool isFieldName(std::string_view key) {
    if (key.empty()) return false;
    for (char c : key)
        if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_')) return false;
    return true;
}

/// Does `rest` (the bytes after ElementDataFile = LOCAL) begin like another header line?
bool looksLikeHeaderLine(std::string_view rest) {
    const std::size_t eq = rest.substr(0, kLineLimit).find('=');
    return eq != std::string_view::npos && isFieldName(trim(rest.substr(0, eq)));
}

/// @brief Read and check the header lines up to and including ElementDataFile.
/// @throw InvalidInput naming the line: over-long lines, control characters, lines that are not
/// `Key = Value`, contradicting repeats of a field, fields after a detached ElementDataFile, and
/// no ElementDataFile within the first 64 KiB.
RawHeader readRawHeader(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw IoError(path, "cannot open");
    std::string head(kHeaderLimit, '\0');
    in.read(&head[0], std::streamsize(head.size()));
    head.resize(std::size_t(in.gcount()));
    const bool wholeFile = head.size() < kHeaderLimit || in.peek() == std::ifstream::traits_type::eof();

    const auto lineError = [&](int n, const std::string& what) {
        return InvalidInput(path + ": MetaImage header line " + std::to_string(n) + " " + what);
    };
    RawHeader h;
    std::size_t pos = 0;
    for (int n = 1; pos < head.size(); ++n) {
        std::size_t eol = head.find('\n', pos);
        std::size_t next = eol + 1;
        if (eol == std::string::npos) {
            if (!wholeFile && head.size() - pos <= kLineLimit) break;  // the line goes on past 64 KiB
            eol = next = head.size();
        }
        if (eol - pos > kLineLimit)
            throw lineError(n, "is longer than " + std::to_string(kLineLimit) + " characters");
        std::string_view line(head.data() + pos, eol - pos);
        pos = next;
        if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
        for (char c : line) {
            const auto u = static_cast<unsigned char>(c);
            if ((u < 0x20 && c != '\t') || u == 0x7f) {
                std::ostringstream msg;
                msg << "holds control characters (byte 0x" << std::hex << int(u)
                    << "); a MetaImage header is text";
                throw lineError(n, msg.str());
            }
        }
        if (trim(line).empty()) continue;
        const std::size_t eq = line.find('=');
        if (eq == std::string_view::npos) throw lineError(n, "is not 'Key = Value': " + quote(line));
        const std::string_view key = trim(line.substr(0, eq));
        const std::string_view value = trim(line.substr(eq + 1));
        if (!isFieldName(key)) throw lineError(n, "has " + quote(key) + ", which is not a field name");

        if (key == "ElementDataFile") {
            h.dataFile = Field{std::string(key), std::string(value), n};
            h.dataOffset = next;
            if (upper(value) == "LOCAL") {
                h.headerLineAfterLocal = looksLikeHeaderLine(std::string_view(head).substr(pos));
                return h;
            }
            const std::vector<std::string_view> words = tokens(value);
            if (!words.empty() && upper(words[0]) == "LIST") return h;  // file names follow; refused later
            // A detached data file: nothing may follow the header's last field.
            for (int m = n + 1; pos < head.size(); ++m) {
                std::size_t end = head.find('\n', pos);
                if (end == std::string::npos) end = head.size();
                const std::string_view after = trim(std::string_view(head).substr(pos, end - pos));
                if (!after.empty() && after != "\r")
                    throw lineError(m, quote(after) + " follows ElementDataFile, which must be the header's last field");
                pos = end + 1;
            }
            return h;
        }
        const char* canonical = canonicalKey(key);
        if (!canonical) continue;  // AnatomicalOrientation, CenterOfRotation, any other: ignored
        const auto [it, fresh] = h.fields.try_emplace(canonical, Field{std::string(key), std::string(value), n});
        if (!fresh && it->second.value != value)
            throw lineError(n, "gives " + std::string(key) + " = " + quote(value) + ", but line " +
                                   std::to_string(it->second.line) + " gave " + it->second.key + " = " +
                                   quote(it->second.value));
    }
    throw InvalidInput(path + ": not a MetaImage header (no ElementDataFile line in its first 64 KiB)");
}

void swapBytes(unsigned char* p, std::size_t count, std::size_t width) {
    if (width < 2) return;
    for (std::size_t v = 0; v < count; ++v, p += width) std::reverse(p, p + width);
}

class MetaImageSliceSource final : public SliceSource {
public:
    explicit MetaImageSliceSource(const std::string& path) {
        mHeader.path = path;
        mHeader.format = CtFormat::MetaImage;
        mHeader.orientationSource = "TransformMatrix";
        std::error_code ec;
        if (!fs::exists(path, ec)) throw IoError(path, "no such file");
        const RawHeader raw = readRawHeader(path);
        interpretHeader(raw);
        locateData(raw);
    }
    ~MetaImageSliceSource() override {
        if (mZActive) inflateEnd(&mZ);
    }
    MetaImageSliceSource(const MetaImageSliceSource&) = delete;
    MetaImageSliceSource& operator=(const MetaImageSliceSource&) = delete;

    const CtHeader& header() const override { return mHeader; }

    void readSlice(std::int64_t k, float* out) override {
        const auto& d = mHeader.geometry.dims;
        if (k < 0 || k >= d[2])
            throw InternalError(mHeader.path + ": slice " + std::to_string(k) + " requested of " +
                                std::to_string(d[2]));
        const unsigned char* p = mCompressed ? inflatedSlice(k) : rawSlice(k);
        std::ostringstream where;
        where << mHeader.path << " slice " << k;
        storedToHu(p, mHeader.storedType, d[0] * d[1], 1.0, 0.0, out, where.str());
    }

private:
    [[noreturn]] void bad(const std::string& what) const { throw InvalidInput(mHeader.path + ": " + what); }

    const Field* find(const RawHeader& raw, const char* name) const {
        const auto it = raw.fields.find(name);
        return it == raw.fields.end() ? nullptr : &it->second;
    }

    const Field& require(const RawHeader& raw, const char* name) const {
        if (const Field* f = find(raw, name)) return *f;
        bad(std::string("MetaImage header has no ") + name + " field (required)" +
            (raw.headerLineAfterLocal ? "; ElementDataFile = LOCAL must be the header's last field, the "
                                        "lines after it are read as voxel data"
                                      : ""));
    }

    bool flag(const Field* f, bool fallback) const {
        if (!f) return fallback;
        const std::string v = upper(f->value);
        if (v == "TRUE") return true;
        if (v == "FALSE") return false;
        bad(f->key + " must be True or False, got " + quote(f->value));
    }

    /// Exactly `count` finite numbers.
    std::vector<double> numbers(const Field& f, std::size_t count, int nd) const {
        const std::vector<std::string_view> t = tokens(f.value);
        if (t.size() != count)
            bad(f.key + " must have " + std::to_string(count) + " values (NDims = " + std::to_string(nd) +
                "), got " + quote(f.value));
        std::vector<double> v(count);
        for (std::size_t i = 0; i < count; ++i) {
            if (!parseDouble(t[i], v[i])) bad(f.key + " must be numbers, got " + quote(f.value));
            if (!std::isfinite(v[i])) bad(f.key + " must be finite numbers, got " + quote(f.value));
        }
        return v;
    }

    long long integer(const Field& f) const {
        long long v = 0;
        if (!parseInt(trim(f.value), v)) bad(f.key + " must be a whole number, got " + quote(f.value));
        return v;
    }

    void interpretHeader(const RawHeader& raw) {
        if (const Field* f = find(raw, "ObjectType"); f && upper(f->value) != "IMAGE")
            bad("ObjectType is " + quote(f->value) + "; expected Image (a MetaImage volume)");
        const Field& ndField = require(raw, "NDims");
        long long ndValue = 0;
        if (!parseInt(ndField.value, ndValue) || ndValue < 2 || ndValue > 3)
            bad("NDims must be 2 or 3 (a CT volume), got " + quote(ndField.value));
        const int nd = int(ndValue);
        const Field& dimField = require(raw, "DimSize");
        const Field& typeField = require(raw, "ElementType");

        VolumeGeometry& g = mHeader.geometry;
        const std::vector<std::string_view> dimTokens = tokens(dimField.value);
        if (dimTokens.size() != std::size_t(nd))
            bad("DimSize must have " + std::to_string(nd) + " values (NDims = " + std::to_string(nd) +
                "), got " + quote(dimField.value));
        for (int a = 0; a < 3; ++a) {
            long long n = 1;
            if (a < nd) {
                if (!parseInt(dimTokens[std::size_t(a)], n) || n < 1)
                    bad("DimSize must be positive whole numbers, got " + quote(dimField.value));
                if (n > kMaxDim)
                    bad("DimSize " + quote(dimField.value) + " is absurd (more than 2^31 - 1 voxels along an axis)");
            }
            g.dims[a] = n;
        }

        const char* type = storedTypeOf(typeField.value);
        if (!type)
            bad("ElementType " + quote(typeField.value) +
                " is not supported (expected MET_UCHAR, MET_CHAR, MET_USHORT, MET_SHORT, MET_UINT, "
                "MET_INT, MET_FLOAT or MET_DOUBLE)");
        mHeader.storedType = type;
        mElementBytes = std::size_t(storedTypeSize(type));
        if (const Field* f = find(raw, "ElementNumberOfChannels"); f && integer(*f) != 1)
            bad("has " + f->value + " components per voxel (ElementNumberOfChannels); expected scalar CT values");
        std::uint64_t bytes = mElementBytes;
        for (int a = 0; a < 3; ++a)
            if (__builtin_mul_overflow(bytes, std::uint64_t(g.dims[a]), &bytes) || bytes > kMaxDataBytes)
                bad("DimSize " + quote(dimField.value) + " describes more than 2^62 bytes of voxel data; "
                    "the header is broken");
        mDataBytes = bytes;
        mSliceBytes = mElementBytes * std::size_t(g.dims[0]) * std::size_t(g.dims[1]);

        const Field* spacing = find(raw, "ElementSpacing");
        if (!spacing) spacing = find(raw, "ElementSize");
        if (spacing) {
            const std::vector<double> s = numbers(*spacing, std::size_t(nd), nd);
            for (int a = 0; a < nd; ++a) g.spacing[a] = s[std::size_t(a)];
        } else {
            mHeader.notes.push_back("no ElementSpacing: 1 mm voxels assumed");
        }
        if (const Field* f = find(raw, "Offset")) {
            const std::vector<double> o = numbers(*f, std::size_t(nd), nd);
            for (int a = 0; a < nd; ++a) g.origin[a] = o[std::size_t(a)];
        }
        g.direction = openvdb::Mat3d::identity();
        if (const Field* f = find(raw, "TransformMatrix")) {
            // Row a of the matrix (as MetaIO writes it, row-major) is the direction of axis a,
            // i.e. our column a: ITK's MetaImageIO reads it so.
            const std::vector<double> m = numbers(*f, std::size_t(nd * nd), nd);
            for (int a = 0; a < nd; ++a)
                for (int r = 0; r < nd; ++r) g.direction(r, a) = m[std::size_t(a * nd + r)];
        } else {
            mHeader.notes.push_back("no TransformMatrix: axes assumed aligned with LPS");
        }
        g.validate(mHeader.path);

        if (!flag(find(raw, "BinaryData"), true))
            bad("BinaryData = False (voxel values as text) is not supported; expected binary data");
        mSwap = flag(find(raw, "ElementByteOrderMSB"), false) != kHostIsMsb && mElementBytes > 1;
        mCompressed = flag(find(raw, "CompressedData"), false);
    }

    /// Find the data file and check that it holds the voxel data the header describes.
    void locateData(const RawHeader& raw) {
        const std::string& name = raw.dataFile.value;
        const std::vector<std::string_view> words = tokens(name);
        if (words.empty()) bad("ElementDataFile is empty; expected LOCAL or the name of the data file");
        const bool local = upper(name) == "LOCAL";
        if (upper(words[0]) == "LIST")
            bad("ElementDataFile = LIST (one file per slice) is not supported; convert the volume to a "
                "single .mha or .mhd + .raw");
        if (name.find('%') != std::string::npos)
            bad("ElementDataFile " + quote(name) +
                " is a printf-style file pattern (one file per slice), which is not supported; convert "
                "the volume to a single .mha or .mhd + .raw");
        long long headerSize = 0;
        if (const Field* f = find(raw, "HeaderSize")) {
            headerSize = integer(*f);
            if (headerSize != 0 && headerSize != -1)
                bad("HeaderSize = " + f->value +
                    " is not supported (expected 0, or -1 for data at the end of a detached data file)");
            if (headerSize == -1 && local)
                bad("HeaderSize = -1 (data at the end of the file) is supported for detached data files only");
        }
        std::uint64_t compressedSize = 0;  // 0: not given, the stream runs to the end of the file
        if (const Field* f = find(raw, "CompressedDataSize"); f && mCompressed) {
            const long long v = integer(*f);
            if (v < 0) bad("CompressedDataSize must not be negative, got " + quote(f->value));
            compressedSize = std::uint64_t(v);
        }

        if (local) {
            mDataPath = mHeader.path;
        } else {
            const fs::path p(name);
            mDataPath = p.is_relative() ? (fs::path(mHeader.path).parent_path() / p).string() : name;
            mOfHeader = " (the ElementDataFile of " + mHeader.path + ")";
        }
        std::error_code ec;
        if (!fs::is_regular_file(mDataPath, ec))
            throw IoError(mDataPath, "cannot open the MetaImage data file" + mOfHeader);
        const std::uint64_t size = fs::file_size(mDataPath, ec);
        if (ec) throw IoError(mDataPath, "cannot open the MetaImage data file" + mOfHeader);

        const std::uint64_t described = mCompressed ? compressedSize : mDataBytes;
        std::uint64_t start = local ? raw.dataOffset : 0;
        if (headerSize == -1) {
            if (mCompressed && compressedSize == 0)
                bad("HeaderSize = -1 with CompressedData = True needs CompressedDataSize");
            start = size >= described ? size - described : 0;
        }
        const std::uint64_t available = size > start ? size - start : 0;
        const std::string where = local ? " bytes after the header" : " bytes";
        if (available < described) {
            std::ostringstream msg;
            msg << "truncated: the header describes " << described << (mCompressed ? " compressed" : "")
                << " bytes of voxel data, the file has " << available << where << mOfHeader;
            throw IoError(mDataPath, msg.str());
        }
        mDataStart = start;
        if (!mCompressed) {
            if (available > described) {
                std::ostringstream note;
                note << mDataPath << " holds " << available - described
                     << " bytes more than the voxel data the header describes (ignored)";
                mHeader.notes.push_back(note.str());
            }
            return;
        }
        mCompressedBytes = compressedSize > 0 ? compressedSize : available;
        if (mDataBytes / kMaxDeflateRatio > mCompressedBytes) {
            std::ostringstream msg;
            msg << "truncated or corrupt: " << mCompressedBytes << " compressed bytes cannot hold the "
                << mDataBytes << " bytes of voxel data the header describes" << mOfHeader;
            throw IoError(mDataPath, msg.str());
        }
    }

    void openData() {
        if (mIn.is_open()) return;
        mIn.open(mDataPath, std::ios::binary);
        if (!mIn) throw IoError(mDataPath, "cannot open the MetaImage data file" + mOfHeader);
    }

    /// Raw data: slice k from the slab in memory, reading the slab that starts at k if needed.
    const unsigned char* rawSlice(std::int64_t k) {
        if (k < mSlabStart || k >= mSlabStart + mSlabCount) {
            openData();
            const std::int64_t nz = mHeader.geometry.dims[2];
            const std::int64_t bySize = std::int64_t(std::max<std::uint64_t>(1, kSlabBytes / mSliceBytes));
            const std::int64_t count = std::min({kSlabSlices, bySize, nz - k});
            const std::size_t bytes = mSliceBytes * std::size_t(count);
            mSlabCount = 0;
            mBuffer.resize(bytes);
            mIn.clear();
            mIn.seekg(std::streamoff(mDataStart + std::uint64_t(k) * mSliceBytes));
            mIn.read(reinterpret_cast<char*>(mBuffer.data()), std::streamsize(bytes));
            const auto got = std::size_t(std::max<std::streamsize>(0, mIn.gcount()));
            if (got != bytes) {
                std::ostringstream msg;
                msg << "truncated: voxel data ends in slice " << k + std::int64_t(got / mSliceBytes) << " of " << nz
                    << mOfHeader;
                throw IoError(mDataPath, msg.str());
            }
            if (mSwap) swapBytes(mBuffer.data(), bytes / mElementBytes, mElementBytes);
            mSlabStart = k;
            mSlabCount = count;
        }
        return mBuffer.data() + std::size_t(k - mSlabStart) * mSliceBytes;
    }

    [[noreturn]] void corrupt(const std::string& what) const {
        throw IoError(mDataPath, "cannot read voxel data (truncated or corrupt): " + what + mOfHeader);
    }

    std::string sliceOf(std::int64_t k) const {
        return "slice " + std::to_string(k) + " of " + std::to_string(mHeader.geometry.dims[2]);
    }

    /// (Re)start inflating at the beginning of the compressed stream.
    void restartInflate() {
        if (mZActive) inflateEnd(&mZ);
        mZActive = false;
        mZ = z_stream{};
        if (inflateInit2(&mZ, 15 + 32) != Z_OK)  // 15 + 32: a zlib or a gzip stream
            throw IoError(mDataPath, "cannot start zlib to decompress the voxel data");
        mZActive = true;
        mZEnded = false;
        openData();
        mIn.clear();
        mIn.seekg(std::streamoff(mDataStart));
        mZInputLeft = mCompressedBytes;
        mZInput.resize(kInflateChunk);
        mNext = 0;
        mCachedSlice = -1;
    }

    /// Give zlib more input; false if there is none left.
    bool refill() {
        if (mZInputLeft == 0) return false;
        const std::size_t want = std::size_t(std::min<std::uint64_t>(mZInput.size(), mZInputLeft));
        mIn.read(reinterpret_cast<char*>(mZInput.data()), std::streamsize(want));
        const auto got = std::size_t(std::max<std::streamsize>(0, mIn.gcount()));
        mZInputLeft = got < want ? 0 : mZInputLeft - got;  // a short read: the file has shrunk
        mZ.next_in = mZInput.data();
        mZ.avail_in = uInt(got);
        return got > 0;
    }

    /// Inflate `n` bytes into `out` (slice k); throws if the stream ends early or is corrupt.
    void inflateInto(unsigned char* out, std::size_t n, std::int64_t k) {
        std::size_t done = 0;
        while (done < n) {
            if (mZEnded) corrupt("the compressed stream ends in " + sliceOf(k));
            if (mZ.avail_in == 0 && !refill()) corrupt("the compressed data ends in " + sliceOf(k));
            const uInt room = uInt(std::min<std::size_t>(n - done, std::size_t(1) << 30));
            mZ.next_out = out + done;
            mZ.avail_out = room;
            const int rc = inflate(&mZ, Z_NO_FLUSH);
            done += room - mZ.avail_out;
            if (rc == Z_STREAM_END) mZEnded = true;
            else if (rc != Z_OK && rc != Z_BUF_ERROR)
                corrupt(std::string("zlib: ") + (mZ.msg ? mZ.msg : "error " + std::to_string(rc)) + " in " + sliceOf(k));
        }
    }

    /// After the last slice: read the stream to its end, which checks zlib's checksum. Output
    /// beyond the volume (none from a MetaIO writer) is ignored, as in uncompressed files.
    void finishStream() {
        unsigned char scratch[4096];
        while (!mZEnded) {
            if (mZ.avail_in == 0 && !refill())
                corrupt("the compressed data ends after the last slice, before the end of its stream (checksum)");
            mZ.next_out = scratch;
            mZ.avail_out = sizeof scratch;
            const int rc = inflate(&mZ, Z_NO_FLUSH);
            if (rc == Z_STREAM_END) mZEnded = true;
            else if (rc != Z_OK && rc != Z_BUF_ERROR)
                corrupt(std::string("zlib: ") + (mZ.msg ? mZ.msg : "error " + std::to_string(rc)) +
                        " after the last slice");
        }
    }

    /// Compressed data: slice k, inflating forwards from the last slice (from the start if k is
    /// behind it).
    const unsigned char* inflatedSlice(std::int64_t k) {
        if (k == mCachedSlice) return mBuffer.data();
        if (!mZActive || k < mNext) restartInflate();
        mBuffer.resize(mSliceBytes);
        mCachedSlice = -1;
        while (mNext <= k) {
            inflateInto(mBuffer.data(), mSliceBytes, mNext);
            ++mNext;
        }
        if (k + 1 == mHeader.geometry.dims[2]) finishStream();
        if (mSwap) swapBytes(mBuffer.data(), mSliceBytes / mElementBytes, mElementBytes);
        mCachedSlice = k;
        return mBuffer.data();
    }

    CtHeader mHeader;
    std::string mDataPath;
    std::string mOfHeader;             ///< " (the ElementDataFile of <header>)" for detached data
    std::uint64_t mDataStart = 0;      ///< offset of the voxel data (or its stream) in mDataPath
    std::uint64_t mDataBytes = 0;      ///< bytes of (uncompressed) voxel data
    std::uint64_t mCompressedBytes = 0;
    std::size_t mElementBytes = 0, mSliceBytes = 0;
    bool mCompressed = false, mSwap = false;
    std::ifstream mIn;
    std::vector<unsigned char> mBuffer;  ///< a slab of raw slices, or one inflated slice
    std::int64_t mSlabStart = -1, mSlabCount = 0;
    z_stream mZ{};
    bool mZActive = false, mZEnded = false;
    std::uint64_t mZInputLeft = 0;
    std::vector<unsigned char> mZInput;
    std::int64_t mNext = 0;         ///< the slice the stream yields next
    std::int64_t mCachedSlice = -1; ///< the inflated slice in mBuffer
};

}  // namespace

std::unique_ptr<SliceSource> openMetaImageSource(const std::string& path) {
    return std::make_unique<MetaImageSliceSource>(path);
}

}  // namespace engine::detail
