# SPDX-License-Identifier: Apache-2.0
add_executable(engine_bench
    bench_main.cpp
    support/bench_support.cpp
    cutting/cutting_bench.cpp
    evolution/outer_front_bench.cpp
    io/load_bench.cpp
    meshing/dual_contouring_bench.cpp
)
target_include_directories(engine_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(engine_bench PRIVATE engine benchmark::benchmark engine_warnings)
