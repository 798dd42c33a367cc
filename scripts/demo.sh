#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Runs ctfix's main job on the embedded default input: a generated long-bone phantom, from CT
# to the outer bone surface R (cut, level set, hole filling). Installs missing Debian packages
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
echo
echo "Demo outputs in $out:"
echo "  phantom.nii.gz               the default input (a long bone with canal, foramina, a second bone)"
echo "  phantom.nii.gz.json          its exact geometry and suggested picks"
echo "  extract/outer_surface.stl    the outer bone surface R between the picks, LPS mm (also .ply)"
echo "  extract/stages.vdb           every stage grid (ct, chi, boundary, region, caps, phi, front, tau, ...);"
echo "                               open with vdb_view"
echo "  extract/report.json          parameters, planes, counts, timings, memory, quality of R"
echo "  extract/preview/             pictures of R and slices through the stages"
