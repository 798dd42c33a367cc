// SPDX-License-Identifier: Apache-2.0
#include "bench/support/bench_support.h"
#include "engine/io/ct_volume.h"
#include "engine/meshing/dual_contouring.h"
#include "engine/volume/bone_mask.h"

#include <benchmark/benchmark.h>

namespace {

void BM_DualContouring(benchmark::State& state) {
    engine::CtLoadParams p;
    p.boneBandThreshold = bench_support::phantomThreshold();
    auto ct = engine::loadCt(bench_support::phantomNifti(int(state.range(0))), p);
    engine::ThresholdParams t;
    t.boneThreshold = bench_support::phantomThreshold();
    auto chi = engine::threshold(*ct, t);
    engine::DualContouringParams dc;
    dc.isoValue = t.boneThreshold;
    std::size_t triangles = 0;
    for (auto _ : state) {
        auto mesh = engine::dualContour(*ct, *chi, dc);
        triangles = mesh.mesh.triangles.size();
        benchmark::DoNotOptimize(mesh);
    }
    state.counters["triangles"] = double(triangles);
}
BENCHMARK(BM_DualContouring)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
