// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <cstddef>
#include <string>
#include <vector>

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
    /// Move the finished output into place (same as commitTogether({this})).
    /// @throw IoError if the rename fails; then nothing has changed on disk.
    void commit();

private:
    std::string mFinal;
    std::string mTemp;
    Kind mKind;
    bool mOverwrite;
    bool mCommitted = false;
    friend void commitTogether(const std::vector<StagedOutput*>& outputs);
};

/// @brief Move several finished outputs into place as one transaction: either all of them
/// appear under their final names or none does, and outputs replaced with `overwrite` are
/// restored if a later one fails. Existing outputs are moved aside first (to hidden
/// `.replaced-*` siblings, removed at the end); each rename refuses to replace a path that
/// appeared since the output was staged (RENAME_NOREPLACE), so a file someone else created in
/// the meantime is never overwritten.
/// @throw IoError naming the output that could not be moved, after rolling back the others.
void commitTogether(const std::vector<StagedOutput*>& outputs);

/// @brief `text` with every temporary name of a StagedOutput (`…/.partial-<pid>-<n>-name`)
/// replaced by its final name (`…/name`), for messages shown to users.
std::string withFinalOutputNames(const std::string& text);

/// @brief Remove the temporaries of every live, uncommitted StagedOutput of this process (for a
/// watchdog that has to end the process at once, e.g. a second Ctrl-C or a stage that does not
/// stop in time). Not async-signal-safe: call it from a normal thread. Returns how many it removed.
std::size_t removeAllStagedOutputs() noexcept;

}  // namespace engine
