// SPDX-License-Identifier: Apache-2.0
#include "tests/support/test_support.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>

namespace fs = std::filesystem;

namespace testing_support {

TempDir::TempDir() {
    char tmpl[] = "/tmp/ctfix-test-XXXXXX";
    const char* p = ::mkdtemp(tmpl);
    mPath = p ? p : "/tmp/ctfix-test-failed";
}

TempDir::~TempDir() {
    std::error_code ec;
    fs::remove_all(mPath, ec);
}

engine::PhantomParams presetParams(const std::string& preset, std::int64_t nx, std::int64_t ny,
                                   std::int64_t nz, const engine::Vec3d& spacing) {
    const std::int64_t dims[3] = {nx, ny, nz};
    return engine::phantomPreset(preset, dims, spacing);
}

engine::CtGrid::Ptr loadPhantom(engine::Phantom& phantom, const engine::CtLoadParams& params) {
    return engine::buildCtGrid(phantom, params);
}

std::size_t countDifferences(const engine::CtGrid& a, const engine::CtGrid& b) {
    std::size_t diff = 0;
    auto accB = b.getConstAccessor();
    for (auto it = a.cbeginValueOn(); it; ++it) {
        float v = 0;
        if (!accB.probeValue(it.getCoord(), v) || v != *it) ++diff;
    }
    auto accA = a.getConstAccessor();
    for (auto it = b.cbeginValueOn(); it; ++it)
        if (!accA.isValueOn(it.getCoord())) ++diff;
    return diff;
}

float suggestedThreshold(const engine::PhantomParams& p) {
    return 0.5f * (p.boneHu + p.softTissueHu);
}

int runCtfix(const std::string& args, std::string* out, std::string* err) {
    static int counter = 0;
    const std::string base = "/tmp/ctfix-run-" + std::to_string(::getpid()) + "-" + std::to_string(counter++);
    const std::string cmd = std::string(CTFIX_BINARY) + " " + args + " >" + base + ".out 2>" + base + ".err";
    const int status = std::system(cmd.c_str());
    const auto slurp = [](const std::string& f) {
        std::ifstream in(f);
        std::stringstream s;
        s << in.rdbuf();
        return s.str();
    };
    if (out) *out = slurp(base + ".out");
    if (err) *err = slurp(base + ".err");
    std::remove((base + ".out").c_str());
    std::remove((base + ".err").c_str());
    if (status == -1) return -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

bool exists(const std::string& path) {
    std::error_code ec;
    return fs::exists(path, ec);
}

std::size_t entriesIn(const std::string& dir) {
    std::size_t n = 0;
    std::error_code ec;
    for (auto it = fs::directory_iterator(dir, ec); !ec && it != fs::directory_iterator(); ++it) ++n;
    return n;
}

nlohmann::json readJson(const std::string& path) {
    std::ifstream in(path);
    return nlohmann::json::parse(in);
}

std::string readBytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), {}};
}

std::string commaTriple(const nlohmann::json& v) {
    return std::to_string(v[0].get<double>()) + "," + std::to_string(v[1].get<double>()) + "," +
           std::to_string(v[2].get<double>());
}

std::string suggestedPipelineArgs(const std::string& ct) {
    const auto s = readJson(ct + ".json")["suggested"];
    return " --ct " + ct + " --threshold " + std::to_string(s["threshold_hu"].get<double>()) + " --hole-diameter " +
           std::to_string(s["hole_diameter_mm"].get<double>()) + " --start=" + commaTriple(s["start_lps_mm"]) +
           " --end=" + commaTriple(s["end_lps_mm"]);
}

double reportNumber(const std::string& report, const std::string& label) {
    std::smatch m;
    const std::regex re(label + R"(\s*:\s*([-0-9.]+))");
    EXPECT_TRUE(std::regex_search(report, m, re)) << label << "\n" << report;
    return m.size() > 1 ? std::stod(m[1]) : -1.0;
}

}  // namespace testing_support
