#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Batch processing on the workflow engine (docs/batch.md): generates four small phantom cases,
# writes their case table and runs workflows/Snakefile on them with Snakemake, then prints the
# summary. One case is broken on purpose (its picks are in the air, away from the bone) and one
# has warnings (the defect-bone phantom with the default δ): the workflow reports both and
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
inputs="$out/inputs"
mkdir -p "$inputs"

# Small phantoms (64×64×76 voxels at 0.7 mm: about a second per stage) and one plate that fits
# between their picks.
for preset in long-bone curved-bone defect-bone; do
    "$ctfix" phantom --preset "$preset" --size 64,64,76 --spacing 0.7 --out "$inputs/$preset.nii.gz" \
        --force -q >/dev/null
done
"$ctfix" plate --length 22 --width 8 --thickness 2.5 --holes 2 --hole-diameter 2.5 \
    --out "$inputs/plate.stl" --force -q >/dev/null

# The case table, from each phantom's suggested threshold, δ and picks. Its paths are relative
# to the table's folder.
/usr/bin/python3 - "$out" <<'PY'
import json, os, sys
out = sys.argv[1]
def suggested(preset):
    return json.load(open(os.path.join(out, "inputs", f"{preset}.nii.gz.json")))["suggested"]
xyz = lambda v: ",".join(f"{c:.3f}" for c in v)
long_bone, curved, defect = (suggested(p) for p in ("long-bone", "curved-bone", "defect-bone"))
# curved-bone's picks as 3D Slicer saves them: a markups file in RAS (X and Y negated).
ras = lambda v: [-v[0], -v[1], v[2]]
json.dump({"markups": [{"type": "Fiducial", "coordinateSystem": "RAS", "controlPoints": [
    {"label": "start", "position": ras(curved["start_lps_mm"])},
    {"label": "end", "position": ras(curved["end_lps_mm"])}]}]},
    open(os.path.join(out, "inputs", "curved-bone.mrk.json"), "w"), indent=2)
mid = [(a + b) / 2 for a, b in zip(defect["start_lps_mm"], defect["end_lps_mm"])]
# A start pick in the air: 4 mm inside a corner of the volume, at the start pick's height.
grid = json.load(open(os.path.join(out, "inputs", "long-bone.nii.gz.json")))["grid"]
air = [grid["origin_lps_mm"][0] + 4, grid["origin_lps_mm"][1] + 4, long_bone["start_lps_mm"][2]]
columns = ["case_id", "ct", "start", "end", "picks", "hole_diameter_mm", "threshold_hu", "plate",
           "pose", "place_at", "extract_args", "fixture_args"]
rows = [
    ["long-bone", "inputs/long-bone.nii.gz", xyz(long_bone["start_lps_mm"]), xyz(long_bone["end_lps_mm"]),
     "", long_bone["hole_diameter_mm"], long_bone["threshold_hu"], "inputs/plate.stl", "", "", "", ""],
    ["curved-bone", "inputs/curved-bone.nii.gz", "", "", "inputs/curved-bone.mrk.json",
     curved["hole_diameter_mm"], curved["threshold_hu"], "inputs/plate.stl", "", "", "--smooth 0.25",
     "--thickness-mode uniform"],
    ["defect-bone", "inputs/defect-bone.nii.gz", xyz(defect["start_lps_mm"]), xyz(defect["end_lps_mm"]),
     "", defect["hole_diameter_mm"], defect["threshold_hu"], "inputs/plate.stl", "", xyz(mid), "", ""],
    ["picks-in-the-air", "inputs/long-bone.nii.gz", xyz(air), xyz(long_bone["end_lps_mm"]), "",
     long_bone["hole_diameter_mm"], long_bone["threshold_hu"], "inputs/plate.stl", "", "", "", ""],
]
with open(os.path.join(out, "cases.tsv"), "w") as f:
    f.write("# ctfix batch demo (scripts/batch-demo.sh); docs/batch.md describes the columns\n")
    f.write("\t".join(columns) + "\n")
    for r in rows:
        f.write("\t".join(str(c) for c in r) + "\n")
PY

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
