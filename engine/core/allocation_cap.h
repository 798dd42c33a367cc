// SPDX-License-Identifier: Apache-2.0
#pragma once
/// @file allocation_cap.h
/// @brief Bounds on what `operator new` may hand out, so that a damaged file whose size fields
/// claim gigabytes is refused instead of being allocated (and zero-filled) first.
///
/// The engine replaces the global `operator new` / `operator delete` (every form, all on
/// malloc/free; allocation_cap.cpp). They behave as the standard ones, with two additions:
/// - a process-wide limit on a single request (`setSingleAllocationLimit`, default: none), which
///   the fuzz harness uses to make a request beyond any memory a `std::bad_alloc` as in a release
///   build rather than a sanitizer abort;
/// - `AllocationCap`, a scope that bounds the calling thread's requests while a third-party
///   reader (OpenVDB's) parses a file: one request at most `maxSingle` bytes, the bytes it holds
///   at once at most `maxLive`. A request beyond them is a `std::bad_alloc`, and `tripped()` says
///   that the cap, not the machine, refused it.
#include <cstddef>

namespace engine {

void setSingleAllocationLimit(std::size_t bytes) noexcept;

/// False in ThreadSanitizer builds, whose runtime owns operator new: there the limits and caps
/// below are bookkeeping only and refuse nothing.
bool allocationCapsEnforced() noexcept;

class AllocationCap {
public:
    AllocationCap(std::size_t maxSingle, std::size_t maxLive) noexcept;
    ~AllocationCap();
    AllocationCap(const AllocationCap&) = delete;
    AllocationCap& operator=(const AllocationCap&) = delete;

    /// The cap that fits a file of `fileBytes` that is read into a sparse tree: a single request
    /// of at most 64 MiB + the file size (an OpenVDB file holds nothing larger than a node's
    /// buffers, a metadata string or a compressed block, each at most the file); at most
    /// 1 GiB + 64 × the file size held at once (a Blosc-compressed leaf of a constant expands
    /// about 17×, temporaries of the read included).
    static AllocationCap forFileOfSize(std::size_t fileBytes) noexcept;

    bool tripped() const noexcept;
    /// The first request the cap refused (bytes), 0 if none.
    std::size_t refusedRequest() const noexcept;

private:
    void* mState;     ///< this scope's counters (allocation_cap.cpp)
    void* mPrevious;  ///< the enclosing scope's, restored at the end
};

}  // namespace engine
