#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Peer baseline: VTK's flying edges on the same NIfTI volume at the same threshold.
Prints JSON: median seconds over the repeats (volume already in memory), triangles."""
import json
import statistics
import sys
import time

import numpy as np
import vtk
from vtk.util import numpy_support


def read_nifti(path):
    raw = open(path, "rb").read()
    dims = np.frombuffer(raw[40:56], dtype="<i2")
    assert np.frombuffer(raw[70:72], dtype="<i2")[0] == 4, "int16 NIfTI expected"
    offset = int(np.frombuffer(raw[108:112], dtype="<f4")[0])
    nx, ny, nz = (int(d) for d in dims[1:4])
    return np.frombuffer(raw[offset:offset + 2 * nx * ny * nz], dtype="<i2").reshape(nz, ny, nx)


def main():
    path, threshold = sys.argv[1], float(sys.argv[2])
    repeats = int(sys.argv[3]) if len(sys.argv) > 3 else 5
    volume = read_nifti(path)
    image = vtk.vtkImageData()
    image.SetDimensions(volume.shape[2], volume.shape[1], volume.shape[0])
    image.GetPointData().SetScalars(numpy_support.numpy_to_vtk(volume.ravel(), deep=True))
    times, triangles = [], 0
    for _ in range(repeats):
        fe = vtk.vtkFlyingEdges3D()
        fe.SetInputData(image)
        fe.SetValue(0, threshold)
        fe.ComputeNormalsOff()
        fe.ComputeGradientsOff()
        fe.ComputeScalarsOff()
        t0 = time.perf_counter()
        fe.Update()
        times.append(time.perf_counter() - t0)
        triangles = fe.GetOutput().GetNumberOfCells()
    print(json.dumps({"tool": "vtkFlyingEdges3D", "vtk": vtk.vtkVersion.GetVTKVersion(),
                      "threads": vtk.vtkMultiThreader.GetGlobalDefaultNumberOfThreads(),
                      "median_s": statistics.median(times), "triangles": triangles}))


main()
