"""Reads the time series of `sph run --out` with independent readers (VTK's
own XML reader, plyfile) and checks them against the run.

usage: export_check.py VTP_DIR PLY_DIR SUMMARY_JSON EVERY TOOL_X TOOL_Y TOOL_Z LAYER_R

Both directories hold the same run (same scene, duration and --every; the
solver gives the same bits for any thread count). Checks, each with its
reason:
* the .pvd collection lists one fluid and one tool file per frame, at
  simulated times k * EVERY * dt (to 1e-12 s: the solver's time is a sum of
  dt, so round-off of ~1e-16 per step);
* every frame has the run's particle count, and its mass sum equals the
  first frame's to 1e-12 relative (the run conserves mass exactly; the two
  sums differ only in the order of terms as particles are re-sorted);
* the last frame's kinetic energy, 1/2 sum m |v|^2, equals the run's
  reported kinetic energy to 1e-12 relative (the same values, summed in
  another order);
* the PLY frames hold exactly the VTK frames' values (both are written
  without loss: shortest round-trip ASCII and raw doubles);
* the sphere tool's samples all lie at LAYER_R from its position (its
  boundary layer: the radius less `tool_inset` spacings), to 1e-9 m (they
  are sampled on that sphere; offline runs do not move tools).
"""
import json
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import plyfile
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkIOXML import vtkXMLPolyDataReader


def read_vtp(path):
    r = vtkXMLPolyDataReader()
    r.SetFileName(str(path))
    r.Update()
    o = r.GetOutput()
    pd = o.GetPointData()
    arrays = {pd.GetArrayName(i): vtk_to_numpy(pd.GetArray(i)) for i in range(pd.GetNumberOfArrays())}
    pts = vtk_to_numpy(o.GetPoints().GetData()) if o.GetNumberOfPoints() else np.zeros((0, 3))
    assert o.GetNumberOfVerts() == o.GetNumberOfPoints(), f"{path}: one vertex cell per point"
    return pts, arrays


def main():
    vtp_dir, ply_dir, summary_path = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
    every = int(sys.argv[4])
    tool_pos = np.array([float(x) for x in sys.argv[5:8]])
    tool_r = float(sys.argv[8])
    summary = json.loads(Path(summary_path).read_text())
    n = summary["particles"]
    dt = summary["simulated_s"] / summary["steps"]

    sets = ET.parse(vtp_dir / "run.pvd").getroot().find("Collection").findall("DataSet")
    fluid = [(float(d.get("timestep")), d.get("file")) for d in sets if d.get("part") == "0"]
    tools = [d.get("file") for d in sets if d.get("part") == "1"]
    frames = summary["steps"] // every + 1
    assert len(fluid) == frames and len(tools) == frames, (len(fluid), len(tools), frames)
    for k, (t, _) in enumerate(fluid):
        assert abs(t - k * every * dt) < 1e-12, f"frame {k}: time {t}, expected {k * every * dt}"

    m0 = None
    for k, (t, name) in enumerate(fluid):
        pts, a = read_vtp(vtp_dir / name)
        assert pts.shape == (n, 3), (name, pts.shape)
        for key, comps in [("velocity", 3), ("density", 1), ("pressure", 1), ("mass", 1), ("id", 1)]:
            want = (n, 3) if comps == 3 else (n,)
            assert a[key].shape == want, (name, key, a[key].shape)
        assert len(set(a["id"].tolist())) == n, f"{name}: ids are not unique"
        m = a["mass"].sum()
        m0 = m if m0 is None else m0
        assert abs(m - m0) <= 1e-12 * m0, f"{name}: mass {m} against {m0}"

        ply = plyfile.PlyData.read(str(ply_dir / name.replace(".vtp", ".ply")))["vertex"]
        assert ply.count == n, (name, ply.count)
        order_v, order_p = np.argsort(a["id"]), np.argsort(ply["id"])
        cols = {"x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2], "vx": a["velocity"][:, 0],
                "vy": a["velocity"][:, 1], "vz": a["velocity"][:, 2], "density": a["density"],
                "pressure": a["pressure"], "mass": a["mass"]}
        for key, v in cols.items():
            assert np.array_equal(v[order_v], ply[key][order_p]), f"{name}: {key} differs between VTK and PLY"

        tp, ta = read_vtp(vtp_dir / tools[k])
        assert tp.shape[0] > 0 and (ta["tool"] == 0).all(), tools[k]
        r = np.linalg.norm(tp - tool_pos, axis=1)
        assert np.abs(r - tool_r).max() < 1e-9, f"{tools[k]}: samples at {r.min()}..{r.max()} m, radius {tool_r}"

    ke = 0.5 * (a["mass"] * (a["velocity"] ** 2).sum(axis=1)).sum()
    want = summary["kinetic_energy"]
    assert abs(ke - want) <= 1e-12 * abs(want), f"last frame KE {ke} against the run's {want}"
    print(f"export check: {frames} frames of {n} particles in VTK and PLY; KE {ke:.6e} J as reported")


if __name__ == "__main__":
    main()
