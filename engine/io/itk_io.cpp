// SPDX-License-Identifier: Apache-2.0
// NRRD (.nrrd, .nhdr) and MetaImage (.mha, .mhd) through ITK's ImageIO classes (non-templated
// API). ITK reports geometry in LPS, as we do. MetaImage streams slabs; NRRD is read whole.
#include "engine/core/atomic_output.h"
#include "engine/core/errors.h"
#include "engine/io/detail/readers.h"

#include "engine/io/detail/itk_compiler_fix.h"  // first: before any ITK header
#include <itkImageIOBase.h>
#include <itkMetaImageIO.h>
#include <itkNrrdImageIO.h>
#include <metaImage.h>

#include <cctype>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

namespace engine::detail {

namespace {

const char* itkTypeName(itk::IOComponentEnum type) {
    using E = itk::IOComponentEnum;
    switch (type) {
        case E::UCHAR: return "uint8";
        case E::CHAR: return "int8";
        case E::USHORT: return "uint16";
        case E::SHORT: return "int16";
        case E::UINT: return "uint32";
        case E::INT: return "int32";
        case E::FLOAT: return "float32";
        case E::DOUBLE: return "float64";
        default: return nullptr;
    }
}

itk::ImageIOBase::Pointer makeIo(CtFormat format) {
    if (format == CtFormat::Nrrd) return itk::NrrdImageIO::New().GetPointer();
    return itk::MetaImageIO::New().GetPointer();
}

/// @brief Check a MetaImage header before ITK's MetaIO reads it. MetaIO copies field names and
/// values into fixed 255-byte buffers with strcpy, so an over-long line crashes it (found by
/// fuzz_metaimage); a header has short `Key = Value` lines, up to ElementDataFile.
void checkMetaImageHeader(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw IoError(path, "cannot open");
    std::string line;
    std::size_t total = 0;
    for (int n = 0; std::getline(in, line); ++n) {
        total += line.size() + 1;
        if (!line.empty() && line.back() == '\r') line.pop_back();
        if (line.size() > 250)
            throw InvalidInput(path + ": MetaImage header line " + std::to_string(n + 1) + " is longer than 250 characters");
        const std::size_t eq = line.find('=');
        if (line.empty()) continue;
        if (eq == std::string::npos)
            throw InvalidInput(path + ": MetaImage header line " + std::to_string(n + 1) + " is not 'Key = Value'");
        for (char c : line)
            if (static_cast<unsigned char>(c) < 0x20 && c != '\t')
                throw InvalidInput(path + ": MetaImage header line " + std::to_string(n + 1) + " holds control characters");
        std::string key = line.substr(0, eq);
        while (!key.empty() && (key.back() == ' ' || key.back() == '\t')) key.pop_back();
        for (char c : key)
            if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_'))
                throw InvalidInput(path + ": MetaImage header line " + std::to_string(n + 1) + ": '" + key +
                                   "' is not a field name");
        if (key == "NDims") {  // MetaIO loops on a negative or absurd count (found by fuzz_metaimage)
            std::istringstream v(line.substr(eq + 1));
            int nd = 0;
            if (!(v >> nd) || nd < 2 || nd > 3)
                throw InvalidInput(path + ": NDims must be 2 or 3 (a CT volume), got '" + line.substr(eq + 1) + "'");
        }
        if (key == "ElementDataFile") return;  // the binary data follows
        if (total > 65536) break;
    }
    throw InvalidInput(path + ": not a MetaImage header (no ElementDataFile line in its first 64 KiB)");
}

/// MetaImage with access to the compressed size it read from the header.
struct MetaImageHeader : MetaImage {
    std::streamoff compressedSize() const { return m_CompressedDataSize; }
};

class ItkSliceSource final : public SliceSource {
public:
    ItkSliceSource(const std::string& path, CtFormat format) : mIo(makeIo(format)) {
        mHeader.path = path;
        mHeader.format = format;
        const char* formatName = format == CtFormat::Nrrd ? "NRRD" : "MetaImage";
        if (!std::filesystem::exists(path)) throw IoError(path, "no such file");
        if (format == CtFormat::MetaImage) checkMetaImageHeader(path);
        if (!mIo->CanReadFile(path.c_str()))
            throw InvalidInput(path + ": not a readable " + formatName + " file");
        mIo->SetFileName(path);
        try {
            mIo->ReadImageInformation();
        } catch (const itk::ExceptionObject& e) {
            throw InvalidInput(path + ": bad " + formatName + " header: " + e.GetDescription());
        }
        const unsigned nd = mIo->GetNumberOfDimensions();
        if (nd < 2 || nd > 3)
            throw InvalidInput(path + ": has " + std::to_string(nd) +
                               " dimensions; expected a 3-D volume");
        if (mIo->GetNumberOfComponents() != 1)
            throw InvalidInput(path + ": has " + std::to_string(mIo->GetNumberOfComponents()) +
                               " components per voxel; expected scalar CT values");
        const char* type = itkTypeName(mIo->GetComponentType());
        if (!type)
            throw InvalidInput(path + ": voxel type '" +
                               itk::ImageIOBase::GetComponentTypeAsString(mIo->GetComponentType()) +
                               "' is not supported");
        mHeader.storedType = type;
        VolumeGeometry& g = mHeader.geometry;
        for (unsigned a = 0; a < 3; ++a) {
            if (a < nd) {
                g.dims[a] = std::int64_t(mIo->GetDimensions(a));
                g.spacing[a] = mIo->GetSpacing(a);
                g.origin[a] = mIo->GetOrigin(a);
                const std::vector<double> dir = mIo->GetDirection(a);
                for (unsigned r = 0; r < 3; ++r) g.direction(r, a) = r < dir.size() ? dir[r] : 0.0;
            } else {
                g.dims[a] = 1;
                g.spacing[a] = 1.0;
                for (unsigned r = 0; r < 3; ++r) g.direction(r, a) = r == a ? 1.0 : 0.0;
            }
        }
        mHeader.orientationSource = format == CtFormat::Nrrd ? "space directions" : "TransformMatrix";
        g.validate(path);
        mElementBytes = std::size_t(storedTypeSize(mHeader.storedType));
        if (format == CtFormat::MetaImage) {
            MetaImageHeader meta;
            if (!meta.Read(path.c_str(), false))
                throw InvalidInput(path + ": bad MetaImage header");
            mCompressed = meta.CompressedData();
            checkDataSize(meta);
        }
    }

