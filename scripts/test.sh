#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Builds ctfix and runs the whole test suite (what CI runs through .ci/run):
#   1. the release build (assertions on, warnings as errors) and every test;
#   2. the same suite under AddressSanitizer + UndefinedBehaviorSanitizer (clang, preset 'fuzz'),
#      which also builds the libFuzzer targets and runs every file of their corpora (seeds and
#      regression inputs; ctest label "fuzz");
#   3. timed fuzzing of every parser, CTFIX_FUZZ_SECONDS each (default 20; seed 1);
#   4. the tests of the parallel stages under ThreadSanitizer (preset 'tsan'), linked against
#      oneTBB rebuilt with -fsanitize=thread from Debian's source (scripts/tsan-deps.sh).
# docs/robustness.md says what each found. Installs missing Debian packages first. Idempotent.
# CTFIX_SANITIZERS=0 runs step 1 only.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
jobs="$(nproc)"
# What only the tests use: headless Chromium for report.html (cli.report_html_in_chromium).
source scripts/deps.sh
ctfix_install_packages chromium python3-websocket python3-pil
scripts/build.sh release
ctest --test-dir build --output-on-failure -j "$jobs" --timeout 1500 "$@"
if [ "${CTFIX_SANITIZERS:-1}" = 0 ]; then
    exit 0
fi

echo "== ASan + UBSan: the test suite and the fuzz corpora =="
scripts/build.sh fuzz
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:detect_stack_use_after_return=0"
export LSAN_OPTIONS="suppressions=$here/tests/sanitizers/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:suppressions=$here/tests/sanitizers/ubsan.supp"
ctest --test-dir build-fuzz --output-on-failure -j "$jobs" --timeout 3000 "$@"

echo "== timed fuzzing: ${CTFIX_FUZZ_SECONDS:-20} s per parser =="
# Every target is strict. (CTFIX_FUZZ_REPORT_ONLY="t1 t2" lists findings of those targets without
# failing, for a target whose open finding is inside a third-party library: none now.)
scripts/fuzz.sh "${CTFIX_FUZZ_SECONDS:-20}"

echo "== ThreadSanitizer: the parallel stages =="
scripts/tsan-deps.sh
scripts/build.sh tsan ctfix engine_tests
export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$here/tests/sanitizers/tsan.supp"
export LD_LIBRARY_PATH="$here/.deps/tbb-tsan/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
# In-process tests of every stage that runs in parallel (the CLI tests spawn processes and are
# covered by steps 1–2); Determinism runs `ctfix run` with 1, 2 and 4 threads. The load is a
# pipeline (StreamingLoad, the parallel stored→HU conversion), the slice previews render side by
# side (Preview); DenseMask loads and converts leaves in parallel; MeetingFor hands out chunks
# to racing threads.
parallel='^(ArrayPool|DenseMask|MeetingFor|Threshold|Boundary|Normals|Region|Caps|Cutting|CuttingPlane|DualContouring|NoisyManifold|DistanceTransform|VolumeStages|OuterFront|Parameters/OuterFrontEquality|Bones/OuterFrontCoarse|OuterSurface|HoleFilling|Fixture|Modes/FixtureOnTube|Determinism|StreamingLoad|Preview)[.]|^CtReader[.]StoredToHu'
ctest --test-dir build-tsan --output-on-failure -j "$jobs" --timeout 3000 -R "$parallel" "$@"
