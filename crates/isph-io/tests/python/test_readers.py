#!/usr/bin/env python3
"""Cross-check isph-io files with independent readers.

Usage: python3 test_readers.py DIR

DIR must hold the files written by
`cargo run -p isph-io --example write_samples -- DIR`. Checks:
  (a) h5py reads snapshot and checkpoint values / attributes exactly;
  (b) VTK's vtkHDFReader opens every snapshot as vtkPolyData with the
      expected points and point-data arrays;
  (c) the .vtkhdf.series index parses as JSON and lists the snapshots.
Plain asserts; exits non-zero on the first failure.
"""
import json
import os
import sys

import h5py
import numpy as np

N = 7
FIELDS = {"velocity": 3, "pressure": 1, "mass": 1, "h": 1, "density": 1, "kind": 1, "id": 1}
CONFIG = '(case: "sample", dx: 0.01, rho0: 1000.0)'


def expected(t):
    i = np.arange(N, dtype=np.float64)
    return {
        "kind": np.arange(N) % 3,
        "pos": np.stack([0.1 * i + t, -0.05 * i], axis=1),
        "vel": np.stack([i, -2.0 * i], axis=1),
        "p": 1000.0 + i,
        "m": 0.25 * (1.0 + i),
        "h": 0.02 + 0.001 * i,
        "rho": 1000.0 - i,
        "id": np.arange(3, N + 3),
    }


def pad3(a):
    return np.concatenate([a, np.zeros((a.shape[0], 1))], axis=1)


def as_str(v):
    return v.decode() if isinstance(v, bytes) else str(v)


def check_h5py_snapshot(path, step, compressed):
    t = step / 100.0
    e = expected(t)
    with h5py.File(path, "r") as f:
        v = f["VTKHDF"]
        assert list(v.attrs["Version"]) == [2, 2], v.attrs["Version"]
        assert as_str(v.attrs["Type"]) == "PolyData"
        assert v["NumberOfPoints"][()].tolist() == [N]
        assert np.array_equal(v["Points"][()], pad3(e["pos"]))
        assert v["Vertices/Offsets"][()].tolist() == list(range(N + 1))
        assert v["Vertices/Connectivity"][()].tolist() == list(range(N))
        for g in ("Lines", "Polygons", "Strips"):
            assert v[g]["NumberOfCells"][()].tolist() == [0]
            assert v[g]["Connectivity"].shape == (0,)
        pd = v["PointData"]
        assert sorted(pd.keys()) == sorted(FIELDS), list(pd.keys())
        assert np.array_equal(pd["velocity"][()], pad3(e["vel"]))
        assert np.array_equal(pd["pressure"][()], e["p"])
        assert np.array_equal(pd["mass"][()], e["m"])
        assert np.array_equal(pd["h"][()], e["h"])
        assert np.array_equal(pd["density"][()], e["rho"])
        assert pd["kind"].dtype == np.int32 and np.array_equal(pd["kind"][()], e["kind"])
        assert pd["id"].dtype == np.int64 and np.array_equal(pd["id"][()], e["id"])
        assert (pd["pressure"].compression == "gzip") == compressed, pd["pressure"].compression
        m = f["isph"].attrs
        assert float(m["time"]) == t and int(m["step"]) == step
        assert as_str(m["case_name"]) == "sample"
        assert as_str(m["code_version"]) == "isph-io-test 0.1.0"
        assert as_str(m["config"]) == CONFIG
    print(f"h5py   {os.path.basename(path)}: ok (compressed={compressed})")


