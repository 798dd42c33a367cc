# SPDX-License-Identifier: Apache-2.0
# libFuzzer targets (clang only): one binary per input parser, from one source. Seed corpora are
# in corpus/<name>/; scripts/fuzz.sh runs each for a while (CI: 30 s) and keeps what it finds.
set(CTFIX_FUZZ_TARGETS nifti nrrd metaimage dicom vdb stl obj ply markups pose)
set(_id 0)
foreach(name IN LISTS CTFIX_FUZZ_TARGETS)
    math(EXPR _id "${_id} + 1")
    add_executable(fuzz_${name} fuzz_readers.cpp)
    target_compile_definitions(fuzz_${name} PRIVATE CTFIX_FUZZ_TARGET=${_id})
    target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
    target_link_libraries(fuzz_${name} PRIVATE tools_common engine)
    # Every corpus file (seeds and regressions) must be handled cleanly: a plain ctest run.
    add_test(NAME fuzz.${name}.corpus COMMAND fuzz_${name} -runs=0 ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
    set_tests_properties(fuzz.${name}.corpus PROPERTIES LABELS "fuzz" ENVIRONMENT
                         "LSAN_OPTIONS=suppressions=${PROJECT_SOURCE_DIR}/tests/sanitizers/lsan.supp:print_suppressions=0;UBSAN_OPTIONS=halt_on_error=1:suppressions=${PROJECT_SOURCE_DIR}/tests/sanitizers/ubsan.supp")
endforeach()
