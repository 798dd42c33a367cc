// SPDX-License-Identifier: Apache-2.0
#include "engine/io/transform_io.h"

#include "engine/core/atomic_output.h"
#include "engine/core/errors.h"
#include "engine/io/detail/itk_compiler_fix.h"  // first: before any ITK header

#include <itkAffineTransform.h>
#include <itkTxtTransformIO.h>

#include <cmath>

namespace engine {

void writeItkTransform(const std::string& path, const openvdb::math::Mat3d& matrix, const Vec3d& translation,
                       bool overwrite) {
    if (!(std::abs(matrix.det()) > 1e-12)) throw InvalidInput(path + ": the transform's matrix is singular");
    const openvdb::math::Mat3d inverse = matrix.inverse();
    const Vec3d offset = -(inverse * translation);
    using Affine = itk::AffineTransform<double, 3>;
    Affine::Pointer t = Affine::New();
    Affine::MatrixType m;
    Affine::OutputVectorType v;
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) m(i, j) = inverse(i, j);
        v[i] = offset[i];
    }
    t->SetMatrix(m);
    t->SetTranslation(v);  // centre 0: the translation is the offset
    StagedOutput staged(path, StagedOutput::Kind::File, overwrite);
    try {
        auto io = itk::TxtTransformIOTemplate<double>::New();
        io->SetFileName(staged.tempPath());
        itk::TxtTransformIOTemplate<double>::ConstTransformListType list{t.GetPointer()};
        io->SetTransformList(list);
        io->Write();
    } catch (const itk::ExceptionObject& e) {
        throw IoError(path, std::string("cannot write the transform: ") + e.GetDescription());
    }
    staged.commit();
}

}  // namespace engine
