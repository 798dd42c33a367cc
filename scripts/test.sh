#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Builds ctfix and runs the whole test suite (what CI runs through .ci/run):
#   1. the release build (assertions on, warnings as errors) and every test;
#   2. the same suite under AddressSanitizer + UndefinedBehaviorSanitizer (clang, preset 'fuzz'),
#      which also builds the libFuzzer targets and runs every file of their corpora (seeds and
#      regression inputs; ctest label "fuzz").
# Timed fuzzing (scripts/fuzz.sh) and ThreadSanitizer (preset 'tsan') are run by hand for now:
# docs/robustness.md says why and what they found.
# Installs missing Debian packages first. Idempotent. CTFIX_SANITIZERS=0 runs step 1 only.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
jobs="$(nproc)"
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
