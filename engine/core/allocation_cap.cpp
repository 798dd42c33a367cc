// SPDX-License-Identifier: Apache-2.0
#include "engine/core/allocation_cap.h"

#include <malloc.h>

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <new>

#if defined(__SANITIZE_THREAD__)
#define ENGINE_REPLACE_OPERATOR_NEW 0
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define ENGINE_REPLACE_OPERATOR_NEW 0
#endif
#endif
#ifndef ENGINE_REPLACE_OPERATOR_NEW
#define ENGINE_REPLACE_OPERATOR_NEW 1
#endif

namespace engine {

bool allocationCapsEnforced() noexcept { return ENGINE_REPLACE_OPERATOR_NEW != 0; }

namespace detail {
namespace {

struct CapState {
    std::size_t maxSingle = 0;
    std::int64_t maxLive = 0;
    std::int64_t live = 0;  ///< bytes this thread allocated and freed again in the scope (net)
    std::size_t refused = 0;
    bool tripped = false;
};

std::atomic<std::size_t> gSingleLimit{~std::size_t(0)};
thread_local CapState* tCap = nullptr;

}  // namespace

bool allowed(std::size_t size) noexcept {
    if (size > gSingleLimit.load(std::memory_order_relaxed)) return false;
    CapState* cap = tCap;
    if (!cap) return true;
    if (size > cap->maxSingle || cap->live + std::int64_t(size) > cap->maxLive) {
        if (!cap->tripped) cap->refused = size;
        cap->tripped = true;
        return false;
    }
    return true;
}

void* rawAllocate(std::size_t size, std::size_t alignment) noexcept {
    void* p = nullptr;
    if (alignment > alignof(std::max_align_t)) {
        if (::posix_memalign(&p, alignment, size ? size : 1) != 0) p = nullptr;
    } else {
        p = std::malloc(size ? size : 1);
    }
    if (p && tCap) tCap->live += std::int64_t(::malloc_usable_size(p));
    return p;
}

void* allocate(std::size_t size, std::size_t alignment) noexcept {
    return allowed(size) ? rawAllocate(size, alignment) : nullptr;
}

/// As the standard says: on failure call the new-handler until it gives up (it throws or there
/// is none); a request the limits refuse is not retried.
void* allocateOrThrow(std::size_t size, std::size_t alignment) {
    if (!allowed(size)) throw std::bad_alloc();
    for (;;) {
        if (void* p = rawAllocate(size, alignment)) return p;
        std::new_handler handler = std::get_new_handler();
        if (!handler) throw std::bad_alloc();
        handler();
    }
}

void release(void* p) noexcept {
    if (!p) return;
    if (CapState* cap = tCap) cap->live -= std::int64_t(::malloc_usable_size(p));
    std::free(p);
}

}  // namespace detail

using detail::CapState;
using detail::gSingleLimit;
using detail::tCap;

void setSingleAllocationLimit(std::size_t bytes) noexcept { gSingleLimit.store(bytes, std::memory_order_relaxed); }

AllocationCap::AllocationCap(std::size_t maxSingle, std::size_t maxLive) noexcept
    : mState(new (std::nothrow) CapState), mPrevious(tCap) {
    // (The state is allocated before the cap applies, so its own allocation is not counted.)
    auto* state = static_cast<CapState*>(mState);
    if (!state) return;  // no memory even for the counters: the read fails by itself
    state->maxSingle = maxSingle;
    state->maxLive = std::int64_t(maxLive > std::size_t(INT64_MAX) ? std::size_t(INT64_MAX) : maxLive);
    tCap = state;
}

AllocationCap::~AllocationCap() {
    tCap = static_cast<CapState*>(mPrevious);
    delete static_cast<CapState*>(mState);
}

AllocationCap AllocationCap::forFileOfSize(std::size_t fileBytes) noexcept {
    constexpr std::size_t MiB = std::size_t(1) << 20;
    const std::size_t bounded = fileBytes > (std::size_t(1) << 50) ? (std::size_t(1) << 50) : fileBytes;
    return AllocationCap(64 * MiB + bounded, 1024 * MiB + 64 * bounded);
}

bool AllocationCap::tripped() const noexcept { return mState && static_cast<CapState*>(mState)->tripped; }
std::size_t AllocationCap::refusedRequest() const noexcept {
    return mState ? static_cast<CapState*>(mState)->refused : 0;
}

}  // namespace engine

// The replaced global allocation functions (see allocation_cap.h): every form, so that each
// allocation and its release always meet (malloc/free underneath). Not under ThreadSanitizer:
// its runtime defines them itself (statically linked, so ours would be duplicates), and the caps
// then do not apply (allocationCapsEnforced() says so; the TSan run covers the parallel stages).
#if ENGINE_REPLACE_OPERATOR_NEW
using engine::detail::allocate;
using engine::detail::allocateOrThrow;
using engine::detail::release;
void* operator new(std::size_t n) { return allocateOrThrow(n, 0); }
void* operator new[](std::size_t n) { return allocateOrThrow(n, 0); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept { return allocate(n, 0); }
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { return allocate(n, 0); }
void* operator new(std::size_t n, std::align_val_t a) { return allocateOrThrow(n, std::size_t(a)); }
void* operator new[](std::size_t n, std::align_val_t a) { return allocateOrThrow(n, std::size_t(a)); }
void* operator new(std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept { return allocate(n, std::size_t(a)); }
void* operator new[](std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept { return allocate(n, std::size_t(a)); }
void operator delete(void* p) noexcept { release(p); }
void operator delete[](void* p) noexcept { release(p); }
void operator delete(void* p, std::size_t) noexcept { release(p); }
void operator delete[](void* p, std::size_t) noexcept { release(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { release(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { release(p); }
void operator delete(void* p, std::align_val_t) noexcept { release(p); }
void operator delete[](void* p, std::align_val_t) noexcept { release(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { release(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { release(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { release(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { release(p); }
#endif  // ENGINE_REPLACE_OPERATOR_NEW
