// SPDX-License-Identifier: Apache-2.0
#include "engine/pipeline/stage_log.h"

#include <sys/resource.h>

namespace engine {

std::uint64_t peakRssBytes() {
    struct rusage usage {};
    getrusage(RUSAGE_SELF, &usage);
    return std::uint64_t(usage.ru_maxrss) * 1024u;  // Linux reports KiB
}

void StageLog::record(const std::string& name, std::chrono::steady_clock::time_point t0) {
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    mRecords.push_back({name, s, peakRssBytes()});
}

double StageLog::totalSeconds() const {
    double t = 0.0;
    for (const auto& r : mRecords) t += r.seconds;
    return t;
}

}  // namespace engine
