#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Builds ctfix and runs the whole test suite (what CI runs through .ci/run):
#   1. the release build (assertions on, warnings as errors) and every test;
#   2. the same suite under AddressSanitizer + UndefinedBehaviorSanitizer (clang, preset 'fuzz'),
#      which also builds the libFuzzer targets and runs each for CTFIX_FUZZ_SECONDS (default 30);
#   3. the parallel stages' tests under ThreadSanitizer (preset 'tsan').
# Installs missing Debian packages first. Idempotent. CTFIX_SANITIZERS=0 runs step 1 only
# (for quick local iterations; CI runs all three).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
jobs="$(nproc)"
scripts/build.sh release
ctest --test-dir build --output-on-failure -j "$jobs" --timeout 1500 "$@"
if [ "${CTFIX_SANITIZERS:-1}" = 0 ]; then
    exit 0
fi

echo "== ASan + UBSan: the test suite, then the fuzzers =="
scripts/build.sh fuzz
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:detect_stack_use_after_return=0"
export LSAN_OPTIONS="suppressions=$here/tests/sanitizers/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:suppressions=$here/tests/sanitizers/ubsan.supp"
ctest --test-dir build-fuzz --output-on-failure -j "$jobs" --timeout 3000 "$@"
scripts/fuzz.sh "${CTFIX_FUZZ_SECONDS:-30}"

echo "== TSan: the parallel stages =="
scripts/build.sh tsan engine_tests ctfix
export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$here/tests/sanitizers/tsan.supp"
# Every stage that runs in parallel: loading, threshold, boundary, normals, meshing, cutting,
# the level set (sparse vs dense with 1 and 2 threads), leaks, hole filling, the fixture.
build-tsan/bin/engine_tests --gtest_brief=1 \
    --gtest_filter='CtReader.ThreadCount*:Threshold.*:Boundary.*:Normals.*:DualContouring*:Cutting*:CuttingPlane*:Region*:Caps*:Parameters/OuterFrontEquality.*:OuterFront.*:HoleFilling*:OuterSurface*:Modes/FixtureOnTube.*:Fixture.*'
