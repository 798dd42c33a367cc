// SPDX-License-Identifier: Apache-2.0
// The level set of §4: sparse engine vs dense reference, cost per step in a larger volume.
#include "bench/support/bench_support.h"
#include "engine/pipeline/pipeline.h"

#include <benchmark/benchmark.h>

#include <map>
#include <memory>

namespace {

struct Prepared {
    engine::VolumeStages volume;
    engine::CutResult cut;
    double delta = 2.5;
};

/// Volume stages and cut for the n³ phantom; with `picksOf` > 0 the picks (and so the bone
/// segment and the sphere) are those of the picksOf³ phantom: the same bone in a larger volume.
const Prepared& prepared(int n, int picksOf) {
    static std::map<std::pair<int, int>, std::unique_ptr<Prepared>> cache;  // benchmark inputs only
    auto& slot = cache[{n, picksOf}];
    if (!slot) {
        slot = std::make_unique<Prepared>();
        engine::VolumeJob job;
        job.ctPath = bench_support::phantomNifti(n);
        job.threshold.boneThreshold = bench_support::phantomThreshold();
        engine::StageLog log;
        slot->volume = engine::runVolumeStages(job, log, engine::Progress::none());
        const engine::PhantomParams p = bench_support::phantomParams(picksOf > 0 ? picksOf : n);
        engine::CuttingParams c;
        c.holeDiameterMm = p.suggestedHoleDiameterMm;
        slot->delta = c.holeDiameterMm;
        slot->cut = engine::runCut(slot->volume, p.pickStartMm, p.pickEndMm, c, log, engine::Progress::none());
    }
    return *slot;
}

void run(benchmark::State& state, engine::FrontEngine which, int n, int picksOf) {
    const Prepared& p = prepared(n, picksOf);
    engine::OuterFrontParams fp;
    fp.holeDiameterMm = p.delta;
    int steps = 0;
    std::size_t finalFront = 0;
    for (auto _ : state) {
        engine::StageLog log;
        const auto r = engine::runOuterFront(p.volume, p.cut, fp, which, log, engine::Progress::none());
        steps = r.front.iterations;
        finalFront = r.front.history.empty() ? 0 : r.front.history.back().front;
        // Only the level set itself: the normals and the leak check are not part of it.
        for (const auto& rec : log.records())
            if (rec.name == "level set") state.SetIterationTime(rec.seconds);
        // The engine's phases [ms] (the last iteration's), to see where a step's time goes.
        for (const auto& [name, seconds] : r.front.phaseSeconds) state.counters["ms " + name] = seconds * 1e3;
    }
    state.counters["steps"] = steps;
    state.counters["final_front"] = double(finalFront);
    state.counters["ms_per_step"] = benchmark::Counter(double(steps), benchmark::Counter::kIsIterationInvariantRate |
                                                                          benchmark::Counter::kInvert);
}

void BM_OuterFrontSparse(benchmark::State& state) { run(state, engine::FrontEngine::Sparse, int(state.range(0)), 0); }
BENCHMARK(BM_OuterFrontSparse)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond)->UseManualTime();

void BM_OuterFrontDense(benchmark::State& state) {
    run(state, engine::FrontEngine::DenseReference, int(state.range(0)), 0);
}
BENCHMARK(BM_OuterFrontDense)->Arg(256)->Unit(benchmark::kMillisecond)->UseManualTime()->Iterations(1);

/// The 256³ phantom's bone segment, in the 256³ volume and embedded in the 512³ one (8×).
void BM_OuterFrontEmbedded(benchmark::State& state) {
    run(state, engine::FrontEngine::Sparse, int(state.range(0)), 256);
}
BENCHMARK(BM_OuterFrontEmbedded)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond)->UseManualTime();

}  // namespace
