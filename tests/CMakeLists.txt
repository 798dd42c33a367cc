# SPDX-License-Identifier: Apache-2.0
include(GoogleTest)

add_library(engine_test_support STATIC support/test_support.cpp support/surface_truth.cpp support/level_set_case.cpp)
target_include_directories(engine_test_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(engine_test_support PUBLIC engine GTest::gtest nlohmann_json::nlohmann_json PRIVATE engine_warnings)
target_compile_definitions(engine_test_support PUBLIC CTFIX_BINARY="$<TARGET_FILE:ctfix>")

# Fast unit tests (each well under a second).
add_executable(engine_tests
    support/test_main.cpp
    core/allocation_cap_test.cpp
    core/atomic_output_test.cpp
    core/dense_mask_test.cpp
    core/meeting_for_test.cpp
    core/mask_ops_test.cpp
    core/distance_transform_test.cpp
    cutting/cutting_test.cpp
    evolution/array_pool_test.cpp
    evolution/outer_front_test.cpp
    fixture/fixture_test.cpp
    holes/outer_surface_test.cpp
    io/ct_reader_test.cpp
    io/dicom_geometry_test.cpp
    io/dicom_multiframe_test.cpp
    io/streaming_load_test.cpp
    meshing/display_mesh_test.cpp
    meshing/dual_contouring_test.cpp
    meshing/plane_clip_test.cpp
    meshing/self_intersections_test.cpp
    preview/render_test.cpp
    report/report_page_test.cpp
    pipeline/cli_admesh_test.cpp
    pipeline/cli_bad_input_test.cpp
    pipeline/cli_cut_test.cpp
    pipeline/cli_dicom_geometry_test.cpp
    pipeline/cli_extract_test.cpp
    pipeline/cli_fixture_test.cpp
    pipeline/cli_robustness_test.cpp
    volume/bone_mask_test.cpp
)
target_link_libraries(engine_tests PRIVATE engine_test_support tools_common engine_warnings ${TEEM_LIBRARY}
                      ${NIFTI2_LIBRARY} ${ZNZ_LIBRARY} gdcmMSFF nlohmann_json::nlohmann_json)
target_include_directories(engine_tests SYSTEM PRIVATE ${NIFTI_INCLUDE_DIR}/.. ${NIFTI_INCLUDE_DIR} ${GDCM_INCLUDE_DIRS})
add_dependencies(engine_tests ctfix)
target_compile_definitions(engine_tests PRIVATE CTFIX_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(engine_tests DISCOVERY_TIMEOUT 60)
# ITK's NRRD reader for the outputs Slicer and ITK-SNAP read: its headers in one file only.
target_sources(engine_tests PRIVATE support/itk_nrrd.cpp)
target_link_libraries(engine_tests PRIVATE ${ITK_LIBRARIES})
target_include_directories(engine_tests SYSTEM PRIVATE ${ITK_INCLUDE_DIRS})

# The level-set sweep over voxel sizes, cortices, samplings and seeds (scripts/level_set_sweep.py
# runs all of it; the unit tests a spread subset).
add_executable(level_set_sweep evolution/level_set_sweep_main.cpp)
target_link_libraries(level_set_sweep PRIVATE engine_test_support engine_warnings)
add_executable(level_set_sweep_tests support/test_main.cpp evolution/level_set_sweep_test.cpp)
target_link_libraries(level_set_sweep_tests PRIVATE engine_test_support engine_warnings)
gtest_discover_tests(level_set_sweep_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "sweep" TIMEOUT 900)

# `ctfix run` with its default plate over a family of shafts and voxel sizes (issue 29), and
# touching bones and sites that are not shafts (issue 28).
add_executable(fixture_family_tests support/test_main.cpp pipeline/cli_fixture_family_test.cpp
               pipeline/cli_touching_bones_test.cpp)
target_link_libraries(fixture_family_tests PRIVATE engine_test_support engine_warnings)
add_dependencies(fixture_family_tests ctfix)
# Each test spawns several `ctfix` runs at 0.5 mm; the limit leaves room for a loaded machine.
gtest_discover_tests(fixture_family_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "slow" TIMEOUT 1500)

# The print-ready fixture sliced by Debian's PrusaSlicer (installed when missing; skipped, 77,
# without root). Not under the sanitizers: the slicer is the subject, not ctfix's memory.
if(NOT ENGINE_SANITIZE)
    add_test(NAME cli.prusa_slicer_slices_the_print_ready_fixture
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/pipeline/prusa_slice_test.sh $<TARGET_FILE:ctfix>)
    set_tests_properties(cli.prusa_slicer_slices_the_print_ready_fixture PROPERTIES LABELS "slow;print" TIMEOUT 900
                         SKIP_RETURN_CODE 77)
endif()

# report.html in headless Chromium with software WebGL (Debian's chromium, installed by
# scripts/test.sh): the 3D view renders R, toggles work, no console error, no network request.
# Not under the sanitizers: the browser is the subject.
if(NOT ENGINE_SANITIZE)
    add_test(NAME cli.report_html_in_chromium
             COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/report/report_html_test.py $<TARGET_FILE:ctfix>)
    set_tests_properties(cli.report_html_in_chromium PROPERTIES LABELS "report" TIMEOUT 600)
endif()

# The stage grids as users inspect them: vdb_print and python3-openvdb (Debian's python).
add_test(NAME cli.stages_readable_by_vdb_tools
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/pipeline/check_stages.py $<TARGET_FILE:ctfix>)

# A 512 × 512 × 4000 volume (2 GiB dense int16) through `ctfix extract` under a 600 MiB
# address-space limit (issue 7). Not under the sanitizers: their shadow memory needs terabytes
# of address space.
if(NOT ENGINE_SANITIZE)
    add_test(NAME cli.large_volume_under_600MiB_address_space
             COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/pipeline/large_volume_test.py $<TARGET_FILE:ctfix> 600 4000)
    set_tests_properties(cli.large_volume_under_600MiB_address_space PROPERTIES LABELS "long" TIMEOUT 900 RUN_SERIAL TRUE)
endif()

# The batch workflow (issue 9): workflows/Snakefile on three small phantom cases, one broken.
# Needs the snakemake package (scripts/deps.sh); skipped (77) without it.
add_test(NAME workflow.snakemake
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/workflow/test_workflow.sh $<TARGET_FILE:ctfix>)
set_tests_properties(workflow.snakemake PROPERTIES LABELS "slow;workflow" TIMEOUT 600 SKIP_RETURN_CODE 77)

# The same workflow through its Slurm profile on a one-node Slurm that the test starts on
# 127.0.0.1 (issue 33): installs Debian's munge and Slurm if missing; needs root (skipped, 77,
# otherwise). Not under the sanitizers: its memory-limit case is sized for the release binary.
if(NOT ENGINE_SANITIZE)
    add_test(NAME workflow.slurm COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/workflow/slurm_cluster.sh $<TARGET_FILE:ctfix>)
    set_tests_properties(workflow.slurm PROPERTIES LABELS "slow;workflow;slurm" TIMEOUT 900 RUN_SERIAL TRUE
                         SKIP_RETURN_CODE 77)
endif()
