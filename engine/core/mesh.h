// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <openvdb/Types.h>

#include <cstdint>
#include <memory>
#include <vector>

namespace engine {

/// An allocator whose resize() leaves new elements default-initialised (not zeroed), so that
/// large meshes are first touched by the threads that fill them, in parallel.
template <typename T>
struct DefaultInitAllocator : std::allocator<T> {
    template <typename U>
    struct rebind {
        using other = DefaultInitAllocator<U>;
    };
    using std::allocator<T>::allocator;
    template <typename U>
    void construct(U* p) noexcept(std::is_nothrow_default_constructible_v<U>) {
        ::new (static_cast<void*>(p)) U;
    }
    template <typename U, typename... Args>
    void construct(U* p, Args&&... args) {
        ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
    }
};

/// A vector for bulk mesh data (see DefaultInitAllocator).
template <typename T>
using BulkVector = std::vector<T, DefaultInitAllocator<T>>;

/// @brief An indexed triangle mesh in world units (LPS mm). Triangles are oriented
/// counter-clockwise seen from outside (right-hand normal points out of the solid).
/// Points are single precision, as in STL: 2e-5 mm resolution at 300 mm from the origin.
struct Mesh {
    BulkVector<openvdb::Vec3f> points;
    BulkVector<openvdb::Vec3I> triangles;

    std::size_t numTriangles() const { return triangles.size(); }
    bool empty() const { return triangles.empty(); }
};

}  // namespace engine
