# SPDX-License-Identifier: Apache-2.0
cmake_minimum_required(VERSION 3.21)
project(ctfix VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Patient-specific bone fixtures from CT (Liu, Suzuki, Ohtake 2011) on OpenVDB")

option(ENGINE_BUILD_TESTS "Build the GoogleTest suite" ${PROJECT_IS_TOP_LEVEL})
option(ENGINE_BUILD_BENCH "Build the Google Benchmark suite" ${PROJECT_IS_TOP_LEVEL})
option(ENGINE_WERROR "Treat warnings as errors" OFF)
option(ENGINE_ENABLE_ASSERTS "Keep ENGINE_ASSERT checks in optimised builds" OFF)
set(ENGINE_SANITIZE "" CACHE STRING "Sanitizers: 'address;undefined' or 'thread'")

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
    set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
    set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

# Debian ships OpenVDB's find module outside CMake's default search path.
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB ${PROJECT_SOURCE_DIR}/cmake)
find_package(OpenVDB REQUIRED)
find_package(TBB REQUIRED COMPONENTS tbb)
find_package(Blosc REQUIRED)
find_package(GDCM REQUIRED)
find_package(ITK REQUIRED COMPONENTS ITKIOImageBase ITKIONRRD ITKIOMeta ITKIOTransformBase ITKIOTransformInsightLegacy)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(PNG REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIB3MF REQUIRED IMPORTED_TARGET lib3MF)
pkg_check_modules(ASSIMP REQUIRED IMPORTED_TARGET assimp)
pkg_check_modules(ISAL REQUIRED IMPORTED_TARGET libisal)
# Text, lines and scaling for the annotated preview pictures (legend, scale bar, orientation).
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo)
# teem's nrrd library for Slicer's segmentation NRRD (a list axis of layers, which ITK's writer
# cannot label).
find_library(TEEM_LIBRARY teem REQUIRED)
find_path(TEEM_INCLUDE_DIR teem/nrrd.h REQUIRED)
# CGAL (header-only; GMP/MPFR for exact predicates) for the fixture's 2D meshing and queries.
set(CGAL_DO_NOT_WARN_ABOUT_CMAKE_BUILD_TYPE TRUE)
find_package(CGAL REQUIRED)
# Debian's NIFTI CMake package points at non-existent paths; find the libraries directly.
find_path(NIFTI_INCLUDE_DIR nifti2_io.h PATH_SUFFIXES nifti REQUIRED)
find_library(NIFTI2_LIBRARY nifti2 REQUIRED)
find_library(ZNZ_LIBRARY znz REQUIRED)
find_package(ZLIB REQUIRED)

add_library(engine_warnings INTERFACE)
target_compile_options(engine_warnings INTERFACE -Wall -Wextra -Wno-unused-parameter
                       $<$<BOOL:${ENGINE_WERROR}>:-Werror>)

add_library(engine_options INTERFACE)
target_compile_features(engine_options INTERFACE cxx_std_17)
# Bit-identical results across thread counts and between the engine and its dense reference
# need IEEE arithmetic without contraction into FMA.
target_compile_options(engine_options INTERFACE -ffp-contract=off)
# x86-64-v2 (2009+: POPCNT, SSE4.2, no FMA) for the bit-mask kernels; results stay bit-identical.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
    target_compile_options(engine_options INTERFACE -march=x86-64-v2)
endif()
if(ENGINE_ENABLE_ASSERTS)
    target_compile_definitions(engine_options INTERFACE ENGINE_ENABLE_ASSERTS=1)
endif()
if(ENGINE_SANITIZE)
    string(REPLACE ";" "," _san "${ENGINE_SANITIZE}")
    # UBSan stops at the first report, except for alignment and bool, which
    # tests/sanitizers/ubsan.supp filters to two third-party headers: oneTBB's concurrent_hash_map
    # iterators (inside OpenVDB's trees) are tagged pointers, and OpenVDB's RootNode::readTopology
    # reads a file byte straight into a bool (a damaged .vdb; found by fuzz_vdb).
    target_compile_options(engine_options INTERFACE -fsanitize=${_san} -fno-omit-frame-pointer
                           -fno-sanitize-recover=undefined
                           $<$<CXX_COMPILER_ID:Clang>:-fsanitize-recover=alignment,bool>)
    target_link_options(engine_options INTERFACE -fsanitize=${_san})
endif()

add_subdirectory(engine)
add_subdirectory(tools)

if(ENGINE_BUILD_TESTS)
    enable_testing()
    find_package(GTest REQUIRED)
    add_subdirectory(tests)
endif()
if(ENGINE_BUILD_BENCH)
    find_package(benchmark REQUIRED)
    add_subdirectory(bench)
endif()
option(ENGINE_BUILD_FUZZ "libFuzzer targets for every input parser (clang; preset 'fuzz')" OFF)
if(ENGINE_BUILD_FUZZ)
    if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
        message(FATAL_ERROR "ENGINE_BUILD_FUZZ needs clang (libFuzzer): use the 'fuzz' preset")
    endif()
    enable_testing()
    add_subdirectory(tests/fuzz)
endif()
