// SPDX-License-Identifier: Apache-2.0
// Shared helpers for the test suite: phantoms, temporary folders, thread limits, checks.
#pragma once

#include "engine/core/grid_types.h"
#include "engine/core/mesh.h"
#include "engine/io/ct_volume.h"
#include "engine/phantom/phantom.h"

#include <nlohmann/json.hpp>
#include <tbb/global_control.h>

#include <memory>
#include <string>

namespace testing_support {

/// A fresh temporary folder, removed with its contents at the end of the scope.
class TempDir {
public:
    TempDir();
    ~TempDir();
    const std::string& path() const { return mPath; }
    std::string file(const std::string& name) const { return mPath + "/" + name; }

private:
    std::string mPath;
};

/// Limits TBB to `n` threads for the scope.
class ThreadLimit {
public:
    explicit ThreadLimit(std::size_t n) : mControl(tbb::global_control::max_allowed_parallelism, n) {}

private:
    tbb::global_control mControl;
};

/// A preset phantom with `dims` voxels of `spacing` mm.
engine::PhantomParams presetParams(const std::string& preset, std::int64_t nx, std::int64_t ny,
                                   std::int64_t nz, const engine::Vec3d& spacing);

/// Load a phantom straight into a CT grid (no file).
engine::CtGrid::Ptr loadPhantom(engine::Phantom& phantom, const engine::CtLoadParams& params = {});

/// Number of voxels that differ in activity or value between two grids (0 = identical).
std::size_t countDifferences(const engine::CtGrid& a, const engine::CtGrid& b);

/// Suggested bone threshold of a phantom: midway between soft tissue and bone.
float suggestedThreshold(const engine::PhantomParams& p);

/// Run the ctfix binary with arguments; returns the exit code, and stderr text in `err`.
int runCtfix(const std::string& args, std::string* out = nullptr, std::string* err = nullptr);

/// A JSON file, parsed.
nlohmann::json readJson(const std::string& path);
/// A file's bytes ("" if unreadable).
std::string readBytes(const std::string& path);
/// The number after "`label` :" in a tool's text report (admesh's statistics); a failed
/// expectation and −1 if the report has none.
double reportNumber(const std::string& report, const std::string& label);
/// A JSON array of three numbers as "x,y,z".
std::string commaTriple(const nlohmann::json& v);
/// The pipeline arguments for a phantom `ctfix phantom` wrote to `ct` (with `ct`.json):
/// " --ct … --threshold … --hole-diameter … --start=… --end=…", from its suggested values.
std::string suggestedPipelineArgs(const std::string& ct);

/// True if a path exists.
bool exists(const std::string& path);
/// Files and folders directly inside `dir`, hidden ones included.
std::size_t entriesIn(const std::string& dir);

}  // namespace testing_support
