// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <openvdb/util/NullInterrupter.h>

#include <atomic>
#include <string>

namespace engine {

/// @brief Progress reporting and cooperative cancellation for every stage.
///
/// Derives from OpenVDB's interrupter so the same object can be handed to OpenVDB tools as
/// their `InterruptT`. Stages call `start`/`end` through ProgressScope, `stopRequested()` about
/// once per leaf node, and `setFraction` now and then. Thread-safe.
class Progress : public openvdb::util::NullInterrupter {
public:
    Progress() = default;
    ~Progress() override = default;

    /// A progress that reports nothing and can never be stopped.
    static Progress& none();

    void start(const char* name = nullptr) override { onStart(name ? name : ""); }
    void end() override { onEnd(); }
    bool wasInterrupted(int percent = -1) override {
        if (percent >= 0) setFraction(percent / 100.0);
        return stopRequested();
    }

    /// True once a stop was requested (sticky).
    bool stopRequested() const { return mStop.load(std::memory_order_relaxed) || pollStop(); }
    /// Ask the running stage to stop; it throws Cancelled at its next check.
    virtual void requestStop() { mStop.store(true, std::memory_order_relaxed); }
    /// Fraction of the current stage done, in [0, 1].
    virtual void setFraction(double) {}
    /// A free-form note for the user (e.g. a warning); tools print it.
    virtual void note(const std::string&) {}
    /// Why a stop was requested, if not by the user (e.g. "memory use 600 MiB exceeds
    /// --max-memory 512 MiB"): the stage then throws ResourceLimit instead of Cancelled.
    virtual std::string stopReason() const { return {}; }

protected:
    virtual void onStart(const std::string&) {}
    virtual void onEnd() {}
    /// Hook for subclasses with an external stop source (a signal flag, a counter in tests).
    virtual bool pollStop() const { return false; }

private:
    std::atomic<bool> mStop{false};
};

/// @brief RAII start/end of a named stage; `throwIfCancelled()` turns a stop into Cancelled.
class ProgressScope {
public:
    ProgressScope(Progress& progress, const char* stage);
    ~ProgressScope();
    ProgressScope(const ProgressScope&) = delete;
    ProgressScope& operator=(const ProgressScope&) = delete;

    Progress& progress() { return mProgress; }
    const char* stage() const { return mStage; }
    bool stopRequested() const { return mProgress.stopRequested(); }
    void setFraction(double f) { mProgress.setFraction(f); }
    /// @throw Cancelled if a stop was requested.
    void throwIfCancelled() const;

private:
    Progress& mProgress;
    const char* mStage;
};

}  // namespace engine
