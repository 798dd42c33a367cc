// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/core/progress.h"

#include <chrono>
#include <mutex>
#include <string>

namespace tools {

/// Installs SIGINT/SIGTERM handlers that ask the running stage to stop (exit code 130).
void installStopSignalHandlers();
/// True once SIGINT or SIGTERM arrived.
bool stopSignalReceived();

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
