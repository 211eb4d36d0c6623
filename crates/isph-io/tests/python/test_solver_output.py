"""End-to-end: snapshots written by an actual `isph run` open in VTK's vtkHDFReader
(the reader ParaView uses) and in h5py, with the counts summary.json reports.

Usage: python3 test_solver_output.py RUN_DIR
"""
import glob
import json
import sys

import h5py
import numpy as np
import vtk

run = sys.argv[1]
summary = json.load(open(f"{run}/summary.json"))
series = json.load(open(glob.glob(f"{run}/*.vtkhdf.series")[0]))
names = [f["name"] for f in series["files"]]
assert len(names) >= 2, names
n = summary["particles"]
for name in names:
    r = vtk.vtkHDFReader()
    r.SetFileName(f"{run}/{name}")
    r.Update()
    out = r.GetOutput()
    assert out.GetNumberOfPoints() == n, (name, out.GetNumberOfPoints(), n)
    pd = out.GetPointData()
    arrays = {pd.GetArrayName(i): pd.GetArray(i).GetNumberOfComponents() for i in range(pd.GetNumberOfArrays())}
    assert arrays.get("velocity") == 3 and arrays.get("pressure") == 1 and arrays.get("id") == 1, arrays
    with h5py.File(f"{run}/{name}") as f:
        t = float(f["isph"].attrs["time"])
        assert abs(t - [e["time"] for e in series["files"] if e["name"] == name][0]) < 1e-12
        ids = f["VTKHDF/PointData/id"][()]
        assert len(np.unique(ids)) == n
    print(f"vtk    {name}: {out.GetNumberOfPoints()} points, arrays {arrays}, t = {t}")
print("solver snapshots: all checks passed")
