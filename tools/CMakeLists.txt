# SPDX-License-Identifier: Apache-2.0
add_library(tools_common STATIC
    common/cli_helpers.cpp
    common/console_progress.cpp
    common/exit_codes.cpp
    common/extract_job.cpp
    common/fixture_job.cpp
    common/job_options.cpp
    common/output_set.cpp
    common/previews.cpp
)
target_include_directories(tools_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tools_common PUBLIC engine nlohmann_json::nlohmann_json CLI11::CLI11
                      PRIVATE engine_warnings)

# The program: ctfix-core. `ctfix` is its launcher (tools/launcher/main.cpp): it starts ctfix-core
# with glibc's malloc tunables (huge pages for the heap), which can only be set at start-up.
add_executable(ctfix-core
    ctfix/main.cpp
    ctfix/cmd_cut.cpp
    ctfix/cmd_extract.cpp
    ctfix/cmd_fixture.cpp
    ctfix/cmd_run.cpp
    ctfix/cmd_info.cpp
    ctfix/cmd_mesh.cpp
    ctfix/cmd_phantom.cpp
    ctfix/cmd_view.cpp
)
target_link_libraries(ctfix-core PRIVATE tools_common engine engine_warnings)

# libc only (it uses no C++ library: --as-needed drops libstdc++), so it starts in about a
# millisecond. engine_options: C++17 and, in sanitizer builds, the same instrumentation.
add_executable(ctfix launcher/main.cpp)
target_include_directories(ctfix PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(ctfix PRIVATE engine_options engine_warnings)
target_link_options(ctfix PRIVATE -Wl,--as-needed)
add_dependencies(ctfix ctfix-core)
