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

add_executable(ctfix
    ctfix/main.cpp
    ctfix/cmd_cut.cpp
    ctfix/cmd_extract.cpp
    ctfix/cmd_fixture.cpp
    ctfix/cmd_run.cpp
    ctfix/cmd_info.cpp
    ctfix/cmd_mesh.cpp
    ctfix/cmd_phantom.cpp
)
target_link_libraries(ctfix PRIVATE tools_common engine engine_warnings)
