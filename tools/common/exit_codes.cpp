// SPDX-License-Identifier: Apache-2.0
#include "tools/common/exit_codes.h"

#include "engine/core/atomic_output.h"
#include "engine/core/errors.h"

#include <openvdb/Exceptions.h>

#include <iostream>

namespace tools {

namespace {
/// A message as the user should read it: the final names of outputs, not their temporaries.
struct Shown {
    std::string text;
    explicit Shown(const char* what) : text(engine::withFinalOutputNames(what)) {}
};
std::ostream& operator<<(std::ostream& os, const Shown& s) { return os << s.text; }
}  // namespace

int reportAndGetExitCode(std::exception_ptr error) {
    try {
        std::rethrow_exception(error);
    } catch (const UsageError& e) {
        std::cerr << "ctfix: usage error: " << Shown(e.what()) << "\n";
        return kExitUsage;
    } catch (const engine::Cancelled& e) {
        std::cerr << "ctfix: " << Shown(e.what()) << "\n";
        return kExitCancelled;
    } catch (const engine::ResourceLimit& e) {
        std::cerr << "ctfix: error: " << Shown(e.what()) << "\n";
        return kExitBadInput;
    } catch (const engine::InvalidInput& e) {
        std::cerr << "ctfix: error: " << Shown(e.what()) << "\n";
        return kExitBadInput;
    } catch (const engine::IoError& e) {
        std::cerr << "ctfix: error: " << Shown(e.what()) << "\n";
        return kExitBadInput;
    } catch (const openvdb::IoError& e) {
        std::cerr << "ctfix: error: " << Shown(e.what()) << "\n";
        return kExitBadInput;
    } catch (const std::bad_alloc&) {
        std::cerr << "ctfix: error: out of memory (try a coarser --voxel-size, or a machine with more memory; "
                     "--max-memory MB stops a run cleanly before the system runs out)\n";
        return kExitBadInput;
    } catch (const std::exception& e) {
        std::cerr << "ctfix: internal error: " << Shown(e.what()) << "\n";
        return kExitInternal;
    } catch (...) {
        std::cerr << "ctfix: internal error: unknown exception\n";
        return kExitInternal;
    }
}

}  // namespace tools
