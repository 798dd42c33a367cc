// SPDX-License-Identifier: Apache-2.0
// Loading a CT into the sparse grid, next to the floor: reading the same bytes and thresholding.
#include "bench/support/bench_support.h"
#include "engine/io/ct_volume.h"
#include "engine/volume/bone_mask.h"

#include <benchmark/benchmark.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <fstream>
#include <vector>

namespace {

void BM_LoadNiftiBoneBand(benchmark::State& state) {
    const std::string path = bench_support::phantomNifti(int(state.range(0)));
    engine::CtLoadParams p;
    p.boneBandThreshold = bench_support::phantomThreshold();
    for (auto _ : state) {
        auto ct = engine::loadCt(path, p);
        benchmark::DoNotOptimize(ct);
    }
    state.SetItemsProcessed(state.iterations() * state.range(0) * state.range(0) * state.range(0));
}
BENCHMARK(BM_LoadNiftiBoneBand)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond)->UseRealTime();

/// The floor: read an int16 NIfTI's voxel bytes (page cache, after its 352-byte header) slice by
/// slice and threshold them into a dense bit mask.
void floorReadAndThreshold(benchmark::State& state, const std::string& path, std::size_t plane, std::size_t nz,
                           std::int16_t t) {
    std::vector<std::int16_t> buf(plane);
    std::vector<std::uint64_t> bits(plane * nz / 64 + 1);
    for (auto _ : state) {
        std::FILE* f = std::fopen(path.c_str(), "rb");
        std::fseek(f, 352, SEEK_SET);
        std::size_t bit = 0;
        for (std::size_t k = 0; k < nz; ++k) {
            if (std::fread(buf.data(), 2, plane, f) != plane) state.SkipWithError("short read");
            for (std::size_t v = 0; v < plane; ++v, ++bit)
                if (buf[v] >= t) bits[bit >> 6] |= 1ull << (bit & 63);
        }
        std::fclose(f);
        benchmark::DoNotOptimize(bits.data());
    }
}

void BM_FloorReadAndThreshold(benchmark::State& state) {
    const std::size_t n = std::size_t(state.range(0));
    floorReadAndThreshold(state, bench_support::phantomNifti(int(n)), n * n, n,
                          std::int16_t(bench_support::phantomThreshold()));
    state.SetItemsProcessed(state.iterations() * state.range(0) * state.range(0) * state.range(0));
}
BENCHMARK(BM_FloorReadAndThreshold)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond)->UseRealTime();

// The same pair on any uncompressed int16 NIfTI named by CTFIX_BENCH_LARGE_NII (e.g. the
// full-body phantom, `gzip -dc body.nii.gz > body.nii`): registered only when it is set. The
// threshold: CTFIX_BENCH_LARGE_THRESHOLD (HU), default the long-bone phantom's.
float largeThreshold() {
    const char* t = std::getenv("CTFIX_BENCH_LARGE_THRESHOLD");
    return t && *t ? std::strtof(t, nullptr) : bench_support::phantomThreshold();
}

void BM_LoadLargeBoneBand(benchmark::State& state, std::string path) {
    engine::CtLoadParams p;
    p.boneBandThreshold = largeThreshold();
    for (auto _ : state) {
        auto ct = engine::loadCt(path, p);
        benchmark::DoNotOptimize(ct);
    }
}

void BM_FloorLargeReadAndThreshold(benchmark::State& state, std::string path) {
    const engine::CtHeader h = engine::readCtHeader(path);
    if (h.storedType != "int16") {
        state.SkipWithError("CTFIX_BENCH_LARGE_NII must hold int16 voxels");
        return;
    }
    floorReadAndThreshold(state, path, std::size_t(h.geometry.dims[0] * h.geometry.dims[1]),
                          std::size_t(h.geometry.dims[2]), std::int16_t(largeThreshold()));
}

const bool kLargeRegistered = [] {
    const char* large = std::getenv("CTFIX_BENCH_LARGE_NII");
    if (!large || !*large) return false;
    benchmark::RegisterBenchmark("BM_LoadLargeBoneBand", BM_LoadLargeBoneBand, std::string(large))
        ->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);
    benchmark::RegisterBenchmark("BM_FloorLargeReadAndThreshold", BM_FloorLargeReadAndThreshold, std::string(large))
        ->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);
    return true;
}();

void BM_Threshold(benchmark::State& state) {
    engine::CtLoadParams p;
    p.boneBandThreshold = bench_support::phantomThreshold();
    auto ct = engine::loadCt(bench_support::phantomNifti(int(state.range(0))), p);
    engine::ThresholdParams t;
    t.boneThreshold = bench_support::phantomThreshold();
    for (auto _ : state) {
        auto chi = engine::threshold(*ct, t);
        benchmark::DoNotOptimize(chi);
    }
}
BENCHMARK(BM_Threshold)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
