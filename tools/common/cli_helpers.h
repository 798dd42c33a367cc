// SPDX-License-Identifier: Apache-2.0
#pragma once

#include "engine/core/grid_types.h"
#include "engine/core/progress.h"

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace tools {

/// The version `ctfix --version` prints and output files record.
inline constexpr const char* kCtfixVersion = "0.1.0";

/// "x,y,z" (or three values given to a CLI11 option) → vector; throws UsageError naming the
/// option if there are not exactly three finite numbers.
engine::Vec3d toVec3(const std::vector<double>& values, const char* option);

nlohmann::json toJson(const engine::Vec3d& v);

/// Write a JSON document atomically (pretty-printed, trailing newline).
void writeJsonFile(const std::string& path, const nlohmann::json& doc, bool overwrite = false);

/// Pass every warning of a report ({"message": …} objects) to the progress display.
void noteWarnings(engine::Progress& progress, const nlohmann::json& warnings);

/// Human-readable byte count ("12.3 MiB").
std::string formatBytes(double bytes);

/// The command line this process was started with ("ctfix extract --ct …"; an argument with a
/// space or a shell character single-quoted), for reports and file metadata. Set once by main().
void setCommandLine(int argc, char** argv);
/// `word` as one word for a POSIX shell: as it is when it holds only safe characters, else in
/// single quotes.
std::string shellQuote(const std::string& word);

/// The date for file metadata and reports, YYYY-MM-DD (UTC): SOURCE_DATE_EPOCH when set
/// (reproducible outputs), else today.
std::string reportDate();
const std::string& commandLine();

}  // namespace tools
