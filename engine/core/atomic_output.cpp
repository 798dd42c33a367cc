// SPDX-License-Identifier: Apache-2.0
#include "engine/core/atomic_output.h"

#include "engine/core/errors.h"

#include <fcntl.h>
#include <stdio.h>
#include <unistd.h>

#include <cerrno>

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

void StagedOutput::commit() { commitTogether({this}); }

namespace {
/// rename(2) that fails with EEXIST instead of replacing `to`.
bool renameNoReplace(const std::string& from, const std::string& to, std::error_code& ec) {
    if (::renameat2(AT_FDCWD, from.c_str(), AT_FDCWD, to.c_str(), RENAME_NOREPLACE) == 0) return true;
    if (errno != EINVAL && errno != ENOSYS) {
        ec = std::error_code(errno, std::generic_category());
        return false;
    }
    // A file system without RENAME_NOREPLACE: check, then rename (a small window, as before).
    if (fs::exists(fs::symlink_status(to, ec))) {
        ec = std::make_error_code(std::errc::file_exists);
        return false;
    }
    fs::rename(from, to, ec);
    return !ec;
}
}  // namespace

void commitTogether(const std::vector<StagedOutput*>& outputs) {
    struct Move {
        StagedOutput* out;
        std::string aside;  ///< where the replaced output waits, if any
        bool placed = false;
    };
    std::vector<Move> moves;
    for (StagedOutput* o : outputs)
        if (o && !o->mCommitted) moves.push_back({o, {}, false});
    const auto rollBack = [&] {
        std::error_code ignored;
        for (auto it = moves.rbegin(); it != moves.rend(); ++it) {
            if (it->placed) renameNoReplace(it->out->mFinal, it->out->mTemp, ignored);
            if (!it->aside.empty()) fs::rename(it->aside, it->out->mFinal, ignored);
        }
    };
    // 1. Move the outputs that --force replaces out of the way (kept until all are in place).
    for (auto& m : moves) {
        std::error_code ec;
        if (!fs::exists(fs::symlink_status(m.out->mFinal, ec))) continue;
        if (!m.out->mOverwrite) {
            rollBack();
            throw IoError(m.out->mFinal, "appeared while the outputs were being written; refusing to overwrite it");
        }
        const fs::path f(m.out->mFinal);
        const fs::path parent = f.parent_path().empty() ? fs::path(".") : f.parent_path();
        const std::string aside = (parent / (".replaced-" + uniqueSuffix(m.out) + "-" + f.filename().string())).string();
        if (!renameNoReplace(m.out->mFinal, aside, ec)) {
            rollBack();
            throw IoError(m.out->mFinal, "cannot move the existing output aside: " + ec.message());
        }
        m.aside = aside;
    }
    // 2. Move every finished output into place; on a failure, undo steps 2 and 1.
    for (auto& m : moves) {
        std::error_code ec;
        if (!renameNoReplace(m.out->mTemp, m.out->mFinal, ec)) {
            rollBack();
            throw IoError(m.out->mFinal, "cannot move finished output into place: " + ec.message() +
                                             " (no output of this run was kept)");
        }
        m.placed = true;
    }
    // 3. Done: forget the temporaries, delete what was replaced.
    for (auto& m : moves) {
        m.out->mCommitted = true;
        unregisterTemp(m.out->mTemp);
        std::error_code ec;
        if (!m.aside.empty()) fs::remove_all(m.aside, ec);
    }
}

std::string withFinalOutputNames(const std::string& text) {
    // The temporaries are "<folder>/.partial-<digits>-<digits>-<final name>" (uniqueSuffix()).
    std::string out;
    out.reserve(text.size());
    const std::string tag = ".partial-";
    std::size_t i = 0;
    while (i < text.size()) {
        const std::size_t at = text.find(tag, i);
        if (at == std::string::npos) break;
        std::size_t j = at + tag.size();
        const auto digits = [&] {
            const std::size_t start = j;
            while (j < text.size() && text[j] >= '0' && text[j] <= '9') ++j;
            return j > start && j < text.size() && text[j] == '-';
        };
        bool isTemp = digits();
        if (isTemp) {
            ++j;
            isTemp = digits();
            if (isTemp) ++j;
        }
        out.append(text, i, at - i);
        if (!isTemp) out.append(tag);
        i = isTemp ? j : at + tag.size();
    }
    out.append(text, i, std::string::npos);
    return out;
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