    const CtHeader& header() const override { return mHeader; }

    void readSlice(std::int64_t k, float* out) override {
        const auto& d = mHeader.geometry.dims;
        const std::int64_t plane = d[0] * d[1];
        const unsigned nd = mIo->GetNumberOfDimensions();
        try {
            if (mHeader.format == CtFormat::MetaImage && !mCompressed) {
                // MetaIO directly: ITK's MetaImageIO only prints a warning when data is short.
                // Uncompressed data streams in slabs of kSlab slices.
                if (k < mSlabStart || k >= mSlabStart + mSlabCount) {
                    mSlabStart = k;
                    mSlabCount = std::min<std::int64_t>(kSlab, d[2] - k);
                    int lo[3] = {0, 0, int(mSlabStart)};
                    int hi[3] = {int(d[0] - 1), int(d[1] - 1), int(mSlabStart + mSlabCount - 1)};
                    mData.resize(std::size_t(plane * mSlabCount) * mElementBytes);
                    MetaImage meta;
                    if (!meta.ReadROI(lo, hi, mHeader.path.c_str(), true, mData.data()))
                        throw IoError(mHeader.path, "cannot read voxel data (truncated or corrupt)");
                }
            } else if (mHeader.format == CtFormat::MetaImage && mData.empty()) {
                // Compressed: MetaImage::Read decompresses the whole volume and, unlike
                // ReadROI, reports a short stream.
                mData.resize(std::size_t(mHeader.geometry.voxelCount()) * mElementBytes);
                MetaImage meta;
                if (!meta.Read(mHeader.path.c_str(), true, mData.data()))
                    throw IoError(mHeader.path, "cannot read voxel data (truncated or corrupt)");
                mSlabStart = 0;
                mSlabCount = d[2];
            } else if (mData.empty()) {
                itk::ImageIORegion region(nd);
                for (unsigned a = 0; a < nd; ++a) {
                    region.SetIndex(a, 0);
                    region.SetSize(a, std::size_t(d[a]));
                }
                mIo->SetIORegion(region);
                mData.resize(std::size_t(mHeader.geometry.voxelCount()) * mElementBytes);
                mIo->Read(mData.data());
                mSlabStart = 0;
                mSlabCount = d[2];
            }
        } catch (const itk::ExceptionObject& e) {
            throw IoError(mHeader.path, std::string("cannot read voxel data: ") + e.GetDescription());
        }
        std::ostringstream where;
        where << mHeader.path << " slice " << k;
        const unsigned char* p = mData.data() + std::size_t((k - mSlabStart) * plane) * mElementBytes;
        storedToHu(p, mHeader.storedType, plane, 1.0, 0.0, out, where.str());
    }

private:
    /// The data must fit in the file: LOCAL data ends the file, detached data is a file of its
    /// own. MetaIO notices a short file only with a message on stderr, so check before reading.
    void checkDataSize(const MetaImageHeader& meta) const {
        const std::uintmax_t expected =
            mCompressed ? std::uintmax_t(meta.compressedSize())
                        : std::uintmax_t(mHeader.geometry.voxelCount()) * std::uintmax_t(mElementBytes);
        std::string dataFile = meta.ElementDataFileName();
        std::uintmax_t headerBytes = 0;
        if (dataFile == "LOCAL" || dataFile == "Local" || dataFile == "local") {
            // LOCAL data starts after the "ElementDataFile = LOCAL" line, the header's last.
            dataFile = mHeader.path;
            std::ifstream in(dataFile, std::ios::binary);
            std::string head(65536, '\0');
            in.read(&head[0], std::streamsize(head.size()));
            head.resize(std::size_t(in.gcount()));
            const std::size_t key = head.find("ElementDataFile");
            const std::size_t eol = key == std::string::npos ? key : head.find('\n', key);
            if (eol == std::string::npos) throw InvalidInput(dataFile + ": bad MetaImage header");
            headerBytes = eol + 1;
        } else {
            headerBytes = 0;
            const std::filesystem::path p(dataFile);
            if (p.is_relative()) dataFile = (std::filesystem::path(mHeader.path).parent_path() / p).string();
        }
        std::error_code ec;
        const std::uintmax_t size = std::filesystem::file_size(dataFile, ec);
        if (ec) throw IoError(dataFile, "cannot open the MetaImage data file");
        if (size < expected + headerBytes) {
            std::ostringstream msg;
            msg << "truncated: the header describes " << expected << (mCompressed ? " compressed" : "")
                << " bytes of voxel data, the file has "
                << size << " bytes";
            throw IoError(dataFile, msg.str());
        }
    }

