// SPDX-License-Identifier: Apache-2.0
// Picks → normals near the picks → optimal cutting planes → M → caps (issue 3 target: 512³ ≤ 0.2 s).
#include "bench/support/bench_support.h"
#include "engine/pipeline/pipeline.h"

#include <benchmark/benchmark.h>

namespace {

void BM_CutPlanesRegionCaps(benchmark::State& state) {
    const int n = int(state.range(0));
    engine::VolumeJob job;
    job.ctPath = bench_support::phantomNifti(n);
    job.threshold.boneThreshold = bench_support::phantomThreshold();
    engine::StageLog log;
    const engine::VolumeStages volume = engine::runVolumeStages(job, log, engine::Progress::none());
    const engine::PhantomParams p = bench_support::phantomParams(n);
    engine::CuttingParams params;
    params.holeDiameterMm = p.suggestedHoleDiameterMm;
    params.search = state.range(1) ? engine::PlaneSearch::Refined : engine::PlaneSearch::Paper;
    for (auto _ : state) {
        engine::StageLog l;
        auto cut = engine::runCut(volume, p.pickStartMm, p.pickEndMm, params, l, engine::Progress::none());
        benchmark::DoNotOptimize(cut);
    }
    state.SetLabel(state.range(1) ? "refined" : "paper");
}
BENCHMARK(BM_CutPlanesRegionCaps)->Args({256, 1})->Args({512, 1})->Args({512, 0})
    ->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
