// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <CLI/CLI.hpp>

#include <functional>
#include <memory>

namespace tools {

/// Options every subcommand accepts.
struct GlobalOptions {
    bool quiet = false;
    int threads = 0;  ///< 0: all cores
    double maxMemoryMb = 0;  ///< 0: no limit
};

using Runner = std::function<int()>;

/// Each adds its subcommand to `app`; when it is the one given, `runner` is set to run it.
void addInfoCommand(CLI::App& app, GlobalOptions& globals, Runner& runner);
void addPhantomCommand(CLI::App& app, GlobalOptions& globals, Runner& runner);
void addMeshCommand(CLI::App& app, GlobalOptions& globals, Runner& runner);
void addCutCommand(CLI::App& app, GlobalOptions& globals, Runner& runner);
void addExtractCommand(CLI::App& app, GlobalOptions& globals, Runner& runner);
void addPlateCommand(CLI::App& app, GlobalOptions& globals, Runner& runner);
void addFixtureCommand(CLI::App& app, GlobalOptions& globals, Runner& runner);
void addRunCommand(CLI::App& app, GlobalOptions& globals, Runner& runner);
void addViewCommand(CLI::App& app, GlobalOptions& globals, Runner& runner);

/// Adds --threads and --quiet to a subcommand (they may come after the subcommand name).
void addGlobalOptions(CLI::App& sub, GlobalOptions& globals);

}  // namespace tools
