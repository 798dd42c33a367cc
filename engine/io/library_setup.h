// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <string>

namespace engine {

/// @brief Initialise the libraries the engine uses, once per process, from `main()`: glibc's
/// malloc thresholds (library_setup.cpp: freed blocks are reused, not mapped afresh), OpenVDB's
/// grid registry, and silence GDCM/ITK/nifticlib's own console messages (the engine
/// reports through exceptions and Progress instead). The only global set-up in the project.
void initializeLibraries();

/// @brief How malloc was set up at start-up, for reports (timings depend on it):
/// "glibc tunables from the ctfix launcher (huge pages)", "glibc mallopt (no huge pages: started
/// without the ctfix launcher)", "the user's GLIBC_TUNABLES / MALLOC_* settings", "the
/// sanitizer's allocator (malloc settings do not apply)" (ASan/TSan builds), or "default".
const char* allocatorSetup();
/// GLIBC_TUNABLES as the process started with it (the launcher's or the user's; empty if none).
const std::string& allocatorTunables();

}  // namespace engine
