// SPDX-License-Identifier: Apache-2.0
#include "engine/core/allocation_cap.h"

#include <gtest/gtest.h>

#include <cstddef>
#include <new>
#include <thread>
#include <vector>

using engine::AllocationCap;

namespace {
constexpr std::size_t KiB = 1024, MiB = 1024 * KiB;

// Calls of ::operator new itself: the compiler may not elide them (it may elide new-expressions).
bool canAllocate(std::size_t n) {
    try {
        void* p = ::operator new(n);
        ::operator delete(p);
        return true;
    } catch (const std::bad_alloc&) {
        return false;
    }
}
}  // namespace

TEST(AllocationCap, RefusesASingleRequestBeyondItsBoundAndSaysSo) {
    if (!engine::allocationCapsEnforced()) GTEST_SKIP() << "ThreadSanitizer owns operator new";
    ASSERT_TRUE(canAllocate(2 * MiB));
    {
        AllocationCap cap(1 * MiB, 64 * MiB);
        EXPECT_TRUE(canAllocate(512 * KiB));
        EXPECT_FALSE(cap.tripped());
        EXPECT_FALSE(canAllocate(2 * MiB));
        EXPECT_TRUE(cap.tripped());
        EXPECT_EQ(cap.refusedRequest(), 2 * MiB);
        // The nothrow forms answer nullptr instead.
        EXPECT_EQ(::operator new(3 * MiB, std::nothrow), nullptr);
    }
    EXPECT_TRUE(canAllocate(2 * MiB));  // the bound ends with the scope
}

TEST(AllocationCap, BoundsWhatIsHeldAtOnceNotWhatPassesThrough) {
    if (!engine::allocationCapsEnforced()) GTEST_SKIP() << "ThreadSanitizer owns operator new";
    AllocationCap cap(1 * MiB, 4 * MiB);
    for (int i = 0; i < 64; ++i) ASSERT_TRUE(canAllocate(768 * KiB)) << i;  // 48 MiB in all, freed each time
    EXPECT_FALSE(cap.tripped());
    std::vector<void*> held;
    bool refused = false;
    for (int i = 0; i < 16 && !refused; ++i) {
        try {
            held.push_back(::operator new(768 * KiB));
        } catch (const std::bad_alloc&) {
            refused = true;
        }
    }
    for (void* p : held) ::operator delete(p);
    EXPECT_TRUE(refused);
    EXPECT_TRUE(cap.tripped());
    EXPECT_GE(held.size(), 4u);  // 4 MiB hold at least five blocks of 768 KiB
    EXPECT_LE(held.size(), 6u);
}

TEST(AllocationCap, AppliesToTheCallingThreadOnlyAndNests) {
    if (!engine::allocationCapsEnforced()) GTEST_SKIP() << "ThreadSanitizer owns operator new";
    AllocationCap outer(8 * MiB, 64 * MiB);
    bool otherThread = false;
    std::thread([&] { otherThread = canAllocate(16 * MiB); }).join();
    EXPECT_TRUE(otherThread);
    EXPECT_FALSE(canAllocate(16 * MiB));
    {
        AllocationCap inner(1 * MiB, 64 * MiB);
        EXPECT_FALSE(canAllocate(2 * MiB));
        EXPECT_TRUE(inner.tripped());
    }
    EXPECT_TRUE(canAllocate(2 * MiB));  // the outer bound again
}

TEST(AllocationCap, TheProcessWideLimitRefusesEveryThread) {
    if (!engine::allocationCapsEnforced()) GTEST_SKIP() << "ThreadSanitizer owns operator new";
    engine::setSingleAllocationLimit(4 * MiB);
    bool otherThread = true;
    std::thread([&] { otherThread = canAllocate(8 * MiB); }).join();
    const bool here = canAllocate(8 * MiB);
    engine::setSingleAllocationLimit(~std::size_t(0));
    EXPECT_FALSE(otherThread);
    EXPECT_FALSE(here);
    EXPECT_TRUE(canAllocate(8 * MiB));
}