def check_h5py_checkpoint(path):
    e = expected(0.2)
    with h5py.File(path, "r") as f:
        a = f.attrs
        assert as_str(a["format"]) == "isph-checkpoint" and int(a["format_version"]) == 1
        assert float(a["time"]) == 0.2 and int(a["step"]) == 20
        assert float(a["last_dt"]) == 1.0e-3
        assert int(a["next_id"]) == N + 3 and int(a["n_particles"]) == N
        assert "checksum_crc32" in a
        p = f["particles"]
        assert p["id"].dtype == np.uint64 and np.array_equal(p["id"][()], e["id"])
        assert p["kind"].dtype == np.uint8 and np.array_equal(p["kind"][()], e["kind"])
        for k in ("pos", "vel", "p", "m", "h", "rho"):
            assert np.array_equal(p[k][()], e[k]), k
        text = lambda k: f["text"][k][()].tobytes().decode()
        assert text("controller_state") == '{"force":1.25}'
        assert text("config") == CONFIG
        assert text("code_version") == "isph-io-test 0.1.0"
        assert np.array_equal(f["extra/inlet_phase"][()], [0.5, 1.5, -2.25])
    print(f"h5py   {os.path.basename(path)}: ok")


def vtk_read(path, fields):
    from vtkmodules.vtkIOHDF import vtkHDFReader

    r = vtkHDFReader()
    assert r.CanReadFile(path), path
    r.SetFileName(path)
    r.Update()
    out = r.GetOutput()
    assert out.GetClassName() == "vtkPolyData", out.GetClassName()
    assert out.GetNumberOfPoints() == N, out.GetNumberOfPoints()
    assert out.GetNumberOfVerts() == N and out.GetNumberOfCells() == N
    pd = out.GetPointData()
    found = {pd.GetArrayName(i): pd.GetArray(i).GetNumberOfComponents()
             for i in range(pd.GetNumberOfArrays())}
    assert found == fields, found
    return out, found


def check_vtk_snapshot(path, step, fields=FIELDS):
    from vtkmodules.util.numpy_support import vtk_to_numpy

    e = expected(step / 100.0)
    out, found = vtk_read(path, fields)
    pts = vtk_to_numpy(out.GetPoints().GetData())
    assert np.array_equal(pts, pad3(e["pos"]))
    pd = out.GetPointData()
    if "pressure" in fields:
        assert np.array_equal(vtk_to_numpy(pd.GetArray("pressure")), e["p"])
    if "velocity" in fields:
        assert np.array_equal(vtk_to_numpy(pd.GetArray("velocity")), pad3(e["vel"]))
    if "kind" in fields:
        assert np.array_equal(vtk_to_numpy(pd.GetArray("kind")), e["kind"])
    if "id" in fields:
        assert np.array_equal(vtk_to_numpy(pd.GetArray("id")), e["id"])
        assert pd.GetArray("id").GetDataTypeSize() == 8
    desc = ", ".join(f"{k}({c})" for k, c in found.items())
    print(f"vtk    {os.path.basename(path)}: {out.GetNumberOfPoints()} points, "
          f"{out.GetNumberOfVerts()} verts, point data: {desc}")


def check_series(d):
    path = os.path.join(d, "snaps.vtkhdf.series")
    with open(path) as fh:
        s = json.load(fh)
    assert s["file-series-version"] == "1.0"
    names = [f["name"] for f in s["files"]]
    times = [f["time"] for f in s["files"]]
    assert names == ["snap_000000.vtkhdf", "snap_000010.vtkhdf", "snap_000020.vtkhdf"], names
    assert times == [0.0, 0.1, 0.2], times
    for name in names:
        assert os.path.isfile(os.path.join(d, name)), name
    print(f"json   snaps.vtkhdf.series: {len(names)} files, times {times}")
    return names


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    d = sys.argv[1]
    names = check_series(d)
    for name, step in zip(names, (0, 10, 20)):
        path = os.path.join(d, name)
        check_h5py_snapshot(path, step, compressed=(step == 20))
        check_vtk_snapshot(path, step)
    check_vtk_snapshot(os.path.join(d, "snap_fields.vtkhdf"), 0, {"pressure": 1, "id": 1})
    check_h5py_checkpoint(os.path.join(d, "checkpoint_0000000020.h5"))
    leftovers = [f for f in os.listdir(d) if f.startswith(".")]
    assert not leftovers, leftovers
    print("all reader checks passed")


if __name__ == "__main__":
    main()
