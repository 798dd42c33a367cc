// SPDX-License-Identifier: Apache-2.0
// Conversion of stored voxel values (any integer or float type) to HU.
#include "engine/core/errors.h"
#include "engine/io/detail/readers.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <type_traits>
#include <sstream>

namespace engine::detail {

int storedTypeSize(const std::string& type) {
    if (type == "int8" || type == "uint8") return 1;
    if (type == "int16" || type == "uint16") return 2;
    if (type == "int32" || type == "uint32" || type == "float32") return 4;
    if (type == "float64") return 8;
    return 0;
}

namespace {
template <typename T>
void convert(const void* stored, std::int64_t count, double slope, double intercept, float* out,
             const std::string& where) {
    const T* in = static_cast<const T*>(stored);
    if constexpr (std::is_integral_v<T>) {
        // Integers: if the extremes of the type map to finite values, every value does (the map
        // is affine), so the per-voxel check goes and the loop vectorises. Same arithmetic.
        const double lo = double(std::numeric_limits<T>::lowest()) * slope + intercept;
        const double hi = double(std::numeric_limits<T>::max()) * slope + intercept;
        if (std::isfinite(lo) && std::isfinite(hi)) {
            // In slices of 64 Ki voxels side by side: this runs in the loader's one reading
            // stage, which the rest of the load waits for.
            constexpr std::int64_t kChunk = 1 << 16;
            // Slope 1 and an integral intercept with every result below 2^24 in magnitude:
            // the double result is an exact integer, so the int32 sum gives the same float.
            const bool integral = slope == 1.0 && intercept == std::floor(intercept) && sizeof(T) <= 2 &&
                                  std::abs(intercept) + 65536.0 < 16777216.0;
            const auto offset = std::int32_t(integral ? intercept : 0.0);
            tbb::parallel_for(std::int64_t(0), (count + kChunk - 1) / kChunk, [&](std::int64_t c) {
                const std::int64_t v0 = c * kChunk, v1 = std::min(count, v0 + kChunk);
                float* __restrict o = out;
                if (integral) {
                    for (std::int64_t v = v0; v < v1; ++v) {
                        T raw;
                        std::memcpy(&raw, in + v, sizeof(T));
                        o[v] = float(std::int32_t(raw) + offset);
                    }
                    return;
                }
                for (std::int64_t v = v0; v < v1; ++v) {
                    T raw;
                    std::memcpy(&raw, in + v, sizeof(T));
                    o[v] = float(double(raw) * slope + intercept);
                }
            });
            return;
        }
    }
    for (std::int64_t v = 0; v < count; ++v) {
        T raw;
        std::memcpy(&raw, in + v, sizeof(T));
        const double hu = double(raw) * slope + intercept;
        if (!std::isfinite(hu)) {
            std::ostringstream msg;
            msg << where << ": voxel " << v << " is not a finite number (" << double(raw)
                << "); CT values must be finite";
            throw InvalidInput(msg.str());
        }
        out[v] = float(hu);
    }
}
}  // namespace

void storedToHu(const void* stored, const std::string& type, std::int64_t count, double slope,
                double intercept, float* out, const std::string& where) {
    if (type == "int8") return convert<std::int8_t>(stored, count, slope, intercept, out, where);
    if (type == "uint8") return convert<std::uint8_t>(stored, count, slope, intercept, out, where);
    if (type == "int16") return convert<std::int16_t>(stored, count, slope, intercept, out, where);
    if (type == "uint16")
        return convert<std::uint16_t>(stored, count, slope, intercept, out, where);
    if (type == "int32") return convert<std::int32_t>(stored, count, slope, intercept, out, where);
    if (type == "uint32")
        return convert<std::uint32_t>(stored, count, slope, intercept, out, where);
    if (type == "float32") return convert<float>(stored, count, slope, intercept, out, where);
    if (type == "float64") return convert<double>(stored, count, slope, intercept, out, where);
    throw InvalidInput(where + ": unsupported voxel type '" + type + "'");
}

std::int16_t huToInt16(float hu) {
    const float r = std::nearbyint(hu);
    if (!(r > -32768.0f)) return -32768;
    if (r > 32767.0f) return 32767;
    return std::int16_t(r);
}

}  // namespace engine::detail
