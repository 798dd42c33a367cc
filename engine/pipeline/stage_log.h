// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <chrono>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace engine {

/// Wall time and process peak memory after one pipeline stage.
struct StageRecord {
    std::string name;
    double seconds = 0.0;
    std::uint64_t peakRssBytes = 0;  ///< process high-water mark when the stage ended
};

/// Peak resident set size of this process so far, bytes.
std::uint64_t peakRssBytes();

/// Times stages as they run.
class StageLog {
public:
    template <typename Fn>
    auto run(const std::string& name, Fn&& fn) {
        const auto t0 = std::chrono::steady_clock::now();
        if constexpr (std::is_void_v<decltype(fn())>) {
            fn();
            record(name, t0);
        } else {
            auto result = fn();
            record(name, t0);
            return result;
        }
    }
    const std::vector<StageRecord>& records() const { return mRecords; }
    double totalSeconds() const;

private:
    void record(const std::string& name, std::chrono::steady_clock::time_point t0);
    std::vector<StageRecord> mRecords;
};

}  // namespace engine
