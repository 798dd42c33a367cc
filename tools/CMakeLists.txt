# SPDX-License-Identifier: Apache-2.0
# report.html's assets, compiled in: three.js r111 and its orbit controls from Debian's
# libjs-three (MIT), the viewer and style sheet, and docs/errors.md (the advice for warnings).
set(CTFIX_THREE_DIR /usr/share/javascript/three CACHE PATH "Debian's libjs-three")
set(report_assets
    kThreeJs=${CTFIX_THREE_DIR}/three.min.js
    kOrbitControlsJs=${CTFIX_THREE_DIR}/examples/js/controls/OrbitControls.js
    kViewerJs=${CMAKE_CURRENT_SOURCE_DIR}/common/report_page.js
    kPageCss=${CMAKE_CURRENT_SOURCE_DIR}/common/report_page.css
    kErrorsMd=${PROJECT_SOURCE_DIR}/docs/errors.md)
set(report_asset_files)
foreach(entry IN LISTS report_assets)
    string(REGEX REPLACE "^[^=]*=" "" path "${entry}")
    list(APPEND report_asset_files "${path}")
endforeach()
add_custom_command(
    OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/report_assets.cpp
    COMMAND ${CMAKE_COMMAND} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/report_assets.cpp -DNAMESPACE=tools::assets
            "-DFILES=${report_assets}" -P ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
    DEPENDS ${report_asset_files} ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
    COMMENT "Embedding report.html's assets"
    VERBATIM)

add_library(tools_common STATIC
    common/cli_helpers.cpp
    common/console_progress.cpp
    common/exit_codes.cpp
    common/extract_job.cpp
    common/fixture_job.cpp
    common/job_options.cpp
    common/output_set.cpp
    common/previews.cpp
    common/report_page.cpp
    ${CMAKE_CURRENT_BINARY_DIR}/report_assets.cpp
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
