// SPDX-License-Identifier: Apache-2.0
// The level set's array pool: distinct arrays from any thread, and a bound on what it makes
// when one thread only takes and the other only gives back.
#include "engine/evolution/detail/array_pool.h"

#include <gtest/gtest.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace {

using Pool = engine::detail::ArrayPool<std::uint32_t, 512>;

/// A thread that runs the jobs it is given one by one, each to completion before `run` returns:
/// the same thread every time (the pool keeps one free list per thread).
class Worker {
public:
    Worker() : mThread([this] { loop(); }) {}
    ~Worker() {
        run({});
        mThread.join();
    }
    void run(std::function<void()> job) {
        std::unique_lock<std::mutex> lock(mMutex);
        mJob = std::move(job);
        mStop = !mJob;
        mPending = true;
        mChanged.notify_all();
        mChanged.wait(lock, [&] { return !mPending; });
    }

private:
    void loop() {
        std::unique_lock<std::mutex> lock(mMutex);
        for (;;) {
            mChanged.wait(lock, [&] { return mPending; });
            if (mStop) {
                mPending = false;
                mChanged.notify_all();
                return;
            }
            mJob();
            mPending = false;
            mChanged.notify_all();
        }
    }
    std::mutex mMutex;
    std::condition_variable mChanged;
    std::function<void()> mJob;
    bool mPending = false, mStop = false;
    std::thread mThread;
};

TEST(ArrayPool, ArraysInUseAreDistinctAndWhole) {
    Pool pool;
    constexpr std::size_t n = 1000;
    constexpr std::size_t threads = 2;  // the arena's, so the bound below holds on any machine
    std::vector<std::uint32_t*> arrays(n, nullptr);
    tbb::task_arena arena{static_cast<int>(threads)};
    // Taken, filled and checked from the threads of a parallel loop, twice: the second round
    // reuses what the first gave back.
    arena.execute([&] {
    for (int round = 0; round < 2; ++round) {
        tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) {
            arrays[i] = pool.take();
            std::fill_n(arrays[i], 512, std::uint32_t(i));
        });
        std::vector<std::uint32_t*> sorted(arrays);
        std::sort(sorted.begin(), sorted.end());
        for (std::size_t i = 1; i < n; ++i) ASSERT_GE(sorted[i] - sorted[i - 1], 512) << "arrays overlap";
        for (std::size_t i = 0; i < n; ++i)
            ASSERT_EQ(std::count(arrays[i], arrays[i] + 512, std::uint32_t(i)), 512) << "array " << i << " was overwritten";
        const std::size_t made = pool.made();
        tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) { pool.give(arrays[i]); });
        pool.give(nullptr);  // ignored
        if (round == 1) {
            // Without reuse the second round would make another n.
            static_assert(n + 2 * Pool::kBatch * threads + Pool::kBatch < 2 * n, "the bound must be able to fail");
            EXPECT_LE(made, n + 2 * Pool::kBatch * threads + Pool::kBatch)
                << "the second round should reuse the first round's arrays";
        }
    }
    });
}

TEST(ArrayPool, OneThreadTakesTheOtherGivesBackBounded) {
    // Without the shared depot, the giving thread's free list would grow by 50 every round and
    // the taking one would make 50 new arrays every round (10 000 in all).
    Pool pool;
    Worker taker, giver;
    constexpr int rounds = 200, perRound = 50;
    std::vector<std::uint32_t*> held;
    for (int r = 0; r < rounds; ++r) {
        taker.run([&] {
            for (int i = 0; i < perRound; ++i) {
                held.push_back(pool.take());
                held.back()[511] = std::uint32_t(r);
            }
        });
        giver.run([&] {
            for (std::uint32_t* p : held) pool.give(p);
            held.clear();
        });
    }
    EXPECT_LE(pool.made(), std::size_t(perRound) + 2 * 2 * Pool::kBatch + Pool::kBatch);
    EXPECT_GE(pool.made(), std::size_t(perRound));
}

}  // namespace
