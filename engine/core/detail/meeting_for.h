// SPDX-License-Identifier: Apache-2.0
// A parallel loop whose threads keep the same part of a list from one call to the next.
#pragma once

#include <tbb/blocked_range.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/partitioner.h>
#include <tbb/task_arena.h>
#include <tbb/task_group.h>

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace engine::detail {

/// Calls body(tbb::blocked_range<std::size_t>) on disjoint ranges that cover [0, n), in
/// parallel. [0, n) is cut into ⌈P/2⌉ equal spans (P: the threads allowed, the arena's
/// concurrency within the global_control limit); in span i the
/// thread of arena index 2i takes chunks from the front and thread 2i + 1 from the back until
/// they meet, and a thread whose span is done helps with the others (from their front). Chunks
/// shrink as a span empties (an eighth of what is left, at least `minChunk`), so the threads
/// finish together. Why not tbb::parallel_for: there the split points, and so which thread
/// visits an element, change from one loop to the next; on a list in spatial order (the level
/// set's front leaves, in Morton order) each thread's share here is one or two contiguous runs
/// that stay on that thread from loop to loop except near the meeting points, so data one
/// loop writes is read by the next on the same core (on this machine's two vCPUs a cache line
/// passed between cores costs ~0.2 µs). Which thread visits an element never matters to a
/// correct body; the order of visits within a chunk is ascending. A body that throws stops the
/// loop (the other threads take no further chunk) and the exception reaches the caller.
template <class Body>
void meetingFor(std::size_t n, std::size_t minChunk, const Body& body) {
    const int threads = int(std::min<std::size_t>(std::size_t(tbb::this_task_arena::max_concurrency()),
                                                   tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism)));
    minChunk = std::max<std::size_t>(minChunk, 1);
    if (threads <= 1 || n <= minChunk) {
        if (n > 0) body(tbb::blocked_range<std::size_t>(0, n));
        return;
    }
    if (n >= (std::size_t(1) << 32)) {  // (the bounds are packed in 32 bits each)
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n), body);
        return;
    }
    struct alignas(64) Span {
        std::atomic<std::uint64_t> bounds;  ///< front (low 32 bits) and back (high 32 bits), [front, back)
    };
    const int spanCount = (threads + 1) / 2;
    std::vector<Span> spans(static_cast<std::size_t>(spanCount));
    for (int i = 0; i < spanCount; ++i) {
        const std::uint64_t lo = n * std::size_t(i) / std::size_t(spanCount);
        const std::uint64_t hi = n * std::size_t(i + 1) / std::size_t(spanCount);
        spans[std::size_t(i)].bounds.store(lo | (hi << 32), std::memory_order_relaxed);
    }
    // One chunk of `span` from its front or its back; false once the span is empty.
    const auto claim = [minChunk](Span& span, bool fromBack, std::size_t& begin, std::size_t& end) {
        std::uint64_t v = span.bounds.load(std::memory_order_relaxed);
        for (;;) {
            const std::uint64_t lo = v & 0xffffffffu, hi = v >> 32;
            if (lo >= hi) return false;
            const std::uint64_t left = hi - lo;
            const std::uint64_t take = std::min<std::uint64_t>(left, std::max<std::uint64_t>(minChunk, left / 8));
            const std::uint64_t next = fromBack ? (lo | ((hi - take) << 32)) : ((lo + take) | (hi << 32));
            if (span.bounds.compare_exchange_weak(v, next, std::memory_order_acq_rel, std::memory_order_relaxed)) {
                begin = std::size_t(fromBack ? hi - take : lo);
                end = std::size_t(fromBack ? hi : lo + take);
                return true;
            }
        }
    };
    tbb::parallel_for(
        0, threads,
        [&](int lane) {
            int me = tbb::this_task_arena::current_thread_index();
            me = me < 0 ? lane : me % threads;
            const int own = me / 2;
            // A body that throws cancels the loop's task group: the others stop at their next chunk.
            const auto going = [] { return !tbb::is_current_task_group_canceling(); };
            std::size_t begin = 0, end = 0;
            while (going() && claim(spans[std::size_t(own)], me % 2 == 1, begin, end))
                body(tbb::blocked_range<std::size_t>(begin, end));
            for (int d = 1; d < spanCount; ++d) {
                Span& other = spans[std::size_t((own + d) % spanCount)];
                while (going() && claim(other, false, begin, end)) body(tbb::blocked_range<std::size_t>(begin, end));
            }
        },
        tbb::static_partitioner());
}

}  // namespace engine::detail
