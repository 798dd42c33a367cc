// SPDX-License-Identifier: Apache-2.0
// engine_bench [--threads N] [Google Benchmark flags]: N limits oneTBB (default: all cores).
#include "engine/io/library_setup.h"

#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <cstring>
#include <memory>
#include <string>
#include <vector>

int main(int argc, char** argv) {
    engine::initializeLibraries();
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
