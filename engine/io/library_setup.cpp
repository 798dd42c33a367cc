// SPDX-License-Identifier: Apache-2.0
#include "engine/io/library_setup.h"

#include <gdcmTrace.h>
#include "engine/io/detail/itk_compiler_fix.h"  // first: before any ITK header
#include <itkObject.h>
#include <nifti/nifti2_io.h>
#include <openvdb/openvdb.h>

#include <cstdlib>
#ifdef __GLIBC__
#include <malloc.h>
#include <sys/resource.h>
#endif

namespace engine {

namespace {
/// glibc's malloc, tuned for this pipeline: it allocates and frees many blocks of 0.1–30 MB
/// (a slice per DICOM file, decode buffers, leaf scratch). By default glibc maps each block
/// over its threshold afresh and trims freed memory at once, so each one costs its page faults
/// again — on virtual machines ~5 µs per page: loading a 2000-file DICOM series spent 6 of its
/// 8 s there. Blocks up to 32 MiB come from the heap and up to 256 MiB of freed memory is kept
/// for reuse: peak memory is the same, as memory is reused, not added. The heap grows 128 MiB
/// at a time (`extract` 512³: 38 k → 30 k page faults, 2–5 % faster than 16 MiB). Growth asks
/// for that much address space at once, and a trim keeps that much, so under an address-space
/// limit (`ulimit -v`, `prlimit --as`) it stays at 16 MiB, where the limit's headroom matters
/// more. A user's own MALLOC_* or GLIBC_TUNABLES settings win.
void tuneAllocator() {
#ifdef __GLIBC__
    for (const char* v : {"GLIBC_TUNABLES", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_"})
        if (std::getenv(v)) return;
    mallopt(M_MMAP_THRESHOLD, 32 << 20);
    mallopt(M_TRIM_THRESHOLD, 256 << 20);
    rlimit as{};
    const bool limited = ::getrlimit(RLIMIT_AS, &as) == 0 && as.rlim_cur != RLIM_INFINITY;
    mallopt(M_TOP_PAD, limited ? 16 << 20 : 128 << 20);
#endif
}
}  // namespace

void initializeLibraries() {
    tuneAllocator();
    openvdb::initialize();
    gdcm::Trace::SetDebug(false);
    gdcm::Trace::SetWarning(false);
    gdcm::Trace::SetError(false);
    itk::Object::GlobalWarningDisplayOff();
    nifti_set_debug_level(0);
}

}  // namespace engine
