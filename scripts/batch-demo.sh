#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Batch processing on the workflow engine (docs/batch.md): generates five small phantom cases,
# writes their case table and runs workflows/Snakefile on them with Snakemake, then prints the
# summary. One case is broken on purpose (its picks are in the air, away from the bone) and one
# has warnings (the defect-bone phantom with the default δ; the touching-bones one has its
# neighbour cut off, with a warning): the workflow reports them and
# finishes the others. Installs snakemake and the other Debian packages if missing and builds
# ctfix first. Idempotent: re-running regenerates the cases and replaces the previous results.
# Usage: scripts/batch-demo.sh [output-folder] [cores]   (default: batch-demo-output, all cores)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
source scripts/deps.sh
ctfix_install_packages snakemake
scripts/build.sh release ctfix >/dev/null
ctfix="$here/build/bin/ctfix"
out="${1:-$here/batch-demo-output}"
cores="${2:-$(nproc)}"
mkdir -p "$out"
out="$(cd "$out" && pwd)"
case "$out" in
    *" "*) echo "batch-demo: '$out' contains a space; Snakemake 7 cannot use such a working directory" >&2
           exit 2 ;;
esac
"$here/workflows/demo_cases.sh" "$out" "$ctfix"

echo "Running the workflow on $out/cases.tsv ($cores cores; Snakemake's log: $out/snakemake.log)..."
if ! snakemake -s "$here/workflows/Snakefile" --directory "$out" --cores "$cores" \
        --config cases="$out/cases.tsv" out="$out/results" ctfix="$ctfix" >"$out/snakemake.log" 2>&1; then
    tail -n 30 "$out/snakemake.log" >&2
    echo "batch-demo: snakemake failed; see $out/snakemake.log" >&2
    exit 1
fi
tail -n 1 "$out/snakemake.log"

echo
echo "Summary ($out/results/summary.tsv):"
/usr/bin/python3 - "$out/results/summary.tsv" <<'PY'
import csv, sys
rows = list(csv.reader(open(sys.argv[1]), delimiter="\t"))
shown = ["case_id", "status", "failed_stage", "exit_code", "warnings", "warning_codes",
         "fit_mean_mm", "fit_max_mm", "extract_s", "fixture_s", "peak_rss_mib"]
index = [rows[0].index(c) for c in shown]
table = [[r[i] for i in index] for r in rows]
widths = [max(len(r[i]) for r in table) for i in range(len(shown))]
for r in table:
    print("  " + "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
for r in rows[1:]:
    message = r[rows[0].index("message")]
    if message:
        print(f"  {r[0]}: {message}")
PY
echo
echo "Per case in $out/results/<case>/: extract/ (R, stages, report.json), fixture/ (fixture.stl,"
echo "fixture.3mf, report.json), status/*.json (exit code, message, time, peak RSS), logs/*.log."
