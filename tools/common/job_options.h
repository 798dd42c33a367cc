// SPDX-License-Identifier: Apache-2.0
// Options shared by the commands that run the pipeline (cut, extract, run …).
#pragma once

#include "engine/cutting/cutting_plane.h"
#include "engine/pipeline/pipeline.h"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <string>
#include <utility>
#include <vector>

namespace tools {

/// --ct, --threshold, --voxel-size, --series.
struct CtOptions {
    std::string ct;
    double threshold = 0.0;
    double voxelSize = 0.0;
    std::string series;
    void add(CLI::App& sub);
    engine::VolumeJob job() const;
};

/// The two picks in any of their forms.
struct PickOptions {
    std::vector<double> start, end;
    bool ras = false;
    std::string picksFile;
    long long startTriangle = -1, endTriangle = -1;
    void add(CLI::App& sub);
    /// @throw UsageError if not exactly one form is given.
    void check() const;
    /// LPS start and end points.
    std::pair<engine::Vec3d, engine::Vec3d> resolve(const engine::VolumeStages& volume, float threshold) const;
    nlohmann::json describe() const;
};

/// --hole-diameter, --plane-search, --search-radius.
struct CutOptions {
    double holeDiameter = 0.0;
    std::string planeSearch = "refined";
    double searchRadius = 50.0;
    void add(CLI::App& sub);
    engine::CuttingParams params() const;
};

/// --normal-alignment, --speed, --tau-max, --support-threshold, --normal-radius, --max-iterations,
/// --snapshot-every, --engine (δ comes from --hole-diameter).
struct FrontOptions {
    double normalAlignment = 0.5;
    double speed = 0.0;
    int tauMax = -1;
    double supportThreshold = 0.25;
    double normalRadius = 0.0;  ///< mm; 0: the default (0.75 δ, 2–4 voxels)
    int maxIterations = 0;
    int snapshotEvery = 0;
    std::string engine = "sparse";
    void add(CLI::App& sub);
    engine::OuterFrontParams params(double holeDiameterMm) const;
    engine::FrontEngine which() const;
};

nlohmann::json toJson(const engine::OuterFrontResult& front);

/// The report's warning for a leak: code "front_leak", where, and the δ that would bridge it.
nlohmann::json frontLeakWarning(const engine::FrontLeak& leak, double holeDiameterMm, double boneWidthMm);
/// The `bone_eroded` warning: the level set cut away more than kErodedRegionWarning of M;
/// `leaked`: after the front entered the bone (front_leak), whose remedy then applies.
nlohmann::json boneErodedWarning(const engine::BoneErosion& erosion, const engine::ResolvedFrontParams& p,
                                 bool leaked);
/// The `thin_wall` warning: the bone under R is thinner than kThinWallVoxels voxels.
nlohmann::json thinWallWarning(const engine::WallThickness& wall, double voxelMm);

nlohmann::json toJson(const engine::CutResult& cut, const engine::CuttingParams& params,
                      const openvdb::math::Transform& xform);
/// The report's timing sections: `stages` (per stage: seconds, peak RSS) and `runtime` (the
/// conditions to read them with: threads, and how malloc was set up).
void putTimings(nlohmann::json& report, const engine::StageLog& log);

}  // namespace tools
