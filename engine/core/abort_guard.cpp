// SPDX-License-Identifier: Apache-2.0
#include "engine/core/abort_guard.h"

#include "engine/core/atomic_output.h"

#include <unistd.h>

#include <csignal>
#include <cstdlib>
#include <cstring>

namespace engine {

namespace {
thread_local const char* tInput = nullptr;

extern "C" void onAbort(int sig) {
    const char* input = tInput;
    if (!input) {  // not inside a guarded read: a real crash, keep the default behaviour
        std::signal(sig, SIG_DFL);
        std::raise(sig);
        return;
    }
    const auto say = [](const char* s) { [[maybe_unused]] const ssize_t n = ::write(STDERR_FILENO, s, std::strlen(s)); };
    say("ctfix: error: ");
    say(input);
    say(": the DICOM library gave up on malformed data (the file is damaged or not valid DICOM)\n");
    // The process is ending: the outputs' temporaries go (best effort: not async-signal-safe,
    // but nothing else will run).
    removeAllStagedOutputs();
    ::_exit(3);
}
}  // namespace

void installLibraryAbortHandler() {
    struct sigaction sa {};
    sa.sa_handler = onAbort;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGABRT, &sa, nullptr);
}

AbortGuard::AbortGuard(std::string input) : mInput(std::move(input)), mPrevious(tInput) { tInput = mInput.c_str(); }

AbortGuard::~AbortGuard() { tInput = mPrevious; }

}  // namespace engine
