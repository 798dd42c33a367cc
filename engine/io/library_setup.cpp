// SPDX-License-Identifier: Apache-2.0
#include "engine/io/library_setup.h"

#include "engine/core/allocator_tuning.h"

#include <gdcmTrace.h>
#include "engine/io/detail/itk_compiler_fix.h"  // first: before any ITK header
#include <itkObject.h>
#include <nifti/nifti2_io.h>
#include <openvdb/openvdb.h>

#include <cstdlib>
#include <string>
#ifdef __GLIBC__
#include <malloc.h>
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
/// more. A user's own MALLOC_* or GLIBC_TUNABLES settings win. Started by the `ctfix` launcher,
/// the process already has these settings as glibc tunables, with huge pages for the heap
/// (engine/core/allocator_tuning.h; page faults 26 k → 2.5 k for `extract` 512³).
const char* gAllocatorSetup = "default";
std::string gTunables;  // GLIBC_TUNABLES at start-up

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr bool kSanitizerAllocator = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
constexpr bool kSanitizerAllocator = true;
#else
constexpr bool kSanitizerAllocator = false;
#endif
#else
constexpr bool kSanitizerAllocator = false;
#endif

void tuneAllocator() {
#ifdef __GLIBC__
    namespace a = allocator;
    if (const char* t = std::getenv("GLIBC_TUNABLES")) gTunables = t;
    const bool launched = std::getenv(a::kLauncherMark) != nullptr;
    if (launched) a::clearEnvironment();  // the launcher's tunables are in effect: not the user's
    if (kSanitizerAllocator) {
        gAllocatorSetup = "the sanitizer's allocator (malloc settings do not apply)";
        return;
    }
    if (launched) {
        gAllocatorSetup = "glibc tunables from the ctfix launcher (huge pages)";
        return;
    }
    if (a::userSettingsPresent()) {
        gAllocatorSetup = "the user's GLIBC_TUNABLES / MALLOC_* settings";
        return;
    }
    mallopt(M_MMAP_THRESHOLD, int(a::kMmapThreshold));
    mallopt(M_TRIM_THRESHOLD, int(a::kTrimThreshold));
    mallopt(M_TOP_PAD, int(a::topPad()));
    gAllocatorSetup = "glibc mallopt (no huge pages: started without the ctfix launcher)";
#endif
}
}  // namespace

const char* allocatorSetup() { return gAllocatorSetup; }
const std::string& allocatorTunables() { return gTunables; }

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
