#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The batch workflow (workflows/Snakefile, issue 9) end to end: a dry run, then a real run on
# three small phantom cases (two good, one with a CT that does not exist) and one malformed
# table row, from a case table in another folder than the working directory, with paths
# relative to the table and spaces in them. Checks the per-case outputs, the status files and
# summary.tsv, and that a second dry run has nothing to do.
# Usage: tests/workflow/test_workflow.sh CTFIX_BINARY
# Exit 0 pass, 1 fail, 77 skipped (snakemake not installed).
set -euo pipefail
if [ $# -lt 1 ]; then
    echo "usage: $0 CTFIX_BINARY" >&2
    exit 2
fi
ctfix="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
snakefile="$here/workflows/Snakefile"
py=/usr/bin/python3   # Debian's python (the first python3 on PATH may be another one)
if ! command -v snakemake >/dev/null; then
    echo "SKIP: snakemake is not installed (apt-get install snakemake)"
    exit 77
fi
[ -x "$ctfix" ] || { echo "FAIL: $ctfix is not executable"; exit 1; }

tmp="$(mktemp -d "${TMPDIR:-/tmp}/ctfix-workflow.XXXXXX")"
keep="${CTFIX_TEST_KEEP:-0}"   # CTFIX_TEST_KEEP=1 keeps the outputs
cleanup() { if [ "$keep" = 0 ]; then rm -rf "$tmp"; else echo "outputs kept in $tmp"; fi; }
trap cleanup EXIT
fail() { echo "FAIL: $*"; keep=1; exit 1; }

inputs="$tmp/in put"            # CTs, plate, picks
tables="$inputs/case tables"    # the table: its paths are relative to this folder
run="$tmp/run"                  # Snakemake's working directory (.snakemake, out/): no spaces, see docs/batch.md
mkdir -p "$tables" "$run"

# Two small long-bone phantoms (64×64×76 voxels at 0.7 mm) and a plate that fits between their
# picks (as tests/pipeline/cli_fixture_test.cpp).
for seed in 1 2; do
    "$ctfix" phantom --size 64,64,76 --spacing 0.7 --seed "$seed" --out "$inputs/p$seed.nii.gz" -q >/dev/null
done
"$ctfix" plate --length 22 --width 8 --thickness 2.5 --holes 2 --hole-diameter 2.5 \
    --out "$inputs/plate.stl" -q >/dev/null

# The table: good1 with start/end; good2 with a Slicer picks file, place_at and overrides (an
# iteration cap low enough to raise a warning); broken with a CT that does not exist; badrow
# with a malformed pick (a table error: no ctfix run).
"$py" - "$inputs" "$tables/cases.tsv" <<'PY'
import json, os, sys
inputs, table = sys.argv[1], sys.argv[2]
s = {k: json.load(open(os.path.join(inputs, f"{k}.nii.gz.json")))["suggested"] for k in ("p1", "p2")}
xyz = lambda v: ",".join(repr(float(c)) for c in v)
json.dump({"markups": [{"type": "Fiducial", "coordinateSystem": "LPS", "controlPoints": [
    {"position": s["p2"]["start_lps_mm"]}, {"position": s["p2"]["end_lps_mm"]}]}]},
    open(os.path.join(inputs, "picks 2.mrk.json"), "w"))
mid = [(a + b) / 2 for a, b in zip(s["p2"]["start_lps_mm"], s["p2"]["end_lps_mm"])]
cols = ["case_id", "ct", "start", "end", "picks", "hole_diameter_mm", "threshold_hu", "plate",
        "pose", "place_at", "extract_args", "fixture_args"]
rows = [
    ["good1", "../p1.nii.gz", xyz(s["p1"]["start_lps_mm"]), xyz(s["p1"]["end_lps_mm"]), "",
     s["p1"]["hole_diameter_mm"], s["p1"]["threshold_hu"], "../plate.stl", "", "", "", ""],
    ["good2", "../p2.nii.gz", "", "", "../picks 2.mrk.json",
     s["p2"]["hole_diameter_mm"], s["p2"]["threshold_hu"], "../plate.stl", "", xyz(mid),
     "--max-iterations 25", "--thickness 2.5"],
    ["broken", "../missing.nii.gz", xyz(s["p1"]["start_lps_mm"]), xyz(s["p1"]["end_lps_mm"]), "",
     s["p1"]["hole_diameter_mm"], s["p1"]["threshold_hu"], "../plate.stl", "", "", "", ""],
    ["badrow", "../p1.nii.gz", "1,2", "3,4,5", "", 2.5, 775, "", "", "", "", ""],
]
with open(table, "w") as f:
    f.write("# test cases (comment lines and blank lines are ignored)\n")
    f.write("\t".join(cols) + "\n\n")
    for r in rows:
        f.write("\t".join(str(c) for c in r) + "\n")
PY

cd "$run"
sm=(snakemake -s "$snakefile" --config "cases=../in put/case tables/cases.tsv" "out=out put" "ctfix=$ctfix")

echo "== dry run"
"${sm[@]}" -n --quiet > "$tmp/dry.log" 2>&1 || { cat "$tmp/dry.log"; fail "dry run failed"; }
grep -Eq "extract +4" "$tmp/dry.log" || { cat "$tmp/dry.log"; fail "dry run does not plan 4 extract jobs"; }
grep -Eq "summary +1" "$tmp/dry.log" || { cat "$tmp/dry.log"; fail "dry run does not plan the summary"; }

echo "== run (--cores 2)"
start=$(date +%s)
"${sm[@]}" --cores 2 > "$tmp/run.log" 2>&1 || { tail -40 "$tmp/run.log"; fail "snakemake failed"; }
echo "   $(( $(date +%s) - start )) s"

echo "== outputs and summary"
out="$run/out put"
for c in good1 good2; do
    for f in extract/outer_surface.stl extract/report.json fixture/fixture.stl fixture/fixture.3mf \
             fixture/report.json status/extract.json status/fixture.json logs/extract.log logs/fixture.log; do
        [ -s "$out/$c/$f" ] || fail "$c: $f missing"
    done
done
[ ! -e "$out/broken/extract" ] || fail "broken: an extract folder was left"
[ ! -e "$out/broken/fixture" ] || fail "broken: a fixture folder was left"
[ -s "$out/broken/logs/extract.log" ] || fail "broken: no extract log"

"$py" - "$out" <<'PY' || fail "summary check"
import csv, json, os, sys
out = sys.argv[1]
rows = list(csv.DictReader(open(os.path.join(out, "summary.tsv")), delimiter="\t"))
errors = []
def check(cond, what):
    if not cond:
        errors.append(what)
check([r["case_id"] for r in rows] == ["good1", "good2", "broken", "badrow"], f"rows/order: {[r['case_id'] for r in rows]}")
by = {r["case_id"]: r for r in rows}
for c in ("good1", "good2"):
    r = by.get(c, {})
    check(r.get("status") == "ok", f"{c}: status {r.get('status')!r}, message {r.get('message')!r}")
    try:
        mean, mx = float(r["fit_mean_mm"]), float(r["fit_max_mm"])
        check(0 <= mean < 0.05 and mean <= mx, f"{c}: fit mean {mean} max {mx}")
        check(float(r["extract_s"]) > 0 and float(r["fixture_s"]) > 0, f"{c}: stage timings {r['extract_s']} {r['fixture_s']}")
        check(float(r["wall_s"]) > 0 and float(r["peak_rss_mib"]) > 10, f"{c}: wall {r['wall_s']} rss {r['peak_rss_mib']}")
    except (KeyError, ValueError) as e:
        check(False, f"{c}: numbers missing: {e}: {r}")
    check(os.path.isfile(os.path.join(out, r.get("fixture_stl", ""))), f"{c}: fixture_stl {r.get('fixture_stl')!r}")
    check(r.get("failed_stage") == "" and r.get("message") == "", f"{c}: failure columns set: {r}")
check(by["good1"]["warnings"] == "0" and by["good1"]["warning_codes"] == "", f"good1 warnings: {by['good1']}")
check(int(by["good2"]["warnings"]) >= 1 and "extract:iteration_cap" in by["good2"]["warning_codes"].split(","),
      f"good2 warnings: {by['good2']['warnings']} {by['good2']['warning_codes']!r}")
b = by["broken"]
check(b["status"] == "failed" and b["failed_stage"] == "extract" and b["exit_code"] == "3",
      f"broken: {b['status']} {b['failed_stage']} {b['exit_code']}")
check("missing.nii.gz" in b["message"], f"broken message: {b['message']!r}")
check(b["fit_mean_mm"] == "" and b["fixture_stl"] == "", f"broken has results: {b}")
fx = json.load(open(os.path.join(out, "broken", "status", "fixture.json")))
check(fx["skipped"] and not fx["ok"], f"broken fixture status: {fx}")
t = by["badrow"]
check(t["status"] == "failed" and t["failed_stage"] == "table" and "start" in t["message"]
      and "line" in t["message"], f"badrow: {t}")
for e in errors:
    print("  " + e)
print("   " + "\n   ".join("\t".join(r[k] for k in ("case_id", "status", "failed_stage", "exit_code", "warnings", "fit_mean_mm", "message")) for r in rows))
sys.exit(1 if errors else 0)
PY

echo "== second dry run: nothing to do"
"${sm[@]}" -n > "$tmp/dry2.log" 2>&1 || { cat "$tmp/dry2.log"; fail "second dry run failed"; }
grep -q "Nothing to be done" "$tmp/dry2.log" || { cat "$tmp/dry2.log"; fail "second dry run would re-run jobs"; }

echo "PASS"
