// SPDX-License-Identifier: Apache-2.0
// The glibc malloc settings ctfix runs with. Shared by the `ctfix` launcher, which passes them to
// glibc as GLIBC_TUNABLES (with transparent huge pages, which only a tunable can switch on), and
// by initializeLibraries(), which sets the same values with mallopt() when ctfix-core is started
// without the launcher (tests, benchmarks, a direct call). Header-only and free of the engine's
// libraries: the launcher links nothing but libc.
#pragma once

#include <cstdlib>
#include <string>

#include <sys/resource.h>
#include <stdlib.h>

namespace engine::allocator {

/// Blocks up to this size come from the heap, not from a mapping of their own.
constexpr long kMmapThreshold = 32L << 20;
/// Freed heap memory kept for reuse before it is returned to the system.
constexpr long kTrimThreshold = 256L << 20;
/// What the heap grows by at a time; under an address-space limit the smaller value.
constexpr long kTopPad = 128L << 20;
constexpr long kTopPadLimited = 16L << 20;

/// A user's own malloc settings: if any of these is set, ctfix changes nothing.
inline bool userSettingsPresent() {
    for (const char* v : {"GLIBC_TUNABLES", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_"})
        if (std::getenv(v)) return true;
    return false;
}

/// Under an address-space limit (`ulimit -v`, `prlimit --as`) the heap grows in smaller steps.
inline bool addressSpaceLimited() {
    rlimit as{};
    return ::getrlimit(RLIMIT_AS, &as) == 0 && as.rlim_cur != RLIM_INFINITY;
}

inline long topPad() { return addressSpaceLimited() ? kTopPadLimited : kTopPad; }

/// Set by the launcher next to GLIBC_TUNABLES, so that ctfix-core knows the tunables are its own
/// (it then removes both from its environment: processes it starts see the user's environment).
constexpr const char* kLauncherMark = "CTFIX_ALLOCATOR_TUNED";

/// The settings as glibc tunables, with transparent huge pages for the heap (`hugetlb=1`:
/// malloc advises its memory with MADV_HUGEPAGE; no effect where the kernel has THP off).
inline std::string tunables() {
    return "glibc.malloc.hugetlb=1:glibc.malloc.mmap_threshold=" + std::to_string(kMmapThreshold) +
           ":glibc.malloc.trim_threshold=" + std::to_string(kTrimThreshold) +
           ":glibc.malloc.top_pad=" + std::to_string(topPad());
}

/// For a process about to exec ctfix-core (or itself): the tunables and the mark, unless the user
/// has settings of their own. True if it set them.
inline bool prepareEnvironment() {
    if (userSettingsPresent()) return false;
    ::setenv("GLIBC_TUNABLES", tunables().c_str(), 1);
    ::setenv(kLauncherMark, "1", 1);
    return true;
}

}  // namespace engine::allocator
