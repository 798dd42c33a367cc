// SPDX-License-Identifier: Apache-2.0
#include "tests/support/itk_nrrd.h"

#include "engine/io/detail/itk_compiler_fix.h"  // first: before any ITK header
#include <itkImageIOBase.h>
#include <itkNrrdImageIO.h>

#include <gtest/gtest.h>

namespace testing_support {

ItkNrrd readNrrdWithItk(const std::string& path) {
    ItkNrrd out;
    itk::NrrdImageIO::Pointer io = itk::NrrdImageIO::New();
    if (!io->CanReadFile(path.c_str())) {
        ADD_FAILURE() << "ITK's NRRD reader cannot read " << path;
        return out;
    }
    try {
        io->SetFileName(path);
        io->ReadImageInformation();
        out.dimensions = io->GetNumberOfDimensions();
        out.components = io->GetNumberOfComponents();
        out.componentType = itk::ImageIOBase::GetComponentTypeAsString(io->GetComponentType());
        for (unsigned a = 0; a < out.dimensions; ++a) {
            out.size.push_back(io->GetDimensions(a));
            if (a < 3) {
                out.origin[a] = io->GetOrigin(a);
                out.spacing[a] = io->GetSpacing(a);
                const std::vector<double> d = io->GetDirection(a);
                for (unsigned c = 0; c < 3 && c < d.size(); ++c) out.direction[a][c] = d[c];
            }
        }
        out.bytes.resize(io->GetImageSizeInBytes());
        io->Read(out.bytes.data());
    } catch (const itk::ExceptionObject& e) {
        ADD_FAILURE() << "ITK cannot read " << path << ": " << e.what();
        return ItkNrrd();
    }
    return out;
}

}  // namespace testing_support
