// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/core/atomic_output.h"

#include <memory>
#include <string>
#include <vector>

namespace tools {

/// @brief All outputs of one command, written under temporary names and moved into place
/// together at the end. On any error (or Ctrl-C) nothing is left behind; inputs are never
/// overwritten; existing outputs are refused unless `force`.
class OutputSet {
public:
    explicit OutputSet(bool force) : mForce(force) {}
    /// Register an input so that no output may take its place.
    void protectInput(const std::string& path);
    /// Reserve an output; returns the temporary path to write to.
    /// @throw engine::IoError if the output would replace an input, or exists and !force.
    std::string add(const std::string& finalPath,
                    engine::StagedOutput::Kind kind = engine::StagedOutput::Kind::File);
    void commitAll();

private:
    bool mForce;
    std::vector<std::string> mInputs;
    std::vector<std::unique_ptr<engine::StagedOutput>> mOutputs;
};

}  // namespace tools
