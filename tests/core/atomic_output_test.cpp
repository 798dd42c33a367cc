// SPDX-License-Identifier: Apache-2.0
// Outputs appear all together or not at all (engine::commitTogether).
#include "engine/core/atomic_output.h"
#include "engine/core/errors.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

namespace fs = std::filesystem;

namespace {

struct TempFolder {
    fs::path path;
    TempFolder() {
        path = fs::temp_directory_path() / ("ctfix-atomic-" + std::to_string(::getpid()) + "-" +
                                            ::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::remove_all(path);
        fs::create_directories(path);
    }
    ~TempFolder() { fs::remove_all(path); }
    std::string operator/(const std::string& name) const { return (path / name).string(); }
};

void writeText(const std::string& path, const std::string& text) { std::ofstream(path) << text; }
std::string readText(const std::string& path) {
    std::ifstream in(path);
    return std::string(std::istreambuf_iterator<char>(in), {});
}
/// Entries of the folder whose name starts with a dot (temporaries, moved-aside outputs).
int hiddenEntries(const fs::path& folder) {
    int n = 0;
    for (const auto& e : fs::directory_iterator(folder))
        if (e.path().filename().string().front() == '.') ++n;
    return n;
}

}  // namespace

TEST(AtomicOutput, AllOutputsAppearTogether) {
    TempFolder t;
    {
        engine::StagedOutput a(t / "a.txt", engine::StagedOutput::Kind::File);
        engine::StagedOutput d(t / "dir", engine::StagedOutput::Kind::Directory);
        writeText(a.tempPath(), "A");
        writeText(d.tempPath() + "/inner.txt", "D");
        EXPECT_FALSE(fs::exists(t / "a.txt"));
        engine::commitTogether({&a, &d});
    }
    EXPECT_EQ(readText(t / "a.txt"), "A");
    EXPECT_EQ(readText(t / "dir/inner.txt"), "D");
    EXPECT_EQ(hiddenEntries(t.path), 0);
}

TEST(AtomicOutput, AFailingOutputKeepsEveryOtherOneOutAndNeverReplacesANewFile) {
    TempFolder t;
    {
        engine::StagedOutput a(t / "a.txt", engine::StagedOutput::Kind::File);
        engine::StagedOutput b(t / "b.txt", engine::StagedOutput::Kind::File);
        writeText(a.tempPath(), "A");
        writeText(b.tempPath(), "B");
        writeText(t / "b.txt", "someone else's");  // appears after staging
        try {
            engine::commitTogether({&a, &b});
            FAIL() << "commitTogether must refuse to replace b.txt";
        } catch (const engine::IoError& e) {
            EXPECT_NE(std::string(e.what()).find("b.txt"), std::string::npos) << e.what();
        }
        EXPECT_FALSE(fs::exists(t / "a.txt")) << "a.txt must not stay when b.txt failed";
    }
    EXPECT_EQ(readText(t / "b.txt"), "someone else's");
    EXPECT_FALSE(fs::exists(t / "a.txt"));
    EXPECT_EQ(hiddenEntries(t.path), 0) << "temporaries must be removed";
}

TEST(AtomicOutput, ReplacedOutputsAreRestoredWhenALaterOneFails) {
    TempFolder t;
    writeText(t / "a.txt", "old A");
    fs::create_directory(t / "dir");
    writeText(t / "dir/inner.txt", "old D");
    {
        engine::StagedOutput a(t / "a.txt", engine::StagedOutput::Kind::File, /*overwrite=*/true);
        engine::StagedOutput d(t / "dir", engine::StagedOutput::Kind::Directory, /*overwrite=*/true);
        engine::StagedOutput c(t / "c.txt", engine::StagedOutput::Kind::File);
        writeText(a.tempPath(), "new A");
        writeText(d.tempPath() + "/inner.txt", "new D");
        writeText(c.tempPath(), "C");
        fs::create_directory(t / "c.txt");  // c.txt cannot be placed
        EXPECT_THROW(engine::commitTogether({&a, &d, &c}), engine::IoError);
    }
    EXPECT_EQ(readText(t / "a.txt"), "old A");
    EXPECT_EQ(readText(t / "dir/inner.txt"), "old D");
    EXPECT_TRUE(fs::is_directory(t / "c.txt"));
    EXPECT_EQ(hiddenEntries(t.path), 0);
}

TEST(AtomicOutput, ForceReplacesFilesAndFolders) {
    TempFolder t;
    writeText(t / "a.txt", "old A");
    fs::create_directory(t / "dir");
    writeText(t / "dir/stale.txt", "stale");
    {
        engine::StagedOutput a(t / "a.txt", engine::StagedOutput::Kind::File, true);
        engine::StagedOutput d(t / "dir", engine::StagedOutput::Kind::Directory, true);
        writeText(a.tempPath(), "new A");
        writeText(d.tempPath() + "/inner.txt", "new D");
        engine::commitTogether({&a, &d});
    }
    EXPECT_EQ(readText(t / "a.txt"), "new A");
    EXPECT_EQ(readText(t / "dir/inner.txt"), "new D");
    EXPECT_FALSE(fs::exists(t / "dir/stale.txt")) << "a replaced folder is replaced whole";
    EXPECT_EQ(hiddenEntries(t.path), 0);
}

TEST(AtomicOutput, AnExistingOutputIsRefusedWithoutOverwrite) {
    TempFolder t;
    writeText(t / "a.txt", "mine");
    EXPECT_THROW(engine::StagedOutput(t / "a.txt", engine::StagedOutput::Kind::File), engine::IoError);
    EXPECT_EQ(readText(t / "a.txt"), "mine");
}

TEST(AtomicOutput, MessagesNameTheFinalOutputsNotTheirTemporaries) {
    TempFolder t;
    engine::StagedOutput a(t / "mesh.stl", engine::StagedOutput::Kind::File);
    EXPECT_NE(a.tempPath(), t / "mesh.stl");
    EXPECT_EQ(engine::withFinalOutputNames("cannot write " + a.tempPath() + ": disk full"),
              "cannot write " + (t / "mesh.stl") + ": disk full");
    EXPECT_EQ(engine::withFinalOutputNames("a .partial-x and .partial-12-y stay"), "a .partial-x and .partial-12-y stay");
}
