// SPDX-License-Identifier: Apache-2.0
#include "engine/core/atomic_output.h"

#include "engine/core/errors.h"

#include <unistd.h>

#include <cstdint>
#include <filesystem>
#include <mutex>
#include <set>
#include <system_error>

namespace fs = std::filesystem;

namespace engine {

namespace {
/// Temporaries of live, uncommitted outputs (for removeAllStagedOutputs()).
std::mutex& registryMutex() {
    static std::mutex m;
    return m;
}
std::set<std::string>& registry() {
    static std::set<std::string> r;
    return r;
}
void registerTemp(const std::string& p) {
    std::lock_guard<std::mutex> lock(registryMutex());
    registry().insert(p);
}
void unregisterTemp(const std::string& p) {
    std::lock_guard<std::mutex> lock(registryMutex());
    registry().erase(p);
}

/// Unique among live StagedOutputs of all processes: the process id and the object's address.
std::string uniqueSuffix(const void* self) {
    return std::to_string(::getpid()) + "-" + std::to_string(reinterpret_cast<std::uintptr_t>(self));
}
}  // namespace

StagedOutput::StagedOutput(const std::string& finalPath, Kind kind, bool overwrite)
    : mFinal(finalPath), mKind(kind), mOverwrite(overwrite) {
    const fs::path target(finalPath);
    std::error_code ec;
    if (fs::exists(target, ec) && !overwrite)
        throw IoError(finalPath, "already exists; refusing to overwrite it");
    fs::path parent = target.parent_path();
    if (parent.empty()) parent = ".";
    if (!fs::is_directory(parent, ec))
        throw IoError(finalPath, "output folder '" + parent.string() + "' does not exist");
    // The final name stays at the end so writers that look at the extension (.nii.gz) agree.
    mTemp = (parent / (".partial-" + uniqueSuffix(this) + "-" + target.filename().string())).string();
    if (kind == Kind::Directory) {
        if (!fs::create_directory(mTemp, ec))
            throw IoError(mTemp, "cannot create folder: " + ec.message());
    }
    registerTemp(mTemp);
}

StagedOutput::~StagedOutput() {
    if (mCommitted) return;
    std::error_code ec;
    fs::remove_all(mTemp, ec);
    unregisterTemp(mTemp);
}

void StagedOutput::commit() {
    std::error_code ec;
    if (mOverwrite && fs::exists(mFinal, ec)) {
        if (mKind == Kind::Directory)
            fs::remove_all(mFinal, ec);
        else
            fs::remove(mFinal, ec);
    }
    fs::rename(mTemp, mFinal, ec);
    if (ec) throw IoError(mFinal, "cannot move finished output into place: " + ec.message());
    mCommitted = true;
    unregisterTemp(mTemp);
}

std::size_t removeAllStagedOutputs() noexcept {
    try {
        std::lock_guard<std::mutex> lock(registryMutex());
        std::size_t n = 0;
        for (const auto& p : registry()) {
            std::error_code ec;
            if (fs::remove_all(p, ec) > 0) ++n;
        }
        registry().clear();
        return n;
    } catch (...) {
        return 0;
    }
}

}  // namespace engine
