# SPDX-License-Identifier: Apache-2.0
add_executable(engine_bench
    bench_main.cpp
    support/bench_support.cpp
    cutting/cutting_bench.cpp
    evolution/outer_front_bench.cpp
    io/load_bench.cpp
    machine_bench.cpp
    meshing/dual_contouring_bench.cpp
)
target_include_directories(engine_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(engine_bench PRIVATE engine benchmark::benchmark engine_warnings)

# The ITK peer of `ctfix extract` (issue 7 (b); scripts/bench.sh builds it on request:
# scripts/build.sh release peer_itk_extract). Not part of the normal build or CI. ITK only, no
# engine code; the same compile options as the engine (C++17, -O3, -march=x86-64-v2), since ITK's
# filters are templates compiled here. This find_package sets ITK_LIBRARIES in this directory only.
find_package(ITK REQUIRED COMPONENTS ITKCommon ITKIOImageBase ITKIONIFTI ITKThresholding
             ITKMathematicalMorphology ITKBinaryMathematicalMorphology ITKLabelMap)
add_executable(peer_itk_extract EXCLUDE_FROM_ALL peer_itk_extract.cpp)
target_include_directories(peer_itk_extract SYSTEM PRIVATE ${ITK_INCLUDE_DIRS})
target_link_libraries(peer_itk_extract PRIVATE ${ITK_LIBRARIES} engine_options engine_warnings)
