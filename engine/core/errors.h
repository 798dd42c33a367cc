// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <stdexcept>
#include <cstdio>
#include <string>

namespace engine {

/// A number for a message: shortest form up to 6 significant digits ("3 mm", "0.25", "1e-05"),
/// not std::to_string's fixed six decimals ("3.000000").
inline std::string formatNumber(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", v);
    return buf;
}


/// @brief Bad input data or parameters. The message names the stage or file, the value and what
/// was expected. Tools map it to exit code 3.
class InvalidInput : public std::invalid_argument {
public:
    using std::invalid_argument::invalid_argument;
};

/// @brief A file could not be read or written. Tools map it to exit code 3.
class IoError : public std::runtime_error {
public:
    IoError(const std::string& path, const std::string& what)
        : std::runtime_error(path + ": " + what), mPath(path) {}
    const std::string& path() const { return mPath; }

private:
    std::string mPath;
};

/// @brief The run was stopped through Progress (Ctrl-C in the tools). Exit code 130.
class Cancelled : public std::runtime_error {
public:
    explicit Cancelled(const std::string& stage) : std::runtime_error(stage + ": cancelled") {}
};

/// @brief The run needs more than the user allowed (--max-memory). Tools map it to exit code 3.
class ResourceLimit : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

/// @brief A broken internal invariant (a bug, not bad input).
class InternalError : public std::logic_error {
public:
    using std::logic_error::logic_error;
};

}  // namespace engine

#if defined(ENGINE_ENABLE_ASSERTS) || !defined(NDEBUG)
#define ENGINE_ASSERT(cond, msg)                                                             \
    do {                                                                                     \
        if (!(cond))                                                                         \
            throw ::engine::InternalError(std::string(__FILE__) + ":" +                      \
                                          std::to_string(__LINE__) + ": " + (msg));          \
    } while (0)
#else
#define ENGINE_ASSERT(cond, msg) \
    do {                         \
    } while (0)
#endif
