// SPDX-License-Identifier: Apache-2.0
#include "tools/common/console_progress.h"

#include <unistd.h>

#include "engine/core/atomic_output.h"
#include "engine/core/errors.h"

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <system_error>
#include <thread>
#include <cstdio>
#include <iostream>

namespace tools {

namespace {
// Set from the signal handler; the one piece of global state, as in any CLI.
std::atomic<bool> gStop{false};
std::atomic<int> gSignals{0};
int gWakePipe[2] = {-1, -1};

extern "C" void onStopSignal(int) {
    gStop.store(true);
    gSignals.fetch_add(1);
    if (gWakePipe[1] >= 0) {
        const char c = 1;
        [[maybe_unused]] const ssize_t n = ::write(gWakePipe[1], &c, 1);  // async-signal-safe
    }
}

/// Stops the process if the running stage does not: every stage polls Progress and throws
/// Cancelled, which removes its partial outputs; a stage inside a library call that cannot be
/// interrupted (a DICOM decoder, a CGAL query) would not. So, 0.8 s after the first signal,
/// or at once on a second one, this thread removes every staged output and exits with 130.
void watchdog() {
    char c;
    while (::read(gWakePipe[0], &c, 1) != 1) {
    }
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(800);
    while (std::chrono::steady_clock::now() < deadline && gSignals.load() < 2)
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    engine::removeAllStagedOutputs();
    static const char msg[] = "ctfix: cancelled\n";
    [[maybe_unused]] const ssize_t n = ::write(STDERR_FILENO, msg, sizeof msg - 1);
    std::_Exit(130);
}
}  // namespace

void installStopSignalHandlers() {
    if (::pipe(gWakePipe) == 0) {
        try {
            std::thread(watchdog).detach();
        } catch (const std::system_error&) {  // no thread (ulimit): stages still stop by polling
            ::close(gWakePipe[0]);
            ::close(gWakePipe[1]);
            gWakePipe[0] = gWakePipe[1] = -1;
        }
    }
    struct sigaction sa {};
    sa.sa_handler = onStopSignal;
    sa.sa_flags = SA_RESTART;  // a read in progress continues; the stage stops at its next poll
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, nullptr);
    sigaction(SIGTERM, &sa, nullptr);
}

bool stopSignalReceived() { return gStop.load(); }


namespace {
std::atomic<std::uint64_t> gMemoryLimit{0};
std::atomic<std::uint64_t> gMemoryExceededAt{0};  ///< the RSS seen when over the limit
std::atomic<std::int64_t> gLastMemoryPoll{0};
}  // namespace

void setMemoryLimit(std::uint64_t bytes) { gMemoryLimit.store(bytes); }

std::uint64_t currentRssBytes() {
    std::FILE* f = std::fopen("/proc/self/statm", "r");
    if (!f) return 0;
    unsigned long long pages = 0, resident = 0;
    const int n = std::fscanf(f, "%llu %llu", &pages, &resident);
    std::fclose(f);
    return n == 2 ? std::uint64_t(resident) * std::uint64_t(::sysconf(_SC_PAGESIZE)) : 0;
}

namespace {
bool memoryExceeded() {
    const std::uint64_t limit = gMemoryLimit.load(std::memory_order_relaxed);
    if (limit == 0) return false;
    if (gMemoryExceededAt.load(std::memory_order_relaxed)) return true;
    const std::int64_t now = std::chrono::duration_cast<std::chrono::milliseconds>(
                                 std::chrono::steady_clock::now().time_since_epoch()).count();
    std::int64_t last = gLastMemoryPoll.load(std::memory_order_relaxed);
    if (now - last < 20 || !gLastMemoryPoll.compare_exchange_strong(last, now)) return false;
    const std::uint64_t rss = currentRssBytes();
    if (rss > limit) {
        gMemoryExceededAt.store(rss);
        return true;
    }
    return false;
}
}  // namespace

ConsoleProgress::ConsoleProgress(bool quiet) : mShow(!quiet && ::isatty(STDERR_FILENO)) {}

bool ConsoleProgress::pollStop() const { return gStop.load(std::memory_order_relaxed) || memoryExceeded(); }

void throwIfStopSignal(const char* stage) {
    if (gStop.load()) throw engine::Cancelled(stage);
    if (gMemoryLimit.load() && (gMemoryExceededAt.load() || currentRssBytes() > gMemoryLimit.load())) {
        if (!gMemoryExceededAt.load()) gMemoryExceededAt.store(currentRssBytes());
        throw engine::ResourceLimit(std::string(stage) + ": " + ConsoleProgress(true).stopReason());
    }
}

std::string ConsoleProgress::stopReason() const {
    const std::uint64_t at = gMemoryExceededAt.load();
    if (!at || gStop.load()) return {};
    return "memory use " + std::to_string(at >> 20) + " MiB exceeds --max-memory " +
           std::to_string(gMemoryLimit.load() >> 20) +
           " MiB (raise it, or use a coarser --voxel-size; docs/benchmarks.md lists typical peaks)";
}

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
