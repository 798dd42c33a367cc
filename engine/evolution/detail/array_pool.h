// SPDX-License-Identifier: Apache-2.0
// Fixed-size arrays for the level set's leaf states, handed out and taken back by any thread.
#pragma once

#include <tbb/enumerable_thread_specific.h>

#include <cstddef>
#include <memory>
#include <mutex>
#include <vector>

namespace engine::detail {

/// Arrays of `N` values of `T` (uninitialised) for the leaves that join and leave the front,
/// from any thread, without a lock on the common path and without `malloc` per array.
///
/// Why: with glibc's malloc, an array freed by the thread that did not allocate it goes back to
/// the other thread's arena under that arena's lock. In the level set the leaves that join the
/// front on one thread leave it, steps later, on either, so every step's join waited on the
/// arena locks (futex calls; 'join: new points' ran slower with 2 threads than with 1).
///
/// Each thread keeps its own free list. It refills from a shared depot (under a mutex, `kBatch`
/// arrays at a time), and only when the depot is empty are new arrays made (`kBatch` in one
/// chunk of at most 120 KiB: below glibc's mmap threshold, so the chunks are heap memory that
/// later allocations reuse once the pool is gone, not mappings returned to the system). A thread whose list grows to 2 `kBatch` moves `kBatch` of them to the depot. So the
/// arrays made never exceed the most ever in use plus 2 `kBatch` per thread: a thread that
/// mostly frees cannot make the other one mint arrays without end. Memory goes back when the
/// pool is destroyed: the arrays must not outlive it.
template <typename T, std::size_t N>
class ArrayPool {
public:
    static constexpr std::size_t kChunkBytes = 120 * 1024;
    static constexpr std::size_t kBatch = N * sizeof(T) >= kChunkBytes ? 1 : kChunkBytes / (N * sizeof(T));

    ArrayPool() = default;
    ArrayPool(const ArrayPool&) = delete;
    ArrayPool& operator=(const ArrayPool&) = delete;

    T* take() {
        std::vector<T*>& free = mLocal.local();
        if (free.empty()) refill(free);
        T* p = free.back();
        free.pop_back();
        return p;
    }

    /// Takes back an array of this pool (null is ignored).
    void give(T* p) {
        if (!p) return;
        std::vector<T*>& free = mLocal.local();
        free.push_back(p);
        if (free.size() < 2 * kBatch) return;
        const std::lock_guard<std::mutex> lock(mMutex);
        mDepot.insert(mDepot.end(), free.end() - kBatch, free.end());
        free.resize(free.size() - kBatch);
    }

    /// Arrays made so far (in use or free).
    std::size_t made() const {
        const std::lock_guard<std::mutex> lock(mMutex);
        return mChunks.size() * kBatch;
    }

private:
    void refill(std::vector<T*>& free) {
        const std::lock_guard<std::mutex> lock(mMutex);
        if (!mDepot.empty()) {
            const std::size_t n = mDepot.size() < kBatch ? mDepot.size() : kBatch;
            free.insert(free.end(), mDepot.end() - std::ptrdiff_t(n), mDepot.end());
            mDepot.resize(mDepot.size() - n);
            return;
        }
        std::unique_ptr<T[]> made(new T[N * kBatch]);
        mChunks.push_back(std::move(made));  // (if this throws, `made` frees the chunk)
        T* chunk = mChunks.back().get();
        for (std::size_t i = kBatch; i-- > 0;) free.push_back(chunk + i * N);
    }

    tbb::enumerable_thread_specific<std::vector<T*>> mLocal;
    mutable std::mutex mMutex;
    std::vector<T*> mDepot;                     ///< under mMutex
    std::vector<std::unique_ptr<T[]>> mChunks;  ///< under mMutex
};

}  // namespace engine::detail
