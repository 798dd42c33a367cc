#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Runs ctfix's main job on the embedded default input: a generated long-bone phantom, from CT
# to the outer bone surface R (cut, level set, hole filling), then a locking plate fitted to R
# (the fixture, ready to print). Installs missing Debian packages
# and builds first. Idempotent: re-running replaces the previous demo output.
# Usage: scripts/demo.sh [output-folder]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
scripts/build.sh release ctfix >/dev/null
out="${1:-$here/demo-output}"
ctfix="$here/build/bin/ctfix"
mkdir -p "$out"
"$ctfix" phantom --preset long-bone --out "$out/phantom.nii.gz" --force -q
# The phantom's suggested threshold, δ and picks (points on the bone surface, LPS mm).
read -r threshold delta start end < <(/usr/bin/python3 - "$out/phantom.nii.gz.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))["suggested"]
xyz = lambda v: ",".join(repr(float(c)) for c in v)
print(s["threshold_hu"], s["hole_diameter_mm"], xyz(s["start_lps_mm"]), xyz(s["end_lps_mm"]))
PY
)
"$ctfix" extract --ct "$out/phantom.nii.gz" --threshold "$threshold" --hole-diameter "$delta" \
    --start="$start" --end="$end" --out "$out/extract" --force
# A preliminary plate (what a CAD tool would give), placed between the picks along the bone.
"$ctfix" plate --length 40 --width 10 --thickness 3 --holes 3 --hole-diameter 3 --waist 0.2 \
    --out "$out/plate.stl" --force -q
"$ctfix" fixture --surface-from "$out/extract" --plate "$out/plate.stl" --out "$out/fixture" --force
echo
echo "Demo outputs in $out:"
echo "  phantom.nii.gz               the default input (a long bone with canal, foramina, a second bone)"
echo "  phantom.nii.gz.json          its exact geometry and suggested picks"
echo "  extract/outer_surface.stl    the outer bone surface R between the picks, LPS mm (also .ply)"
echo "  extract/stages.vdb           every stage grid (ct, chi, boundary, region, caps, phi, front, tau, ...);"
echo "                               open with vdb_view"
echo "  extract/report.json          parameters, planes, counts, timings, memory, quality of R"
echo "  extract/report.html          the same to read, with a 3D view of R, the bone, planes and picks;"
echo "                               open it in a browser (it needs no network)"
echo "  extract/preview/             pictures of R and slices through the stages"
echo "  plate.stl                    the preliminary plate model (ctfix plate)"
echo "  fixture/fixture.stl          the fixture: the plate with its bottom fitted to R, watertight,"
echo "                               LPS mm (also fixture.3mf); plate_posed.stl is the plate as placed"
echo "  fixture/report.json          volume, thickness, contact area, fit to R, pose"
echo "  fixture/report.html          the same to read, with a 3D view of R, the fixture and the plate"
echo "  fixture/preview/             the fixture on the bone"