    static constexpr std::int64_t kSlab = 16;
    bool mCompressed = false;
    itk::ImageIOBase::Pointer mIo;
    CtHeader mHeader;
    std::size_t mElementBytes = 0;
    std::int64_t mSlabStart = -1, mSlabCount = 0;
    std::vector<unsigned char> mData;
};

}  // namespace

std::unique_ptr<SliceSource> openItkSource(const std::string& path, CtFormat format) {
    return std::make_unique<ItkSliceSource>(path, format);
}

void writeItk(const std::string& path, CtFormat format, SliceSource& source, Progress& progress) {
    const VolumeGeometry& g = source.header().geometry;
    auto io = makeIo(format);
    io->SetNumberOfDimensions(3);
    for (unsigned a = 0; a < 3; ++a) {
        io->SetDimensions(a, unsigned(g.dims[a]));
        io->SetSpacing(a, g.spacing[a]);
        io->SetOrigin(a, g.origin[a]);
        io->SetDirection(a, std::vector<double>{g.direction(0, a), g.direction(1, a), g.direction(2, a)});
    }
    io->SetPixelType(itk::IOPixelEnum::SCALAR);
    io->SetComponentType(itk::IOComponentEnum::SHORT);
    io->SetNumberOfComponents(1);
    io->SetUseCompression(true);

    const std::int64_t plane = g.dims[0] * g.dims[1];
    std::vector<std::int16_t> data(static_cast<std::size_t>(g.voxelCount()));
    std::vector<float> slice(static_cast<std::size_t>(plane));
    {
        ProgressScope scope(progress, "write");
        for (std::int64_t k = 0; k < g.dims[2]; ++k) {
            scope.throwIfCancelled();
            source.readSlice(k, slice.data());
            for (std::int64_t v = 0; v < plane; ++v)
                data[std::size_t(k * plane + v)] = huToInt16(slice[std::size_t(v)]);
            scope.setFraction(double(k + 1) / double(g.dims[2]));
        }
    }
    StagedOutput staged(path, StagedOutput::Kind::File);
    itk::ImageIORegion region(3);
    for (unsigned a = 0; a < 3; ++a) {
        region.SetIndex(a, 0);
        region.SetSize(a, std::size_t(g.dims[a]));
    }
    try {
        io->SetFileName(staged.tempPath());
        io->SetIORegion(region);
        io->WriteImageInformation();
        io->Write(data.data());
    } catch (const itk::ExceptionObject& e) {
        throw IoError(path, std::string("cannot write: ") + e.GetDescription());
    }
    // A .mhd/.nhdr header names its data file; keep them together under the final names.
    staged.commit();
}

}  // namespace engine::detail
