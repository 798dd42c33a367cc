#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Runs every libFuzzer target (build-fuzz/bin/fuzz_*, preset 'fuzz') for a while, starting from
# the seed corpus in tests/fuzz/corpus/<target>/ (copied: the repository is not changed).
# A crash, a sanitizer report, a timeout or an out-of-memory fails the script; the input is
# kept in build-fuzz/fuzz-findings/<target>/ — copy it into the target's corpus folder as a
# regression file once fixed (ctest runs every corpus file: label "fuzz").
# Usage: scripts/fuzz.sh [seconds-per-target (default 30)] [target ...]
# CTFIX_FUZZ_REPORT_ONLY="t1 t2": findings of these targets are listed but do not fail the run.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
seconds="${1:-30}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(nifti nrrd metaimage dicom vdb stl obj ply markups pose)
fi
export LSAN_OPTIONS="${LSAN_OPTIONS:-suppressions=$here/tests/sanitizers/lsan.supp:print_suppressions=0}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1:suppressions=$here/tests/sanitizers/ubsan.supp}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
status=0
summary=()
for t in "${targets[@]}"; do
    bin="build-fuzz/bin/fuzz_$t"
    [ -x "$bin" ] || { echo "fuzz.sh: $bin is missing: run scripts/build.sh fuzz" >&2; exit 2; }
    corpus="$work/$t"
    findings="build-fuzz/fuzz-findings/$t"
    mkdir -p "$corpus" "$findings"
    cp -r "tests/fuzz/corpus/$t/." "$corpus/"
    log="build-fuzz/fuzz-findings/$t.log"
    # One job, the given time; a single input may take at most 10 s and 2 GiB.
    # A fixed seed (CTFIX_FUZZ_SEED, default 1): CI repeats the sequence a local run has already
    # explored for longer, so it fails only on a regression, not on a new random find.
    extra=()
    if [ "$t" = dicom ]; then
        # Debian's GDCM is built with assertions and aborts on some malformed files (ctfix turns
        # that into exit 3: engine/core/abort_guard.h). Fuzz on through them (fork mode) and
        # fail only on a crash that is not such an assertion.
        extra=(-fork=1 -ignore_crashes=1)
    fi
    if "$bin" "$corpus" -seed="${CTFIX_FUZZ_SEED:-1}" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
        -print_final_stats=1 -artifact_prefix="$findings/" "${extra[@]}" >"$log" 2>&1; then
        ok=1
    else
        ok=0
    fi
    known=0
    unknown=0
    for a in "$findings"/crash-* "$findings"/timeout-* "$findings"/leak-* "$findings"/oom-*; do
        [ -e "$a" ] || continue
        # (The reproducer's own exit status is not the question: pipefail must not see it.)
        repro="$("$bin" -timeout=10 -rss_limit_mb=2048 "$a" 2>&1 || true)"
        if [ "$t" = dicom ] && grep -q "Assertion .* failed" <<<"$repro" && grep -q "Source/.*gdcm" <<<"$repro"; then
            known=$((known + 1))
        else
            unknown=$((unknown + 1))
        fi
    done
    runs="$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)"
    if [ "$unknown" -eq 0 ] && { [ "$ok" = 1 ] || [ "$known" -gt 0 ]; }; then
        note=""
        [ "$known" -gt 0 ] && note=", $known GDCM assertion abort(s) (third-party; ctfix exits 3)"
        summary+=("$t: clean for ${seconds} s, ${runs:-?} inputs, corpus $(ls "$corpus" | wc -l) files$note")
    elif [[ " ${CTFIX_FUZZ_REPORT_ONLY:-} " == *" $t "* ]]; then
        # Targets whose open findings are inside a third-party parser (docs/robustness.md):
        # reported, kept in build-fuzz/fuzz-findings/, but they do not fail the run.
        summary+=("$t: findings reported, not failing (open third-party findings, docs/robustness.md): $(ls "$findings" | wc -l) in $findings/")
    else
        status=1
        summary+=("$t: FAILED (see $log and $findings/)")
        tail -40 "$log" >&2
    fi
done
printf '%s\n' "${summary[@]}"
exit $status
