// SPDX-License-Identifier: Apache-2.0
// Disjoint sets over 0..n−1 with path halving (mesh components, flat faces).
#pragma once

#include <algorithm>
#include <cstdint>
#include <numeric>
#include <vector>

namespace engine::detail {

struct UnionFind {
    std::vector<std::uint32_t> parent;
    explicit UnionFind(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0u); }
    std::uint32_t find(std::uint32_t x) {
        while (parent[x] != x) x = parent[x] = parent[parent[x]];
        return x;
    }
    /// Joins the sets of a and b; the smaller root stays the root, so roots do not depend on
    /// the order of the joins.
    void unite(std::uint32_t a, std::uint32_t b) {
        a = find(a);
        b = find(b);
        if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
};

}  // namespace engine::detail
