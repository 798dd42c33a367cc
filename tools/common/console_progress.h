// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/core/progress.h"

#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>

namespace tools {

/// Installs SIGINT/SIGTERM handlers that ask the running stage to stop (exit code 130).
void installStopSignalHandlers();
/// True once SIGINT or SIGTERM arrived.
bool stopSignalReceived();
/// Before outputs are committed: @throw engine::Cancelled naming `stage` if SIGINT or SIGTERM
/// arrived, engine::ResourceLimit if the memory limit was exceeded.
void throwIfStopSignal(const char* stage);

/// --max-memory: stages stop with ResourceLimit once the process's resident memory exceeds
/// this many bytes (0: no limit). Checked whenever a stage polls for a stop (at most every 20 ms).
void setMemoryLimit(std::uint64_t bytes);
/// Resident memory of this process now, bytes (/proc/self/statm).
std::uint64_t currentRssBytes();

/// @brief Progress on stderr: "stage  42%" redrawn in place when stderr is a terminal,
/// silent otherwise or when quiet. Notes (warnings) are always printed.
class ConsoleProgress final : public engine::Progress {
public:
    explicit ConsoleProgress(bool quiet);
    void setFraction(double fraction) override;
    void note(const std::string& text) override;

protected:
    void onStart(const std::string& stage) override;
    void onEnd() override;
    bool pollStop() const override;

public:
    std::string stopReason() const override;

private:
    void redraw(double fraction);
    bool mShow;
    std::mutex mMutex;
    std::string mStage;
    int mDepth = 0;
    int mLastPercent = -1;
    std::chrono::steady_clock::time_point mLastDraw{};
};

}  // namespace tools
