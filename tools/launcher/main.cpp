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
#include <cstring>

#include <unistd.h>

namespace {
/// `dir` + "ctfix-core" into `out`, where `dir` is the folder part of `path` (up to its last
/// '/'; empty if it has none). False if it does not fit.
bool coreBeside(const char* path, char (&out)[PATH_MAX]) {
    const char* slash = std::strrchr(path, '/');
    const std::size_t dir = slash ? std::size_t(slash - path + 1) : 0;
    static const char kCore[] = "ctfix-core";
    if (dir + sizeof kCore > sizeof out) return false;
    std::memcpy(out, path, dir);
    std::memcpy(out + dir, kCore, sizeof kCore);
    return true;
}
}  // namespace

int main(int argc, char** argv) {
    static char fallbackName[] = "ctfix";
    char* fallbackArgv[] = {fallbackName, nullptr};
    if (argc < 1 || !argv[0]) argv = fallbackArgv;  // started without argv[0]
    // The folder of this program: /proc/self/exe (symbolic links resolved), else argv[0] if it
    // names a path; else ctfix-core is looked up on PATH, as this program was.
    char self[PATH_MAX], core[PATH_MAX];
    const ssize_t n = ::readlink("/proc/self/exe", self, sizeof self);
    bool found = false;
    if (n > 0 && std::size_t(n) < sizeof self) {
        self[n] = '\0';
        found = coreBeside(self, core);
    }
    if (!found && std::strchr(argv[0], '/')) found = coreBeside(argv[0], core);
    engine::allocator::prepareEnvironment();
    if (found)
        ::execv(core, argv);
    else
        ::execvp("ctfix-core", argv);
    std::fprintf(stderr, "ctfix: cannot start %s: %s (ctfix-core must be in the same folder as ctfix)\n",
                 found ? core : "ctfix-core", std::strerror(errno));
    return 127;
}
