// SPDX-License-Identifier: Apache-2.0
// libFuzzer targets for every input parser. One source, compiled once per target with
// CTFIX_FUZZ_TARGET set (tests/fuzz/CMakeLists.txt). Each writes the input to a file with the
// right name and runs the reader as `ctfix` does; the only acceptable outcomes are a result or
// one of the documented exceptions (InvalidInput, IoError). Anything else — a crash, a
// sanitizer report, another exception, a hang or a huge allocation — is a finding.
#include "engine/core/allocation_cap.h"
#include "engine/core/errors.h"
#include "engine/fixture/plate.h"
#include "engine/io/ct_volume.h"
#include "engine/io/library_setup.h"
#include "engine/io/markups.h"
#include "engine/io/mesh_io.h"
#include "engine/io/vdb_io.h"
#include "tools/common/exit_codes.h"
#include "tools/common/fixture_job.h"

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <new>
#include <filesystem>
#include <fstream>
#include <string>

// Allocations as in a release build: a request far beyond any memory fails with
// std::bad_alloc (ASan would abort the fuzzer on it instead: "allocation-size-too-big"), so the
// readers' handling of it is what gets tested. The engine's own operator new
// (engine/core/allocation_cap.h) applies the limit: 1 GiB, below libFuzzer's -rss_limit_mb 2048,
// so such a request is a bad_alloc that the code under test has to handle, not a fuzzer
// "out-of-memory" stop.
constexpr std::size_t kAllocationLimit = std::size_t(1) << 30;

namespace {

std::string workDir() {
    static const std::string dir = [] {
        const std::string d = std::filesystem::temp_directory_path().string() + "/ctfix-fuzz-" + std::to_string(::getpid());
        std::filesystem::create_directories(d);
        return d;
    }();
    return dir;
}

std::string writeInput(const std::uint8_t* data, std::size_t size, const std::string& name) {
    const std::string path = workDir() + "/" + name;
    std::ofstream(path, std::ios::binary | std::ios::trunc).write(reinterpret_cast<const char*>(data), std::streamsize(size));
    return path;
}

void loadCt(const std::string& path) {
    engine::CtLoadParams params;
    // Small enough that a header claiming a large (but legal) volume is refused at once instead
    // of being read slowly under the sanitizers: the fuzzer looks for crashes, not for big CTs.
    params.maxDenseBytes = std::uint64_t(16) << 20;
    const engine::CtHeader header = engine::readCtHeader(path, params);
    (void)header;
    auto grid = engine::loadCt(path, params);
    (void)grid;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
    engine::initializeLibraries();
    engine::setSingleAllocationLimit(kAllocationLimit);
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    try {
#if CTFIX_FUZZ_TARGET == 1
        loadCt(writeInput(data, size, "input.nii"));
#elif CTFIX_FUZZ_TARGET == 2
        loadCt(writeInput(data, size, "input.nrrd"));
#elif CTFIX_FUZZ_TARGET == 3
        loadCt(writeInput(data, size, "input.mha"));
#elif CTFIX_FUZZ_TARGET == 4
        // A DICOM series folder with this one file in it.
        std::filesystem::create_directories(workDir() + "/dicom");
        writeInput(data, size, "dicom/slice.dcm");
        loadCt(workDir() + "/dicom");
#elif CTFIX_FUZZ_TARGET == 5
        loadCt(writeInput(data, size, "input.vdb"));
#elif CTFIX_FUZZ_TARGET == 6
        engine::analyzePlate(engine::readMesh(writeInput(data, size, "plate.stl")), "plate.stl");
#elif CTFIX_FUZZ_TARGET == 7
        engine::analyzePlate(engine::readMesh(writeInput(data, size, "plate.obj")), "plate.obj");
#elif CTFIX_FUZZ_TARGET == 8
        engine::analyzePlate(engine::readMesh(writeInput(data, size, "plate.ply")), "plate.ply");
#elif CTFIX_FUZZ_TARGET == 9
        engine::readSlicerMarkups(writeInput(data, size, "picks.mrk.json"));
#elif CTFIX_FUZZ_TARGET == 10
        tools::readPoseFile(writeInput(data, size, "pose.json"));
#else
#error "CTFIX_FUZZ_TARGET must be 1..10"
#endif
    } catch (const engine::InvalidInput&) {
    } catch (const engine::IoError&) {
    } catch (const std::bad_alloc&) {
        // A file that asks for more memory than there is: ctfix reports "out of memory" with
        // exit 3 (tools/common/exit_codes.cpp), as documented in docs/errors.md.
    }
    return 0;
}
