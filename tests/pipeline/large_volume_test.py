#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""A volume far larger than memory allows densely still loads and runs (issue 7).

A 512 × 512 × 4000 MetaImage (raw int16: 2 GiB dense) holding a bone tube in air is written
slice by slice, then `ctfix extract` runs on it under an address-space limit of 600 MiB
(`prlimit --as`), so neither the loader nor any stage can hold the dense volume (int16 or float).
Checks: exit 0, R is one tube with its two cut ends (two boundary loops, manifold), R lies on the
tube's true outer wall, and the report's peak memory is below the limit.
Usage: large_volume_test.py <ctfix> [limit MiB (600)] [slices (4000)]
"""
import json
import math
import os
import subprocess
import sys
import tempfile

import numpy as np

ctfix = sys.argv[1]
limit_mib = int(sys.argv[2]) if len(sys.argv) > 2 else 600
nz = int(sys.argv[3]) if len(sys.argv) > 3 else 4000
nx = ny = 512
spacing = 0.5  # mm, isotropic: no resampling, the grid is the file's
dense_int16 = nx * ny * nz * 2
assert dense_int16 > 3 * limit_mib * 2**20, "the volume must not fit densely under the limit"

# The tube: axis along S (index z) through the middle, outer radius 12 mm, canal 7 mm, from
# slice 1000 to nz - 1000 (bone), cortical bone 1400 HU, marrow 40 HU, air -1000 HU.
cx, cy = (nx - 1) / 2 * spacing, (ny - 1) / 2 * spacing
r_out, r_in = 12.0, 7.0
z0, z1 = 1000, nz - 1000
x = np.arange(nx) * spacing - cx
y = np.arange(ny) * spacing - cy
# MetaImage stores x fastest: an image slice is [y][x].
r = np.sqrt(x[np.newaxis, :] ** 2 + y[:, np.newaxis] ** 2)
bone_slice = np.full((ny, nx), -1000, dtype=np.int16)
bone_slice[r <= r_out] = 1400
bone_slice[r <= r_in] = 40
air_slice = np.full((ny, nx), -1000, dtype=np.int16)

with tempfile.TemporaryDirectory(dir=os.environ.get("CTFIX_LARGE_TMP")) as d:
    raw = os.path.join(d, "big.raw")
    with open(raw, "wb") as f:
        for k in range(nz):
            f.write((bone_slice if z0 <= k < z1 else air_slice).tobytes())
    assert os.path.getsize(raw) == dense_int16
    with open(os.path.join(d, "big.mhd"), "w") as f:
        f.write("ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n"
                f"DimSize = {nx} {ny} {nz}\nElementSpacing = {spacing} {spacing} {spacing}\n"
                "Offset = 0 0 0\nTransformMatrix = 1 0 0 0 1 0 0 0 1\n"
                "ElementType = MET_SHORT\nElementDataFile = big.raw\n")
    # Picks on the outer wall (LPS mm: the index axes with a zero offset), 20 mm apart.
    mid = nz // 2 * spacing
    start = f"{cx + r_out:.3f},{cy:.3f},{mid - 10:.3f}"
    end = f"{cx + r_out:.3f},{cy:.3f},{mid + 10:.3f}"
    out = os.path.join(d, "x")
    cmd = ["prlimit", f"--as={limit_mib * 2**20}", ctfix, "extract", "--ct", os.path.join(d, "big.mhd"),
           "--threshold", "400", "--hole-diameter", "2", f"--start={start}", f"--end={end}",
           "--out", out, "-q"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    assert run.returncode == 0, f"exit {run.returncode}\n{run.stdout}\n{run.stderr}"
    report = json.load(open(os.path.join(out, "report.json")))
    surface = report["outer_surface"]
    assert surface["components"] == 1, surface
    assert surface["boundary_loops"] == 2, surface
    assert surface["non_manifold_edges"] == 0, surface
    peak = max(s["peak_rss_bytes"] for s in report["stages"])
    assert peak < limit_mib * 2**20, f"peak RSS {peak / 2**20:.0f} MiB over the {limit_mib} MiB limit"
    # R on the true outer wall: every vertex within one voxel of radius r_out about the axis.
    with open(os.path.join(out, "outer_surface.stl"), "rb") as f:
        data = f.read()
    n = int.from_bytes(data[80:84], "little")
    tri = np.frombuffer(data[84:84 + 50 * n], dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
    v = tri["v"].reshape(-1, 3).astype(np.float64)
    radial = np.hypot(v[:, 0] - cx, v[:, 1] - cy)
    worst = float(np.max(np.abs(radial - r_out)))
    assert worst <= spacing, f"a vertex of R is {worst:.3f} mm off the outer wall (the canal is at {r_in} mm)"
    print(f"ok: {nx}x{ny}x{nz} int16 ({dense_int16 / 2**30:.1f} GiB dense) under --as {limit_mib} MiB: "
          f"peak RSS {peak / 2**20:.0f} MiB, {surface['triangles']} triangles, worst radial error {worst:.3f} mm, "
          f"stages {', '.join(s['stage'] + ' ' + format(s['seconds'], '.1f') + ' s' for s in report['stages'])}")
