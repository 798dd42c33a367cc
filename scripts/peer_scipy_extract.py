#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Peer recipe for `ctfix extract` (issue 5): what users otherwise do to get an outer bone
surface without inner walls — threshold, scipy.ndimage.binary_closing (a ball of radius δ/2,
which bridges openings narrower than δ) and binary_fill_holes (which removes the canal), then
VTK's flying edges on the filled mask. Same NIfTI volume, threshold and δ as ctfix.
Prints JSON: wall seconds per step and in total (file read to the written surface; the
interpreter's start-up and imports are not in it: scripts/bench.sh times the whole process),
peak RSS of this process, triangles. With out.stl, writes the surface there (binary STL, as
`ctfix extract` writes R).
Usage: peer_scipy_extract.py volume.nii threshold_hu hole_diameter_mm [out.stl]"""
import json
import resource
import sys
import time

import numpy as np
import scipy
from scipy import ndimage
import vtk
from vtk.util import numpy_support


def read_nifti(path):
    raw = open(path, "rb").read()
    dims = np.frombuffer(raw[40:56], dtype="<i2")
    assert np.frombuffer(raw[70:72], dtype="<i2")[0] == 4, "int16 NIfTI expected"
    pixdim = np.frombuffer(raw[76:108], dtype="<f4")
    offset = int(np.frombuffer(raw[108:112], dtype="<f4")[0])
    nx, ny, nz = (int(d) for d in dims[1:4])
    data = np.frombuffer(raw[offset:offset + 2 * nx * ny * nz], dtype="<i2").reshape(nz, ny, nx)
    return data, float(pixdim[1])


def ball(radius):
    r = int(np.ceil(radius))
    z, y, x = np.mgrid[-r:r + 1, -r:r + 1, -r:r + 1]
    return (x * x + y * y + z * z) <= radius * radius


def main():
    path, threshold, delta = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
    steps = {}
    t0 = time.perf_counter()
    volume, h = read_nifti(path)
    steps["read"] = time.perf_counter() - t0
    t = time.perf_counter()
    mask = volume >= threshold
    steps["threshold"] = time.perf_counter() - t
    t = time.perf_counter()
    closed = ndimage.binary_closing(mask, structure=ball(0.5 * delta / h))
    steps["binary_closing"] = time.perf_counter() - t
    t = time.perf_counter()
    filled = ndimage.binary_fill_holes(closed)
    steps["binary_fill_holes"] = time.perf_counter() - t
    t = time.perf_counter()
    image = vtk.vtkImageData()
    image.SetDimensions(filled.shape[2], filled.shape[1], filled.shape[0])
    image.SetSpacing(h, h, h)
    image.GetPointData().SetScalars(numpy_support.numpy_to_vtk(filled.astype(np.uint8).ravel(), deep=True))
    fe = vtk.vtkFlyingEdges3D()
    fe.SetInputData(image)
    fe.SetValue(0, 0.5)
    fe.ComputeNormalsOff()
    fe.ComputeGradientsOff()
    fe.ComputeScalarsOff()
    fe.Update()
    steps["flying_edges"] = time.perf_counter() - t
    if len(sys.argv) > 4:
        t = time.perf_counter()
        writer = vtk.vtkSTLWriter()
        writer.SetInputConnection(fe.GetOutputPort())
        writer.SetFileTypeToBinary()
        writer.SetFileName(sys.argv[4])
        writer.Write()
        steps["write_stl"] = time.perf_counter() - t
    total = time.perf_counter() - t0
    print(json.dumps({"recipe": "scipy binary_closing + binary_fill_holes + vtkFlyingEdges3D",
                      "scipy": scipy.__version__, "vtk": vtk.vtkVersion.GetVTKVersion(),
                      "closing_radius_voxels": 0.5 * delta / h, "steps_s": steps, "total_s": total,
                      "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
                      "triangles": fe.GetOutput().GetNumberOfCells()}))


main()
