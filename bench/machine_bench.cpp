// SPDX-License-Identifier: Apache-2.0
// The machine's own parallel ceiling, for reading the engine's thread scaling (issues 4, 7):
// oneTBB loops, as in the engine, over pure arithmetic (latency-bound chains: they scale with
// hardware threads, so hyperthreads of one core would double them too; and throughput-bound
// integer work, which they would not), over a streaming read
// of 512 MiB (a parallel_reduce: scales with the memory bandwidth the machine gives two
// threads), and over the page faults of touching fresh memory.
// Run once with --threads 1 and once with --threads 2: the ratios bound what any engine phase
// of that kind can reach here.
#include <benchmark/benchmark.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <sys/mman.h>

#include <atomic>
#include <cstdint>
#include <functional>
#include <thread>
#include <vector>

namespace {

// 256 independent chains of dependent multiply-adds (latency-bound arithmetic, no memory).
void BM_MachineCeilingCompute(benchmark::State& state) {
    constexpr std::size_t kChains = 256;
    constexpr int kSteps = 200000;
    std::vector<double> out(kChains);
    for (auto _ : state) {
        tbb::parallel_for(std::size_t(0), kChains, [&](std::size_t i) {
            double x = 1.0 + double(i) * 1e-9;
            for (int s = 0; s < kSteps; ++s) x = x * 1.0000001 + 1e-9;
            out[i] = x;
        });
        benchmark::DoNotOptimize(out.data());
    }
}
BENCHMARK(BM_MachineCeilingCompute)->Unit(benchmark::kMillisecond)->UseRealTime();

// Throughput-bound integer work of the decision pass's kind (shifts, xors, popcounts): 16
// independent xorshift chains per task keep every ALU port of a core busy, so two hardware
// threads of one core would share those ports (~1.0–1.3×) where two cores double it (2×).
// Read next to the latency-bound test above, it tells the two apart.
void BM_MachineCeilingThroughput(benchmark::State& state) {
    constexpr std::size_t kTasks = 64;
    constexpr int kChains = 16, kSteps = 400000;
    std::vector<std::uint64_t> out(kTasks);
    for (auto _ : state) {
        tbb::parallel_for(std::size_t(0), kTasks, [&](std::size_t t) {
            std::uint64_t x[kChains], c = 0;
            for (int j = 0; j < kChains; ++j) x[j] = 0x9e3779b97f4a7c15ULL * (t * kChains + std::size_t(j) + 1);
            for (int s = 0; s < kSteps; ++s)
                for (int j = 0; j < kChains; ++j) {
                    x[j] ^= x[j] << 13;
                    x[j] ^= x[j] >> 7;
                    x[j] ^= x[j] << 17;
                    c += std::uint64_t(__builtin_popcountll(x[j]));
                }
            out[t] = c;
        });
        benchmark::DoNotOptimize(out.data());
    }
}
BENCHMARK(BM_MachineCeilingThroughput)->Unit(benchmark::kMillisecond)->UseRealTime();

/// Integer work of about `steps` dependent xorshift rounds (~1 ns each).
std::uint64_t spin(std::uint64_t x, int steps) {
    for (int s = 0; s < steps; ++s) {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
    }
    return x;
}

// The shape of a level-set step: 1 000 short parallel loops (64 tasks of ~2 µs, ~130 µs of work
// in all) with ~20 µs of serial work between them. Each loop must wake or find the other thread;
// where waking an idle virtual CPU is slow, this scales worse than the long loops above.
void BM_MachineCeilingShortLoops(benchmark::State& state) {
    constexpr int kLoops = 1000, kTasks = 64;
    std::vector<std::uint64_t> out(kTasks);
    std::uint64_t serial = 1;
    for (auto _ : state) {
        for (int l = 0; l < kLoops; ++l) {
            tbb::parallel_for(0, kTasks, [&](int t) { out[std::size_t(t)] = spin(std::uint64_t(t + l) * 0x9e3779b97f4a7c15ULL + 1, 600); });
            serial = spin(serial + out[0], 6000);
        }
        benchmark::DoNotOptimize(serial);
        benchmark::DoNotOptimize(out.data());
    }
}
BENCHMARK(BM_MachineCeilingShortLoops)->Unit(benchmark::kMillisecond)->UseRealTime();

// One cache line passed back and forth between two threads (always two, whatever --threads
// says): the round trip is the price of every line the engine's threads share or both write
// (atomic counts, marks, neighbouring leaves' states). The compute and streaming ceilings above
// share nothing, so they cannot show a machine whose virtual CPUs sit far apart.
void BM_MachineCeilingPingPong(benchmark::State& state) {
    constexpr std::uint64_t kTrips = 100000;
    struct alignas(64) Line {
        std::atomic<std::uint64_t> v{0};
    };
    for (auto _ : state) {
        Line line;
        std::thread other([&] {
            for (std::uint64_t i = 0; i < kTrips; ++i) {
                while (line.v.load(std::memory_order_acquire) != 2 * i + 1) {
                }
                line.v.store(2 * i + 2, std::memory_order_release);
            }
        });
        for (std::uint64_t i = 0; i < kTrips; ++i) {
            line.v.store(2 * i + 1, std::memory_order_release);
            while (line.v.load(std::memory_order_acquire) != 2 * i + 2) {
            }
        }
        other.join();
    }
    // Time per round trip, shown in seconds with an SI prefix (e.g. "150n").
    state.counters["round_trip"] =
        benchmark::Counter(double(kTrips), benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_MachineCeilingPingPong)->Unit(benchmark::kMillisecond)->UseRealTime();

// Sums 512 MiB of 64-bit words (written once beforehand, so no page faults are timed).
void BM_MachineCeilingStream(benchmark::State& state) {
    const std::size_t n = std::size_t(64) << 20;
    std::vector<std::uint64_t> data(n);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) data[i] = i * 2654435761u;
    });
    for (auto _ : state) {
        const std::uint64_t sum = tbb::parallel_reduce(
            tbb::blocked_range<std::size_t>(0, n, 1 << 16), std::uint64_t(0),
            [&](const tbb::blocked_range<std::size_t>& r, std::uint64_t s) {
                for (std::size_t i = r.begin(); i != r.end(); ++i) s += data[i];
                return s;
            },
            std::plus<>());
        benchmark::DoNotOptimize(sum);
    }
    state.SetBytesProcessed(std::int64_t(state.iterations()) * std::int64_t(n * sizeof(std::uint64_t)));
}
BENCHMARK(BM_MachineCeilingStream)->Unit(benchmark::kMillisecond)->UseRealTime();

// Writes one byte per 4 KiB page of a fresh 256 MiB mapping: the page faults of first touch
// (what growing heaps and new arrays pay), which the kernel serves under shared locks.
void BM_MachineCeilingFirstTouch(benchmark::State& state) {
    const std::size_t bytes = std::size_t(256) << 20, page = 4096;
    for (auto _ : state) {
        state.PauseTiming();
        void* p = mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
        if (p == MAP_FAILED) {
            state.SkipWithError("mmap failed");
            break;
        }
        auto* bytesOut = static_cast<unsigned char*>(p);
        state.ResumeTiming();
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, bytes / page, 256), [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) bytesOut[i * page] = 1;
        });
        state.PauseTiming();
        munmap(p, bytes);
        state.ResumeTiming();
    }
    state.SetBytesProcessed(std::int64_t(state.iterations()) * std::int64_t(bytes));
}
BENCHMARK(BM_MachineCeilingFirstTouch)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
