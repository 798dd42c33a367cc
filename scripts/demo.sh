#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Runs ctfix's main job on the embedded default input: a generated long-bone phantom.
# Installs missing Debian packages and builds first. Idempotent: re-running replaces the
# previous demo output. Usage: scripts/demo.sh [output-folder]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
scripts/build.sh release ctfix >/dev/null
out="${1:-$here/demo-output}"
ctfix="$here/build/bin/ctfix"
mkdir -p "$out"
"$ctfix" phantom --preset long-bone --out "$out/phantom.nii.gz" --force -q
threshold=$(/usr/bin/python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['suggested']['threshold_hu'])" "$out/phantom.nii.gz.json")
"$ctfix" mesh --ct "$out/phantom.nii.gz" --threshold "$threshold" --out "$out/bone.stl" \
    --stages "$out/stages.vdb" --report "$out/mesh-report.json" --preview "$out/bone.png" --force -q
echo
echo "Demo outputs in $out:"
echo "  phantom.nii.gz       the default input (a long bone with canal, foramina, a second bone)"
echo "  phantom.nii.gz.json  its exact geometry and suggested picks"
echo "  bone.stl             iso-surface of the bone (dual contouring), LPS mm"
echo "  stages.vdb           grids ct, chi, boundary (open with vdb_view)"
echo "  mesh-report.json     mesh quality and stage timings"
echo "  bone.png             a picture of the mesh (anterior view)"
