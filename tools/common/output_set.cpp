// SPDX-License-Identifier: Apache-2.0
#include "tools/common/output_set.h"

#include "engine/core/errors.h"
#include "tools/common/console_progress.h"

#include <filesystem>

namespace fs = std::filesystem;

namespace tools {

namespace {
std::string canonical(const std::string& p) {
    std::error_code ec;
    const fs::path c = fs::weakly_canonical(fs::absolute(p, ec), ec);
    return ec ? p : c.string();
}
}  // namespace

void OutputSet::protectInput(const std::string& path) { mInputs.push_back(canonical(path)); }

std::string OutputSet::add(const std::string& finalPath, engine::StagedOutput::Kind kind) {
    const std::string c = canonical(finalPath);
    for (const auto& in : mInputs) {
        if (in == c || in.rfind(c + "/", 0) == 0)
            throw engine::IoError(finalPath, "is an input of this command; refusing to overwrite it");
    }
    for (const auto& out : mOutputs)
        if (canonical(out->finalPath()) == c)
            throw engine::IoError(finalPath, "named twice as an output");
    std::error_code ec;
    if (!mForce && fs::exists(fs::path(finalPath), ec))
        throw engine::IoError(finalPath, "already exists; refusing to overwrite it (--force replaces it)");
    mOutputs.push_back(std::make_unique<engine::StagedOutput>(finalPath, kind, mForce));
    return mOutputs.back()->tempPath();
}

void OutputSet::commitAll() {
    throwIfStopSignal("write");  // a Ctrl-C or the memory limit during the last stage: no outputs
    std::vector<engine::StagedOutput*> all;
    for (auto& out : mOutputs) all.push_back(out.get());
    engine::commitTogether(all);  // all outputs or none
}

}  // namespace tools
