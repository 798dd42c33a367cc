#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""ctfix mesh --stages writes grids that vdb_print and python3-openvdb read, with the right
names, types and relations (chi ⊂ ct ≥ ρ0, boundary ⊂ chi)."""
import json
import subprocess
import sys
import tempfile

import numpy as np
import pyopenvdb as vdb

ctfix = sys.argv[1]
with tempfile.TemporaryDirectory() as d:
    subprocess.run([ctfix, "phantom", "--size", "48,44,40", "--spacing", "0.8", "--out",
                    d + "/p.nii", "-q"], check=True)
    truth = json.load(open(d + "/p.nii.json"))
    rho0 = truth["suggested"]["threshold_hu"]
    subprocess.run([ctfix, "mesh", "--ct", d + "/p.nii", "--threshold", str(rho0), "--out",
                    d + "/m.stl", "--stages", d + "/s.vdb", "-q"], check=True)
    listing = subprocess.run(["vdb_print", "-l", d + "/s.vdb"], check=True,
                             capture_output=True, text=True).stdout
    for name in ("ct", "chi", "boundary"):
        assert "Name: " + name in listing, listing
    grids, meta = vdb.readAll(d + "/s.vdb")
    by = {g.name: g for g in grids}
    assert set(by) == {"ct", "chi", "boundary"}, by.keys()
    assert by["ct"].valueTypeName == "float"
    assert by["chi"].valueTypeName == "bool" and by["boundary"].valueTypeName == "bool"
    lo = by["ct"].evalActiveVoxelBoundingBox()[0]
    shape = tuple(int(x) for x in truth["grid"]["dims"])
    arrays = {}
    for n, g in by.items():
        a = np.zeros(shape, dtype=np.float32 if n == "ct" else bool)
        g.copyToArray(a, ijk=(0, 0, 0))
        arrays[n] = a
    chi, bnd, ct = arrays["chi"], arrays["boundary"], arrays["ct"]
    assert chi.sum() > 0 and bnd.sum() > 0
    assert np.all(ct[chi] >= rho0), "chi outside ct >= rho0"
    assert np.all(chi[bnd]), "boundary outside chi"
    # Transform: voxel size as the phantom's spacing.
    assert abs(by["chi"].transform.voxelSize()[0] - 0.8) < 1e-6
    # ctfix extract's stages.vdb: every grid readable at once (τ is stored as whole numbers in
    # a float grid: this python3-openvdb has no int32 grids).
    s = truth["suggested"]
    xyz = lambda v: ",".join(repr(float(c)) for c in v)
    subprocess.run([ctfix, "extract", "--ct", d + "/p.nii", "--threshold", str(rho0), "--hole-diameter",
                    str(s["hole_diameter_mm"]), "--start=" + xyz(s["start_lps_mm"]), "--end=" + xyz(s["end_lps_mm"]),
                    "--snapshot-every", "10", "--no-preview", "--out", d + "/x", "-q"], check=True)
    grids, meta = vdb.readAll(d + "/x/stages.vdb")
    by = {g.name: g for g in grids}
    for name in ("ct", "chi", "region", "cap_start", "phi", "front", "tau", "front_between_caps", "ct_filled"):
        assert name in by, (name, sorted(by))
    # Every grid says what it is; the file says what made it.
    for n, g in by.items():
        assert g.metadata.get("description"), n
    assert by["phi"].metadata.get("units") == "mm" and by["ct"].metadata.get("units") == "HU"
    assert str(meta.get("creator", "")).startswith("ctfix "), meta
    assert meta.get("ctfix_input_ct") == d + "/p.nii", meta
    taus = [g for n, g in by.items() if n == "tau" or n.startswith("tau_")]
    assert len(taus) >= 2, sorted(by)
    for g in taus:
        assert g.valueTypeName == "float", (g.name, g.valueTypeName)
        values = [v for v, _, _ in [(x.value, 0, 0) for x in g.citerOnValues()]]
        assert values and all(float(v).is_integer() and v >= 0 for v in values), g.name
print("stages OK")
