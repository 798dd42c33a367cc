// SPDX-License-Identifier: Apache-2.0
// `ctfix`: starts `ctfix-core` (next to this file) with glibc's malloc tuned for the pipeline.
//
// glibc reads its tunables only from the environment when a process starts, and one of them —
// transparent huge pages for the heap — has no run-time switch. On virtual machines a small-page
// fault costs several microseconds (~8 µs on the benchmark VM), and an `extract` of the 512³
// phantom takes ~26 000 of them; with huge pages ~2 500 (docs/benchmarks.md). So this launcher
// (libc only: it starts in about a millisecond) sets GLIBC_TUNABLES and replaces itself with
// ctfix-core: same process, same arguments, exit code and signals. A user's own GLIBC_TUNABLES or
// MALLOC_* settings are left as they are. (engine_bench starts itself once more the same way, so
// that benchmarks measure the engine as ctfix runs it.)
#include "engine/core/allocator_tuning.h"

#include <cerrno>
#include <climits>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include <unistd.h>

int main(int argc, char** argv) {
    (void)argc;
    char self[PATH_MAX];
    const ssize_t n = ::readlink("/proc/self/exe", self, sizeof self - 1);
    if (n <= 0) {
        std::fprintf(stderr, "ctfix: cannot find its own location (/proc/self/exe): %s\n", std::strerror(errno));
        return 127;
    }
    self[n] = '\0';
    std::string core(self);
    core.resize(core.rfind('/') + 1);
    core += "ctfix-core";
    engine::allocator::prepareEnvironment();
    ::execv(core.c_str(), argv);
    std::fprintf(stderr, "ctfix: cannot start %s: %s\n", core.c_str(), std::strerror(errno));
    return 127;
}
