// SPDX-License-Identifier: Apache-2.0
#include "engine/io/library_setup.h"

#include <gtest/gtest.h>

int main(int argc, char** argv) {
    engine::initializeLibraries();
    ::testing::InitGoogleTest(&argc, argv);
    return RUN_ALL_TESTS();
}
