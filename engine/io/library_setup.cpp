// SPDX-License-Identifier: Apache-2.0
#include "engine/io/library_setup.h"

#include <gdcmTrace.h>
#include "engine/io/detail/itk_compiler_fix.h"  // first: before any ITK header
#include <itkObject.h>
#include <nifti/nifti2_io.h>
#include <openvdb/openvdb.h>

namespace engine {

void initializeLibraries() {
    openvdb::initialize();
    gdcm::Trace::SetDebug(false);
    gdcm::Trace::SetWarning(false);
    gdcm::Trace::SetError(false);
    itk::Object::GlobalWarningDisplayOff();
    nifti_set_debug_level(0);
}

}  // namespace engine
