#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The print-ready fixture as a slicer reads it (issue 29): `ctfix run` with its default plate on
# a wavy phantom shaft, then Debian's PrusaSlicer slices fixture_print.3mf from the command line.
# Passes when PrusaSlicer exits 0, reports no mesh repair, and its G-code reaches the part's full
# height (a slicer that dropped part of the solid would stop lower) over the part's footprint.
# Installs prusa-slicer when missing (needs root; skipped, 77, otherwise).
# Usage: prusa_slice_test.sh path/to/ctfix
set -euo pipefail
ctfix="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
py=/usr/bin/python3
if ! command -v prusa-slicer >/dev/null; then
    if [ "$(id -u)" != 0 ]; then
        echo "SKIP: prusa-slicer is not installed and installing it needs root"
        exit 77
    fi
    source "$here/scripts/deps.sh"
    ctfix_install_packages prusa-slicer
fi
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

"$ctfix" phantom --size 128,128,160 --spacing 0.5 --radius-variation 0.12 --wavelength 30 \
    --out "$tmp/p.nii.gz" -q >/dev/null
args="$("$py" - "$tmp/p.nii.gz.json" "$tmp/p.nii.gz" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))["suggested"]
xyz = lambda v: ",".join(repr(float(c)) for c in v)
print(f"--ct {sys.argv[2]} --threshold {s['threshold_hu']} --hole-diameter {s['hole_diameter_mm']} "
      f"--start={xyz(s['start_lps_mm'])} --end={xyz(s['end_lps_mm'])}")
PY
)"
# shellcheck disable=SC2086
"$ctfix" run $args --no-stages --no-preview -q --out "$tmp/run" >/dev/null || fail "ctfix run failed"

prusa-slicer --export-gcode "$tmp/run/fixture_print.3mf" --output "$tmp/part.gcode" >"$tmp/slicer.log" 2>&1 ||
    { cat "$tmp/slicer.log"; fail "prusa-slicer exited $?"; }
[ -s "$tmp/part.gcode" ] || fail "no G-code written"
if grep -i -E "repair|fixed|manifold|error|warning" "$tmp/slicer.log"; then
    fail "PrusaSlicer reported problems with the mesh"
fi
"$py" - "$tmp/run/report.json" "$tmp/part.gcode" <<'PY' || exit 1
import json, re, sys
rep = json.load(open(sys.argv[1]))["fixture"]["print"]
height = rep["extent_mm"][2]
layers, xs, ys = [], [], []
for line in open(sys.argv[2]):
    if line.startswith(";Z:"):
        layers.append(float(line[3:]))
    elif line.startswith("G1 ") and " E" in line and ";" not in line.split(" E")[0]:
        m = re.search(r"X([-0-9.]+) Y([-0-9.]+)", line)
        if m and layers and layers[-1] > 0.5:   # above the skirt's first layer: the part itself
            xs.append(float(m.group(1))); ys.append(float(m.group(2)))
if not layers:
    sys.exit("FAIL: no layers in the G-code")
top = max(layers)
print(f"part height {height:.2f} mm, {len(layers)} layers, top layer at {top:.2f} mm")
if not (height - 0.5 <= top <= height + 0.05):
    sys.exit(f"FAIL: the slicer's top layer ({top:.2f} mm) does not reach the part's height ({height:.2f} mm)")
dx, dy = max(xs) - min(xs), max(ys) - min(ys)
ext = rep["extent_mm"]
print(f"extrusion above the first layer spans {dx:.1f} × {dy:.1f} mm; the part {ext[0]:.1f} × {ext[1]:.1f} mm")
if dx < 0.8 * ext[0] or dy < 0.6 * ext[1]:
    sys.exit("FAIL: the sliced part is smaller than the fixture")
PY
echo "PASS"
