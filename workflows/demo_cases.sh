#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The batch demo's inputs (docs/batch.md): five small phantom cases in OUT/inputs and their case
# table OUT/cases.tsv. One case is broken on purpose (its picks are in the air, away from the
# bone), one has warnings (the defect-bone phantom with the default δ), one has a neighbouring
# bone touching the picked one (cut off before M: a bones_separated warning), one uses a Slicer
# markups file in RAS and overrides. Used by scripts/batch-demo.sh and the workflow's tests.
# Usage: workflows/demo_cases.sh OUT CTFIX
set -euo pipefail
if [ $# -ne 2 ]; then
    echo "usage: $0 OUT CTFIX" >&2
    exit 2
fi
out="$1"
ctfix="$2"
inputs="$out/inputs"
mkdir -p "$inputs"

# Small phantoms (64×64×76 voxels at 0.7 mm: about a second per stage) and one plate that fits
# between their picks.
for preset in long-bone curved-bone defect-bone touching-bones; do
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
long_bone, curved, defect, touching = (suggested(p) for p in ("long-bone", "curved-bone", "defect-bone", "touching-bones"))
# curved-bone's picks as 3D Slicer saves them: a markups file in RAS (X and Y negated).
ras = lambda v: [-v[0], -v[1], v[2]]
json.dump({"markups": [{"type": "Fiducial", "coordinateSystem": "RAS", "controlPoints": [
    {"label": "start", "position": ras(curved["start_lps_mm"])},
    {"label": "end", "position": ras(curved["end_lps_mm"])}]}]},
    open(os.path.join(out, "inputs", "curved-bone.mrk.json"), "w"), indent=2)
mid = [(a + b) / 2 for a, b in zip(long_bone["start_lps_mm"], long_bone["end_lps_mm"])]
# A start pick in the air: 4 mm inside a corner of the volume, at the start pick's height.
grid = json.load(open(os.path.join(out, "inputs", "long-bone.nii.gz.json")))["grid"]
air = [grid["origin_lps_mm"][0] + 4, grid["origin_lps_mm"][1] + 4, long_bone["start_lps_mm"][2]]
columns = ["case_id", "ct", "start", "end", "picks", "hole_diameter_mm", "threshold_hu", "plate",
           "pose", "place_at", "extract_args", "fixture_args"]
rows = [
    ["long-bone", "inputs/long-bone.nii.gz", xyz(long_bone["start_lps_mm"]), xyz(long_bone["end_lps_mm"]),
     "", long_bone["hole_diameter_mm"], long_bone["threshold_hu"], "inputs/plate.stl", "", xyz(mid), "", ""],
    ["curved-bone", "inputs/curved-bone.nii.gz", "", "", "inputs/curved-bone.mrk.json",
     curved["hole_diameter_mm"], curved["threshold_hu"], "inputs/plate.stl", "", "", "--smooth 0.25",
     "--thickness-mode uniform"],
    ["defect-bone", "inputs/defect-bone.nii.gz", xyz(defect["start_lps_mm"]), xyz(defect["end_lps_mm"]),
     "", defect["hole_diameter_mm"], defect["threshold_hu"], "inputs/plate.stl", "", "", "", ""],
    ["touching-bones", "inputs/touching-bones.nii.gz", xyz(touching["start_lps_mm"]), xyz(touching["end_lps_mm"]),
     "", touching["hole_diameter_mm"], touching["threshold_hu"], "inputs/plate.stl", "", "", "", ""],
    ["picks-in-the-air", "inputs/long-bone.nii.gz", xyz(air), xyz(long_bone["end_lps_mm"]), "",
     long_bone["hole_diameter_mm"], long_bone["threshold_hu"], "inputs/plate.stl", "", "", "", ""],
]
with open(os.path.join(out, "cases.tsv"), "w") as f:
    f.write("# ctfix batch demo (scripts/batch-demo.sh); docs/batch.md describes the columns\n")
    f.write("\t".join(columns) + "\n")
    for r in rows:
        f.write("\t".join(str(c) for c in r) + "\n")
PY

