// SPDX-License-Identifier: Apache-2.0
#include "bench/support/bench_support.h"

#include "engine/io/ct_writer.h"

#include <cstdlib>
#include <filesystem>

namespace bench_support {

engine::PhantomParams phantomParams(int n) {
    const std::int64_t dims[3] = {n, n, n};
    return engine::phantomPreset("long-bone", dims, engine::Vec3d(0.5));
}

float phantomThreshold() {
    const engine::PhantomParams p = phantomParams(64);
    return 0.5f * (p.boneHu + p.softTissueHu);
}

std::string phantomNifti(int n) {
    const char* env = std::getenv("CTFIX_BENCH_CACHE");
    const std::string dir = env ? env : "/tmp/ctfix-bench";
    std::filesystem::create_directories(dir);
    const std::string path = dir + "/long-bone-" + std::to_string(n) + ".nii";
    if (!std::filesystem::exists(path)) {
        engine::Phantom phantom(phantomParams(n));
        engine::writeCtVolume(path, engine::CtFormat::Nifti, phantom);
    }
    return path;
}

}  // namespace bench_support
