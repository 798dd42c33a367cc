// SPDX-License-Identifier: Apache-2.0
// The glibc malloc settings ctfix runs with. Shared by the `ctfix` launcher, which passes them to
// glibc as GLIBC_TUNABLES (with transparent huge pages, which only a tunable can switch on), and
// by initializeLibraries(), which sets the same values with mallopt() when ctfix-core is started
// without the launcher (tests, a direct call). Header-only and free of the C++ library: the
// launcher links nothing but libc.
#pragma once

#include <cstddef>
#include <cstdio>
#include <cstdlib>

#include <sys/resource.h>

namespace engine {
namespace allocator {

/// Blocks up to this size come from the heap, not from a mapping of their own.
constexpr long kMmapThreshold = 32L << 20;
/// Freed heap memory kept for reuse before it is returned to the system.
constexpr long kTrimThreshold = 256L << 20;
/// What the heap grows by at a time; under an address-space limit the smaller value.
constexpr long kTopPad = 128L << 20;
constexpr long kTopPadLimited = 16L << 20;

/// A user's own malloc settings: if any of these is set, ctfix changes nothing.
constexpr const char* kUserSettings[] = {"GLIBC_TUNABLES", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_",
                                         "MALLOC_TOP_PAD_"};
inline bool userSettingsPresent() {
    for (const char* v : kUserSettings)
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
/// (it then removes both from its environment, and reports the tunables it was started with).
constexpr const char* kLauncherMark = "CTFIX_ALLOCATOR_TUNED";

/// Enough for tunables().
constexpr std::size_t kTunablesSize = 192;

/// The settings as glibc tunables, with transparent huge pages for the heap (`hugetlb=1`:
/// malloc advises its memory with MADV_HUGEPAGE; no effect where the kernel has THP off).
inline void tunables(char (&out)[kTunablesSize]) {
    std::snprintf(out, sizeof out,
                  "glibc.malloc.hugetlb=1:glibc.malloc.mmap_threshold=%ld:glibc.malloc.trim_threshold=%ld:"
                  "glibc.malloc.top_pad=%ld",
                  kMmapThreshold, kTrimThreshold, topPad());
}

/// For a process about to exec ctfix-core (or itself): the tunables and the mark, unless the user
/// has settings of their own. True if it set them.
inline bool prepareEnvironment() {
    if (userSettingsPresent()) return false;
    char t[kTunablesSize];
    tunables(t);
    ::setenv("GLIBC_TUNABLES", t, 1);
    ::setenv(kLauncherMark, "1", 1);
    return true;
}

/// Undo prepareEnvironment() (after an exec that failed).
inline void clearEnvironment() {
    ::unsetenv("GLIBC_TUNABLES");
    ::unsetenv(kLauncherMark);
}

}  // namespace allocator
}  // namespace engine
