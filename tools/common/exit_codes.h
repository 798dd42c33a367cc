// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <exception>
#include <stdexcept>
#include <string>

namespace tools {

/// Exit codes of every ctfix command (docs/cli.md, docs/errors.md).
enum ExitCode : int {
    kExitOk = 0,
    kExitInternal = 1,   ///< a bug or an unexpected failure
    kExitUsage = 2,      ///< bad command line
    kExitBadInput = 3,   ///< bad input data or parameters, unreadable/unwritable files
    kExitCancelled = 130 ///< stopped by Ctrl-C / SIGTERM
};

/// A command-line mistake (unknown option, missing value, malformed number).
class UsageError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

/// Print one line for the exception to stderr and return its exit code.
int reportAndGetExitCode(std::exception_ptr error);

}  // namespace tools
