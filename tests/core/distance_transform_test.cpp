// SPDX-License-Identifier: Apache-2.0
#include "engine/core/distance_transform.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

using namespace engine;

namespace {

TEST(DistanceTransform, MatchesBruteForceOnRandomSets) {
    const CoordBBox box(Coord(-3, 2, 5), Coord(9, 12, 20));  // 13 x 11 x 16, not cubic
    std::mt19937 rng(7);
    for (const double density : {0.002, 0.02, 0.3}) {
        std::bernoulli_distribution pick(density);
        std::vector<Coord> set;
        for (auto it = box.begin(); it; ++it)
            if (pick(rng)) set.push_back(*it);
        const auto in = [&](const Coord& c) {
            for (const Coord& s : set)
                if (s == c) return true;
            return false;
        };
        const DenseField d = squaredDistanceToSet(box, in);
        for (auto it = box.begin(); it; ++it) {
            float best = std::numeric_limits<float>::infinity();
            for (const Coord& s : set) best = std::min(best, float((s - *it).asVec3d().lengthSqr()));
            ASSERT_EQ(d.at(*it), best) << "at " << *it << ", density " << density;
        }
    }
}

TEST(DistanceTransform, MatchesBruteForceOnABoxLargeEnoughForTheParallelPasses) {
    const CoordBBox box(Coord(-40, 3, 0), Coord(29, 66, 59));  // 70 x 64 x 60 ≥ 2^18 voxels
    ASSERT_GE(box.volume(), std::uint64_t(1) << 18);
    std::mt19937 rng(11);
    std::vector<Coord> set;
    for (int i = 0; i < 40; ++i)
        set.push_back(Coord(std::uniform_int_distribution<int>(box.min().x(), box.max().x())(rng),
                            std::uniform_int_distribution<int>(box.min().y(), box.max().y())(rng),
                            std::uniform_int_distribution<int>(box.min().z(), box.max().z())(rng)));
    const DenseField d = squaredDistanceToSet(box, [&](const Coord& c) {
        return std::find(set.begin(), set.end(), c) != set.end();
    });
    for (auto it = box.begin(); it; ++it) {
        float best = std::numeric_limits<float>::infinity();
        for (const Coord& s : set) best = std::min(best, float((s - *it).asVec3d().lengthSqr()));
        ASSERT_EQ(d.at(*it), best) << "at " << *it;
    }
}

TEST(DistanceTransform, EmptySetIsInfiniteEverywhere) {
    const CoordBBox box(Coord(0), Coord(4));
    const DenseField d = squaredDistanceToSet(box, [](const Coord&) { return false; });
    for (float v : d.values) EXPECT_TRUE(std::isinf(v));
}

}  // namespace
