// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <cstddef>
#include <string>

namespace engine {

/// @brief An output file or folder that appears under its final name only when complete.
///
/// Writers write to `tempPath()` (a hidden sibling of the final path); `commit()` renames it
/// into place. If the object is destroyed without `commit()` (an exception, a cancel), the
/// temporary is removed, so a failed run leaves no partial output behind.
class StagedOutput {
public:
    enum class Kind { File, Directory };
    /// @throw IoError if `finalPath` exists and `overwrite` is false, or its folder is missing.
    StagedOutput(const std::string& finalPath, Kind kind, bool overwrite = false);
    ~StagedOutput();
    StagedOutput(const StagedOutput&) = delete;
    StagedOutput& operator=(const StagedOutput&) = delete;

    const std::string& tempPath() const { return mTemp; }
    const std::string& finalPath() const { return mFinal; }
    /// @throw IoError if the rename fails.
    void commit();

private:
    std::string mFinal;
    std::string mTemp;
    Kind mKind;
    bool mOverwrite;
    bool mCommitted = false;
};

/// @brief Remove the temporaries of every live, uncommitted StagedOutput of this process (for a
/// watchdog that has to end the process at once, e.g. a second Ctrl-C or a stage that does not
/// stop in time). Not async-signal-safe: call it from a normal thread. Returns how many it removed.
std::size_t removeAllStagedOutputs() noexcept;

}  // namespace engine
