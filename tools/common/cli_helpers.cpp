// SPDX-License-Identifier: Apache-2.0
#include "tools/common/cli_helpers.h"

#include "engine/core/atomic_output.h"
#include "engine/core/errors.h"
#include "tools/common/exit_codes.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>

namespace tools {

engine::Vec3d toVec3(const std::vector<double>& values, const char* option) {
    if (values.size() != 3)
        throw UsageError(std::string(option) + " expects three numbers X,Y,Z, got " +
                         std::to_string(values.size()));
    for (double v : values)
        if (!std::isfinite(v)) throw UsageError(std::string(option) + ": values must be finite");
    return engine::Vec3d(values[0], values[1], values[2]);
}

nlohmann::json toJson(const engine::Vec3d& v) { return nlohmann::json::array({v[0], v[1], v[2]}); }

void writeJsonFile(const std::string& path, const nlohmann::json& doc, bool overwrite) {
    engine::StagedOutput staged(path, engine::StagedOutput::Kind::File, overwrite);
    {
        std::ofstream out(staged.tempPath());
        if (!out) throw engine::IoError(path, "cannot open for writing");
        out << doc.dump(2) << "\n";
        if (!out) throw engine::IoError(path, "write failed");
    }
    staged.commit();
}

void noteWarnings(engine::Progress& progress, const nlohmann::json& warnings) {
    for (const auto& w : warnings) progress.note("warning: " + w["message"].get<std::string>());
}

namespace {
std::string& commandLineStore() {
    static std::string line;
    return line;
}
}  // namespace

std::string shellQuote(const std::string& a) {
    const bool plain = !a.empty() && a.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                                                          "0123456789-_=.,/:+@%") == std::string::npos;
    if (plain) return a;
    std::string quoted = "'";
    for (char c : a) quoted += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return quoted + "'";
}

void setCommandLine(int argc, char** argv) {
    std::string line = "ctfix";
    for (int i = 1; i < argc; ++i) line += " " + shellQuote(argv[i]);
    commandLineStore() = line;
}

const std::string& commandLine() { return commandLineStore(); }

std::string formatBytes(double bytes) {
    const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB"};
    int u = 0;
    while (bytes >= 1024.0 && u < 4) {
        bytes /= 1024.0;
        ++u;
    }
    char buf[32];
    std::snprintf(buf, sizeof buf, u == 0 ? "%.0f %s" : "%.1f %s", bytes, units[u]);
    return buf;
}

std::string reportDate() {
    std::time_t t = std::time(nullptr);
    if (const char* e = std::getenv("SOURCE_DATE_EPOCH")) t = std::time_t(std::strtoll(e, nullptr, 10));
    char buf[16];
    std::strftime(buf, sizeof buf, "%Y-%m-%d", std::gmtime(&t));
    return buf;
}

}  // namespace tools
