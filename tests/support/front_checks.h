// SPDX-License-Identifier: Apache-2.0
// Checks on level-set results shared by the unit tests and the sweep tests.
#pragma once

#include "engine/evolution/outer_front.h"

#include <gtest/gtest.h>

namespace testing_support {

/// Voxels that differ between two masks.
inline std::size_t maskDifferences(const engine::MaskGrid& a, const engine::MaskGrid& b) {
    std::size_t n = 0;
    auto bAcc = b.getConstAccessor();
    for (auto it = a.cbeginValueOn(); it; ++it) n += !bAcc.isValueOn(it.getCoord());
    auto aAcc = a.getConstAccessor();
    for (auto it = b.cbeginValueOn(); it; ++it) n += !aAcc.isValueOn(it.getCoord());
    return n;
}

/// The same evolution: iterations, per-step history, φ(0) (where both made it), inside, front,
/// and φ and τ on the front.
inline void expectSameEvolution(const engine::OuterFrontResult& a, const engine::OuterFrontResult& b) {
    EXPECT_EQ(a.iterations, b.iterations);
    EXPECT_EQ(a.converged, b.converged);
    ASSERT_EQ(a.history.size(), b.history.size());
    for (std::size_t i = 0; i < a.history.size(); ++i) {
        ASSERT_EQ(a.history[i].front, b.history[i].front) << "step " << i;
        ASSERT_EQ(a.history[i].flipped, b.history[i].flipped) << "step " << i;
        ASSERT_EQ(a.history[i].waiting, b.history[i].waiting) << "step " << i;
        ASSERT_EQ(a.history[i].frontWatched, b.history[i].frontWatched) << "step " << i;
        ASSERT_EQ(a.history[i].flippedWatched, b.history[i].flippedWatched) << "step " << i;
    }
    ASSERT_EQ(bool(a.phiInitial), bool(b.phiInitial));
    if (a.phiInitial) {
        EXPECT_EQ(a.phiInitial->activeVoxelCount(), b.phiInitial->activeVoxelCount());
        auto phi0B = b.phiInitial->getConstAccessor();
        for (auto it = a.phiInitial->cbeginValueOn(); it; ++it) {
            ASSERT_TRUE(phi0B.isValueOn(it.getCoord())) << it.getCoord();
            ASSERT_EQ(*it, phi0B.getValue(it.getCoord())) << it.getCoord();
        }
    }
    EXPECT_EQ(maskDifferences(*a.inside, *b.inside), 0u) << "sign of φ differs";
    EXPECT_EQ(maskDifferences(*a.front, *b.front), 0u);
    auto tauB = b.tau->getConstAccessor();
    auto phiB = b.phi->getConstAccessor();
    auto phiA = a.phi->getConstAccessor();
    for (auto it = a.front->cbeginValueOn(); it; ++it) {
        ASSERT_EQ(a.tau->tree().getValue(it.getCoord()), tauB.getValue(it.getCoord())) << it.getCoord();
        ASSERT_EQ(phiA.getValue(it.getCoord()), phiB.getValue(it.getCoord())) << it.getCoord();
    }
}

}  // namespace testing_support
