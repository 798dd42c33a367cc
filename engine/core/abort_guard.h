// SPDX-License-Identifier: Apache-2.0
// Library aborts on bad input. Debian builds GDCM with assertions, and some malformed DICOM
// files make it call abort() (found by fuzz_dicom): no exception to catch. While an AbortGuard
// is alive and the handler is installed, such an abort ends the process the way bad input
// should: a message naming the file, staged outputs removed, exit code 3.
#pragma once

#include <string>

namespace engine {

/// Install the SIGABRT handler (tools call it once at start; libraries and tests need not).
void installLibraryAbortHandler();

/// Names the input being read while a library that may abort on it runs (one per thread).
class AbortGuard {
public:
    explicit AbortGuard(std::string input);
    ~AbortGuard();
    AbortGuard(const AbortGuard&) = delete;
    AbortGuard& operator=(const AbortGuard&) = delete;

private:
    std::string mInput;
    const char* mPrevious;
};

}  // namespace engine
