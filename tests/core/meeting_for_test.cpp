// SPDX-License-Identifier: Apache-2.0
// meetingFor hands out disjoint chunks that cover the range once; with two threads the one of
// arena index 0 works from the front and the other from the back, so each has one contiguous run.
#include "engine/core/detail/meeting_for.h"

#include <gtest/gtest.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <map>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

using engine::detail::meetingFor;

namespace {

struct Visit {
    int thread;
    std::size_t begin, end;
};

std::vector<Visit> visits(std::size_t n, std::size_t minChunk, const std::chrono::microseconds perElement = {}) {
    std::mutex m;
    std::vector<Visit> out;
    meetingFor(n, minChunk, [&](const tbb::blocked_range<std::size_t>& r) {
        if (perElement.count() > 0) std::this_thread::sleep_for(perElement * r.size());
        const std::lock_guard<std::mutex> lock(m);
        out.push_back({tbb::this_task_arena::current_thread_index(), r.begin(), r.end()});
    });
    return out;
}

TEST(MeetingFor, CoversEveryIndexExactlyOnceWithAnyThreadCount) {
    for (const int threads : {1, 2, 3, 4, 7}) {
        // The arena and the global limit both allow `threads` (more than this machine's cores:
        // more spans than threads that actually run, which must still all be covered).
        tbb::global_control limit(tbb::global_control::max_allowed_parallelism, std::size_t(threads));
        tbb::task_arena arena(threads);
        for (const std::size_t n : {0, 1, 5, 16, 17, 1000, 12345})
            for (const std::size_t minChunk : {0, 1, 4, 64}) {
                std::vector<Visit> v;
                arena.execute([&] { v = visits(n, minChunk); });
                std::vector<int> seen(n, 0);
                for (const Visit& x : v) {
                    ASSERT_LT(x.begin, x.end) << "an empty chunk";
                    ASSERT_LE(x.end, n);
                    for (std::size_t i = x.begin; i < x.end; ++i) ++seen[i];
                }
                for (std::size_t i = 0; i < n; ++i)
                    ASSERT_EQ(seen[i], 1) << "index " << i << " of " << n << ", " << threads << " threads, minChunk " << minChunk;
                const bool whole = threads == 1 || n <= std::max<std::size_t>(minChunk, 1);
                EXPECT_TRUE(!whole || v.size() <= 1u) << "one thread (or a range within one chunk): the whole range at once";
            }
    }
}

TEST(MeetingFor, ChunksNeverGetSmallerThanTheMinimumButAtTheMeetingPoint) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 2);
    tbb::task_arena arena(2);  // (two lanes even on a one-core machine)
    for (const std::size_t minChunk : {1, 8, 33}) {
        std::vector<Visit> v;
        arena.execute([&] { v = visits(5000, minChunk); });
        std::size_t small = 0;
        for (const Visit& x : v) small += x.end - x.begin < minChunk ? 1 : 0;
        EXPECT_LE(small, 1u) << "only the last piece of the span may be short";
        // Chunks are an eighth of what is left: far fewer calls than elements.
        EXPECT_LT(v.size(), 100u);
    }
}

TEST(MeetingFor, ALimitBelowTheArenaStillCoversEachIndexOnce) {
    // Four arena slots, two threads allowed: thread indices may be 0–3 while the loop plans for 2.
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 2);
    tbb::task_arena arena(4);
    for (int round = 0; round < 20; ++round) {
        std::vector<Visit> v;
        arena.execute([&] { v = visits(777, 3, std::chrono::microseconds(round % 2)); });
        std::vector<int> seen(777, 0);
        for (const Visit& x : v)
            for (std::size_t i = x.begin; i < x.end; ++i) ++seen[i];
        for (std::size_t i = 0; i < seen.size(); ++i) ASSERT_EQ(seen[i], 1) << "index " << i << ", round " << round;
    }
}

TEST(MeetingFor, ABodyThatThrowsStopsTheLoopAndTheExceptionReachesTheCaller) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 2);
    tbb::task_arena arena(2);
    const std::size_t n = 100000;
    std::atomic<std::size_t> visited{0};
    std::atomic<int> otherChunks{0};
    bool caught = false;
    arena.execute([&] {
        try {
            meetingFor(n, 1, [&](const tbb::blocked_range<std::size_t>& r) {
                visited += r.size();
                if (tbb::this_task_arena::current_thread_index() == 0) {
                    // Thread 0 throws in its first chunk, once the other thread is at work
                    // (or after a second, if it never comes: a busy machine).
                    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(1);
                    while (otherChunks.load() == 0 && std::chrono::steady_clock::now() < until) std::this_thread::yield();
                    throw std::runtime_error("stop");
                }
                std::this_thread::sleep_for(std::chrono::milliseconds(1));
                ++otherChunks;
            });
        } catch (const std::runtime_error& e) {
            caught = std::string(e.what()) == "stop";
        }
    });
    EXPECT_TRUE(caught);
    // The other thread finishes the chunk it holds and takes no more: without the stop it would
    // go on through the whole rest (~90 chunks of 1 ms).
    EXPECT_LE(otherChunks.load(), 5);
    EXPECT_LT(visited.load(), n);
}

TEST(MeetingFor, WithTwoThreadsTheFirstTakesAPrefixAndTheSecondASuffix) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 2);
    tbb::task_arena arena(2);
    const std::size_t n = 400;
    for (int round = 0; round < 5; ++round) {
        std::vector<Visit> v;
        // Slow elements, so that the second thread joins in (it may not, on a busy machine:
        // then thread 0 takes everything, which is a prefix too).
        arena.execute([&] { v = visits(n, 2, std::chrono::microseconds(20)); });
        std::map<int, std::vector<std::pair<std::size_t, std::size_t>>> by;
        for (const Visit& x : v) by[x.thread].emplace_back(x.begin, x.end);
        ASSERT_LE(by.size(), 2u);
        for (auto& [thread, runs] : by) {
            ASSERT_TRUE(thread == 0 || thread == 1) << thread;
            std::sort(runs.begin(), runs.end());
            for (std::size_t i = 1; i < runs.size(); ++i)
                EXPECT_EQ(runs[i - 1].second, runs[i].first) << "thread " << thread << ": its chunks are not one run";
            if (thread == 0) {
                EXPECT_EQ(runs.front().first, 0u) << "thread 0 starts at the front";
            } else {
                EXPECT_EQ(runs.back().second, n) << "thread 1 starts at the back";
            }
        }
    }
}

}  // namespace
