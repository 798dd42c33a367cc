// SPDX-License-Identifier: Apache-2.0
#include "engine/core/progress.h"

#include "engine/core/errors.h"

namespace engine {

namespace {
class NoProgress final : public Progress {
public:
    void requestStop() override {}
};
}  // namespace

Progress& Progress::none() {
    // Stateless: requestStop() is a no-op, so sharing one instance is safe.
    static NoProgress instance;
    return instance;
}

ProgressScope::ProgressScope(Progress& progress, const char* stage)
    : mProgress(progress), mStage(stage) {
    mProgress.start(stage);
}

ProgressScope::~ProgressScope() { mProgress.end(); }

void ProgressScope::throwIfCancelled() const {
    if (!mProgress.stopRequested()) return;
    const std::string reason = mProgress.stopReason();
    if (!reason.empty()) throw ResourceLimit(std::string(mStage) + ": " + reason);
    throw Cancelled(mStage);
}

}  // namespace engine
