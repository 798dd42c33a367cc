// SPDX-License-Identifier: Apache-2.0
// The whole CLI under the conditions of issue 8: byte-identical outputs for any thread count and
// across runs, SIGINT/SIGTERM at random moments (exit 130 within a second, no partial output),
// and --max-memory.
#include "tests/support/test_support.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <thread>

using testing_support::exists;
using testing_support::commaTriple;
using testing_support::readBytes;
using testing_support::readJson;
using testing_support::suggestedPipelineArgs;
using testing_support::runCtfix;
using testing_support::TempDir;

namespace fs = std::filesystem;

namespace {

/// A small phantom and the arguments of `ctfix run` on it (with a plate that fits).
struct Case {
    TempDir dir;
    std::string args;
    Case() {
        EXPECT_EQ(runCtfix("phantom --size 64,64,76 --spacing 0.7 --out " + dir.file("p.nii.gz") + " -q"), 0);
        EXPECT_EQ(runCtfix("plate --length 22 --width 8 --thickness 2.5 --holes 2 --hole-diameter 2.5 --out " +
                           dir.file("plate.stl") + " -q"),
                  0);
        args = suggestedPipelineArgs(dir.file("p.nii.gz")) + " --plate " + dir.file("plate.stl") + " -q";
    }
};

/// The report without what may differ between equal runs: timings, memory, output paths.
nlohmann::json comparable(nlohmann::json r) {
    r.erase("stages");   // timings
    r.erase("runtime");  // the thread count, which differs by design
    r.erase("command_line");  // --threads and --out differ by design
    if (r.contains("level_set")) r["level_set"].erase("phase_seconds");
    return r;
}

TEST(Determinism, RunOutputsAreByteIdenticalForOneTwoAndFourThreadsAndAcrossRuns) {
    Case c;
    const std::vector<std::string> runs{"1", "2", "4", "2"};
    for (std::size_t i = 0; i < runs.size(); ++i) {
        std::string err;
        ASSERT_EQ(runCtfix("run" + c.args + " --threads " + runs[i] + " --out " + c.dir.file("r" + std::to_string(i)),
                           nullptr, &err),
                  0)
            << err;
    }
    for (const char* f : {"fixture.stl", "fixture.3mf", "plate_posed.stl", "outer_surface.stl", "outer_surface.ply",
                          "stages.vdb", "preview/fixture-on-bone.png", "preview/stages-axial.png"}) {
        const std::string first = readBytes(c.dir.file(std::string("r0/") + f));
        ASSERT_FALSE(first.empty()) << f;
        for (std::size_t i = 1; i < runs.size(); ++i)
            EXPECT_TRUE(first == readBytes(c.dir.file("r" + std::to_string(i) + "/" + f)))
                << f << " differs between --threads 1 and run " << i << " (--threads " << runs[i] << ")";
    }
    const nlohmann::json first = comparable(readJson(c.dir.file("r0/report.json")));
    for (std::size_t i = 1; i < runs.size(); ++i)
        EXPECT_EQ(first, comparable(readJson(c.dir.file("r" + std::to_string(i) + "/report.json")))) << i;
}

/// Start ctfix with `args`, send `signal` after `delay`, and return (exit code, seconds from the
/// signal to the exit). Exit code 0 means the run finished before the signal mattered.
std::pair<int, double> interrupt(const std::string& args, int sig, std::chrono::milliseconds delay) {
    const pid_t pid = ::fork();
    if (pid == 0) {
        ::setpgid(0, 0);
        const std::string cmd = std::string("exec ") + CTFIX_BINARY + " " + args + " 2>/dev/null";
        ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
        std::_Exit(127);
    }
    std::this_thread::sleep_for(delay);
    ::kill(pid, sig);
    const auto t0 = std::chrono::steady_clock::now();
    int status = 0;
    ::waitpid(pid, &status, 0);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return {WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status), s};
}

TEST(Cancellation, SigintOrSigtermAtAnyMomentLeavesNoPartialOutput) {
    Case c;
    // The run takes a few seconds here; signals land in loading, cutting, the level set, hole
    // filling, the fixture stage and writing, at spread-out moments (deterministic list).
    const int delaysMs[] = {30, 120, 250, 400, 600, 900, 1300, 1800, 2400, 3200};
    int cancelled = 0;
    for (int i = 0; i < int(std::size(delaysMs)); ++i) {
        const int sig = i % 2 ? SIGTERM : SIGINT;
        const std::string out = c.dir.file("k" + std::to_string(i));
        const auto [code, seconds] = interrupt("run" + c.args + " --out " + out, sig, std::chrono::milliseconds(delaysMs[i]));
        if (code == 0) {  // finished first: then everything is there
            EXPECT_TRUE(exists(out + "/fixture.stl") && exists(out + "/report.json")) << i;
            continue;
        }
        ++cancelled;
        // Before main() (the dynamic loader, a sanitizer's start-up) no handler exists yet and the
        // default action ends the process (128 + signal) — with nothing written, as checked below.
        if (delaysMs[i] >= 600)
            EXPECT_EQ(code, 130) << "signal " << sig << " after " << delaysMs[i] << " ms";
        else
            EXPECT_TRUE(code == 130 || code == 128 + sig) << "exit " << code << " after " << delaysMs[i] << " ms";
        EXPECT_LT(seconds, 1.0) << "took " << seconds << " s to stop after " << delaysMs[i] << " ms";
        EXPECT_FALSE(exists(out)) << "partial output after a signal at " << delaysMs[i] << " ms";
    }
    EXPECT_GE(cancelled, 3) << "the signals all came too late to test anything";
    // Nothing half-written anywhere in the folder (the temporaries are hidden .partial-* names).
    for (const auto& e : fs::directory_iterator(c.dir.path()))
        EXPECT_EQ(e.path().filename().string().rfind(".partial-", 0), std::string::npos) << e.path();
}

TEST(ResourceGuard, MaxMemoryStopsTheRunWithItsMessageAndNoOutput) {
    Case c;
    std::string err;
    EXPECT_EQ(runCtfix("run" + c.args + " --max-memory 40 --out " + c.dir.file("m"), nullptr, &err), 3);
    EXPECT_NE(err.find("exceeds --max-memory 40 MiB"), std::string::npos) << err;
    EXPECT_FALSE(exists(c.dir.file("m")));
    // A generous limit changes nothing.
    EXPECT_EQ(runCtfix("run" + c.args + " --max-memory 4000 --out " + c.dir.file("ok"), nullptr, &err), 0) << err;
}

}  // namespace
