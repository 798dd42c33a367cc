// SPDX-License-Identifier: Apache-2.0
#include "tools/common/console_progress.h"

#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <iostream>

namespace tools {

namespace {
// Set from the signal handler; the one piece of global state, as in any CLI.
std::atomic<bool> gStop{false};
extern "C" void onStopSignal(int) { gStop.store(true); }
}  // namespace

void installStopSignalHandlers() {
    struct sigaction sa {};
    sa.sa_handler = onStopSignal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, nullptr);
    sigaction(SIGTERM, &sa, nullptr);
}

bool stopSignalReceived() { return gStop.load(); }

ConsoleProgress::ConsoleProgress(bool quiet) : mShow(!quiet && ::isatty(STDERR_FILENO)) {}

bool ConsoleProgress::pollStop() const { return gStop.load(std::memory_order_relaxed); }

void ConsoleProgress::onStart(const std::string& stage) {
    std::lock_guard<std::mutex> lock(mMutex);
    if (mDepth++ == 0) {
        mStage = stage;
        mLastPercent = -1;
    }
    if (mShow) {
        std::fprintf(stderr, "\r\033[K%s ...", mStage.c_str());
        std::fflush(stderr);
    }
}

void ConsoleProgress::onEnd() {
    std::lock_guard<std::mutex> lock(mMutex);
    if (mDepth > 0) --mDepth;
    if (mShow && mDepth == 0) {
        std::fprintf(stderr, "\r\033[K");
        std::fflush(stderr);
    }
}

void ConsoleProgress::setFraction(double fraction) {
    if (!mShow) return;
    std::lock_guard<std::mutex> lock(mMutex);
    redraw(fraction);
}

void ConsoleProgress::redraw(double fraction) {
    const int percent = int(100.0 * std::min(1.0, std::max(0.0, fraction)));
    const auto now = std::chrono::steady_clock::now();
    if (percent == mLastPercent || now - mLastDraw < std::chrono::milliseconds(100)) return;
    mLastPercent = percent;
    mLastDraw = now;
    std::fprintf(stderr, "\r\033[K%s %3d%%", mStage.c_str(), percent);
    std::fflush(stderr);
}

void ConsoleProgress::note(const std::string& text) {
    std::lock_guard<std::mutex> lock(mMutex);
    if (mShow) std::fprintf(stderr, "\r\033[K");
    std::fprintf(stderr, "ctfix: %s\n", text.c_str());
    std::fflush(stderr);
}

}  // namespace tools
