// SPDX-License-Identifier: Apache-2.0
// engine_bench [--threads N] [Google Benchmark flags]: N limits oneTBB (default: all cores).
#include "engine/core/allocator_tuning.h"
#include "engine/io/library_setup.h"

#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include <unistd.h>

int main(int argc, char** argv) {
    // Measure the engine as `ctfix` runs it: with the launcher's malloc tunables (huge pages),
    // which glibc reads only at start-up, so the benchmark starts itself once more with them.
    // (A GLIBC_TUNABLES or MALLOC_* setting of your own is kept as it is.)
    if (!std::getenv(engine::allocator::kLauncherMark) && engine::allocator::prepareEnvironment()) {
        ::execv("/proc/self/exe", argv);
        engine::allocator::clearEnvironment();  // it failed: on without them (the context says which)
    }
    engine::initializeLibraries();
    benchmark::AddCustomContext("allocator", engine::allocatorSetup());
    std::vector<char*> rest;
    std::unique_ptr<tbb::global_control> limit;
    for (int i = 0; i < argc; ++i) {
        if (std::strcmp(argv[i], "--threads") == 0 && i + 1 < argc) {
            limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                          std::size_t(std::stoul(argv[++i])));
            benchmark::AddCustomContext("threads", argv[i]);
            continue;
        }
        rest.push_back(argv[i]);
    }
    int n = int(rest.size());
    benchmark::Initialize(&n, rest.data());
    benchmark::RunSpecifiedBenchmarks();
    benchmark::Shutdown();
    return 0;
}
