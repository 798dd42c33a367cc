// SPDX-License-Identifier: Apache-2.0
// ctfix: patient-specific bone fixtures from CT (Liu, Suzuki, Ohtake 2011).
#include "engine/core/abort_guard.h"
#include "engine/io/library_setup.h"
#include "tools/common/cli_helpers.h"
#include "tools/common/console_progress.h"
#include "tools/common/exit_codes.h"
#include "tools/ctfix/commands.h"

#include <tbb/global_control.h>

#include <cmath>
#include <iostream>
#include <optional>

namespace tools {

void addGlobalOptions(CLI::App& sub, GlobalOptions& globals) {
    sub.add_option("--threads", globals.threads, "Worker threads (default: all cores)")
        ->check(CLI::Range(0, 1024));
    sub.add_flag("-q,--quiet", globals.quiet, "No progress display");
    sub.add_option("--max-memory", globals.maxMemoryMb,
                   "Stop with an error (exit 3, no outputs) once the process uses more than this many MiB")
        ->check(CLI::Validator(
            [](std::string& v) {
                try {
                    std::size_t used = 0;
                    const double mb = std::stod(v, &used);
                    if (used == v.size() && mb > 0.0 && std::isfinite(mb)) return std::string();
                } catch (const std::exception&) {
                }
                return "--max-memory expects a positive number of MiB, got '" + v + "'";
            },
            "MiB > 0"));
}

namespace {
int run(int argc, char** argv) {
    setCommandLine(argc, argv);
    CLI::App app{"ctfix — patient-specific bone fixtures from CT images.\n"
                 "Implements Liu, Suzuki & Ohtake, 'Medical Fixture Design with CT Images' (2011)\n"
                 "on sparse OpenVDB grids. Coordinates are LPS millimetres (DICOM patient system).",
                 "ctfix"};
    app.require_subcommand(1);
    app.set_version_flag("--version", std::string("ctfix ") + tools::kCtfixVersion);
    GlobalOptions globals;
    Runner runner;
    addInfoCommand(app, globals, runner);
    addPhantomCommand(app, globals, runner);
    addMeshCommand(app, globals, runner);
    addCutCommand(app, globals, runner);
    addExtractCommand(app, globals, runner);
    addPlateCommand(app, globals, runner);
    addFixtureCommand(app, globals, runner);
    addRunCommand(app, globals, runner);
    addViewCommand(app, globals, runner);
    // An unknown first word is a mistyped command: say so (CLI11 would only say that a
    // subcommand is required).
    if (argc > 1 && argv[1][0] != '-') {
        std::string known;
        bool found = false;
        for (const CLI::App* sub : app.get_subcommands({})) {
            found |= sub->get_name() == argv[1];
            known += (known.empty() ? "" : ", ") + sub->get_name();
        }
        if (!found) {
            std::cerr << "ctfix: usage error: unknown command '" << argv[1] << "'; the commands are " << known
                      << ".\nRun 'ctfix --help'.\n";
            return kExitUsage;
        }
    }
    try {
        app.parse(argc, argv);
    } catch (const CLI::CallForHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForAllHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForVersion& e) {
        return app.exit(e);
    } catch (const CLI::ParseError& e) {
        std::cerr << "ctfix: usage error: " << e.what() << "\nRun 'ctfix --help' or 'ctfix "
                  << "<command> --help'.\n";
        return kExitUsage;
    }
    std::optional<tbb::global_control> threadLimit;
    if (globals.threads > 0)
        threadLimit.emplace(tbb::global_control::max_allowed_parallelism, std::size_t(globals.threads));
    if (globals.maxMemoryMb > 0) setMemoryLimit(std::uint64_t(globals.maxMemoryMb * 1048576.0));
    return runner ? runner() : kExitUsage;
}
}  // namespace
}  // namespace tools

int main(int argc, char** argv) {
    try {
        tools::installStopSignalHandlers();  // first: a Ctrl-C while libraries load exits 130 too
        engine::installLibraryAbortHandler();
        engine::initializeLibraries();
        return tools::run(argc, argv);
    } catch (...) {
        return tools::reportAndGetExitCode(std::current_exception());
    }
}
