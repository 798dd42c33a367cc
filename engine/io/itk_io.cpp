// SPDX-License-Identifier: Apache-2.0
// NRRD (.nrrd, .nhdr) reading, and NRRD and MetaImage (.mha) writing, through ITK's ImageIO
// classes (non-templated API). ITK reports geometry in LPS, as we do. NRRD is read whole.
// MetaImage is read by our own reader (metaimage_io.cpp), not by ITK's MetaIO.
#include "engine/core/atomic_output.h"
#include "engine/core/errors.h"
#include "engine/io/detail/readers.h"

#include "engine/io/detail/itk_compiler_fix.h"  // first: before any ITK header
#include <itkImageIOBase.h>
#include <itkMetaImageIO.h>
#include <itkNrrdImageIO.h>

#include <filesystem>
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

class ItkSliceSource final : public SliceSource {
public:
    ItkSliceSource(const std::string& path, CtFormat format) : mIo(makeIo(format)) {
        if (format != CtFormat::Nrrd)
            throw InternalError(path + ": the ITK reader is for NRRD only (MetaImage: openMetaImageSource)");
        mHeader.path = path;
        mHeader.format = format;
        if (!std::filesystem::exists(path)) throw IoError(path, "no such file");
        if (!mIo->CanReadFile(path.c_str()))
            throw InvalidInput(path + ": not a readable NRRD file");
        mIo->SetFileName(path);
        try {
            mIo->ReadImageInformation();
        } catch (const itk::ExceptionObject& e) {
            throw InvalidInput(path + ": bad NRRD header: " + e.GetDescription());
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
        mHeader.orientationSource = "space directions";
        g.validate(path);
        mElementBytes = std::size_t(storedTypeSize(mHeader.storedType));
    }

    const CtHeader& header() const override { return mHeader; }

    void readSlice(std::int64_t k, float* out) override {
        const auto& d = mHeader.geometry.dims;
        const std::int64_t plane = d[0] * d[1];
        const unsigned nd = mIo->GetNumberOfDimensions();
        try {
            if (mData.empty()) {
                itk::ImageIORegion region(nd);
                for (unsigned a = 0; a < nd; ++a) {
                    region.SetIndex(a, 0);
                    region.SetSize(a, std::size_t(d[a]));
                }
                mIo->SetIORegion(region);
                mData.resize(std::size_t(mHeader.geometry.voxelCount()) * mElementBytes);
                mIo->Read(mData.data());
            }
        } catch (const itk::ExceptionObject& e) {
            throw IoError(mHeader.path, std::string("cannot read voxel data: ") + e.GetDescription());
        }
        std::ostringstream where;
        where << mHeader.path << " slice " << k;
        const unsigned char* p = mData.data() + std::size_t(k * plane) * mElementBytes;
        storedToHu(p, mHeader.storedType, plane, 1.0, 0.0, out, where.str());
    }

private:
    itk::ImageIOBase::Pointer mIo;
    CtHeader mHeader;
    std::size_t mElementBytes = 0;
    std::vector<unsigned char> mData;  ///< the whole volume, read at the first slice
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
