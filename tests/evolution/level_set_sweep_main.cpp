// SPDX-License-Identifier: Apache-2.0
// level_set_sweep: runs the level-set sweep's cases (tests/support/level_set_case.h) and prints
// one tab-separated row per case. scripts/level_set_sweep.py runs it in shards and writes the
// table and the plot in docs/.
//   level_set_sweep [--shard I/N] [--threads T] [--filter TEXT] [--engine sparse|dense]
//                   [--normal-radius MM] [--delta MM] [--tube-radius MM] [--defect MM] [--canal-offset MM] [--voxel-size MM] [--diagnose] [--list]
// --normal-radius and --delta override the cases' level-set parameters (for experiments).
// --diagnose prints, for each case, where the points that left the inside after the landing lie.
#include "tests/support/level_set_case.h"

#include <openvdb/openvdb.h>
#include <tbb/global_control.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <memory>
#include <string>

int main(int argc, char** argv) {
    int shard = 0, shards = 1, threads = 0;
    std::string filter;
    bool list = false, diagnose = false;
    double normalRadius = 0.0, delta = 0.0, radius = 0.0, defect = 0.0, canalOffset = 0.0, voxelSize = 0.0;
    engine::FrontEngine which = engine::FrontEngine::Sparse;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        const auto value = [&]() -> std::string {
            if (i + 1 >= argc) {
                std::cerr << "level_set_sweep: " << a << " needs a value\n";
                std::exit(2);
            }
            return argv[++i];
        };
        if (a == "--shard") {
            const std::string v = value();
            if (std::sscanf(v.c_str(), "%d/%d", &shard, &shards) != 2 || shards < 1 || shard < 0 || shard >= shards) {
                std::cerr << "level_set_sweep: --shard expects I/N with 0 <= I < N, got " << v << "\n";
                return 2;
            }
        } else if (a == "--threads") {
            threads = std::atoi(value().c_str());
        } else if (a == "--filter") {
            filter = value();
        } else if (a == "--engine") {
            const std::string v = value();
            if (v == "dense")
                which = engine::FrontEngine::DenseReference;
            else if (v != "sparse") {
                std::cerr << "level_set_sweep: --engine must be sparse or dense, got " << v << "\n";
                return 2;
            }
        } else if (a == "--normal-radius") {
            normalRadius = std::atof(value().c_str());
        } else if (a == "--delta") {
            delta = std::atof(value().c_str());
        } else if (a == "--tube-radius") {
            radius = std::atof(value().c_str());
        } else if (a == "--defect") {
            defect = std::atof(value().c_str());
        } else if (a == "--canal-offset") {
            canalOffset = std::atof(value().c_str());
        } else if (a == "--voxel-size") {  // the CT resampled to this (ctfix's --voxel-size)
            voxelSize = std::atof(value().c_str());
        } else if (a == "--diagnose") {
            diagnose = true;
        } else if (a == "--list") {
            list = true;
        } else {
            std::cerr << "usage: level_set_sweep [--shard I/N] [--threads T] [--filter TEXT] [--engine sparse|dense] [--normal-radius MM] [--delta MM] [--tube-radius MM] [--defect MM] [--canal-offset MM] [--voxel-size MM] [--diagnose] [--list]\n";
            return 2;
        }
    }
    openvdb::initialize();
    std::unique_ptr<tbb::global_control> limit;
    if (threads > 0) limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, threads);
    auto cases = testing_support::fullSweep();
    if (normalRadius > 0.0)
        for (auto& c : cases) c.normalRadiusMm = normalRadius;
    if (delta > 0.0)
        for (auto& c : cases) c.deltaMm = delta;
    if (radius > 0.0)
        for (auto& c : cases) c.tubeRadiusMm = radius;
    if (defect > 0.0)
        for (auto& c : cases) c.defectsMm = {defect};
    if (canalOffset > 0.0)
        for (auto& c : cases) c.canalOffsetMm = canalOffset;
    if (voxelSize > 0.0)
        for (auto& c : cases) c.resampleMm = voxelSize;
    if (!list) std::cout << testing_support::LevelSetVerdict::header() << std::endl;
    int failed = 0;
    for (std::size_t i = 0; i < cases.size(); ++i) {
        if (int(i % std::size_t(shards)) != shard) continue;
        if (!filter.empty() && cases[i].name().find(filter) == std::string::npos) continue;
        if (list) {
            std::cout << cases[i].name() << "\n";
            continue;
        }
        try {
            const auto v = testing_support::runLevelSetCase(cases[i], which, diagnose);
            failed += !v.failures().empty();
            std::cout << v.row() << std::endl;
        } catch (const std::exception& e) {
            ++failed;
            std::cout << cases[i].name() << "\terror: " << e.what() << std::endl;
        }
    }
    return failed > 0 ? 1 : 0;
}
