"""VTK output read by an independent reader (meshio): `tillsim run --vtk` and `tillsim vtk`.

Skipped with a reason when meshio, the tillsim program (TILLSIM_BIN, set by ctest) or its VTK
support is missing.
"""
import os
import pathlib
import subprocess
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import tillsim.format as tf
from tillsim.builder import Simulation

meshio = pytest.importorskip("meshio", reason="meshio is not installed (apt-get install python3-meshio)")


def tillsim_bin():
    b = os.environ.get("TILLSIM_BIN")
    if not b or not os.path.exists(b):
        pytest.skip("TILLSIM_BIN does not name the tillsim program (ctest sets it)")
    return b


def run(args, cwd):
    r = subprocess.run([tillsim_bin()] + args, cwd=cwd, capture_output=True, text=True, timeout=240)
    if r.returncode != 0 and "without VTK" in r.stderr:
        pytest.skip("this tillsim was built without VTK: " + r.stderr.strip())
    assert r.returncode == 0, r.stderr
    return r


@pytest.fixture(scope="module")
def vtk_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("vtkrun")
    sim = Simulation("meshio-test")
    sim.set_domain(length=(0.1, 0.1, 0.6), periodic=(True, False))
    sim.add_random_grains(120, radius_mean=0.01, seed=5)
    sim.set_top_wall(mode="fixed")
    sim.fix_grains_below(0.03)
    sim.set_time(t_end=0.004, file_dt=0.002)
    inp = sim.write(str(d / "input" / "meshio-test.bin"))
    run(["run", inp, "--backend", "cpu", "--output-dir", str(d / "out"), "--vtk", "--quiet"], cwd=d)
    return d


def pvd_entries(path):
    root = ET.parse(path).getroot()
    assert root.get("type") == "Collection"
    return [(float(e.get("timestep")), e.get("file")) for e in root.iter("DataSet")]


def expect_vtu_matches(vtu, snap):
    s = tf.read(str(snap))
    m = meshio.read(str(vtu))
    n = s["grains/radius"].shape[0]
    assert m.points.shape == (n, 3)
    np.testing.assert_array_equal(m.points, s["grains/x"].astype(np.float32))
    assert [c.type for c in m.cells] == ["vertex"]
    assert m.cells[0].data.shape[0] == n
    np.testing.assert_array_equal(m.cells[0].data.ravel(), np.arange(n))
    pd = m.point_data
    np.testing.assert_array_equal(pd["id"], np.arange(n))
    np.testing.assert_array_equal(pd["radius"], s["grains/radius"].astype(np.float32))
    np.testing.assert_array_equal(pd["diameter"], (2 * s["grains/radius"]).astype(np.float32))
    for k in ("velocity", "angular_velocity", "force", "torque"):
        np.testing.assert_array_equal(pd[k], s["grains/" + k].astype(np.float32), err_msg=k)
    np.testing.assert_array_equal(pd["contacts"], s["grains/n_contacts"])
    np.testing.assert_array_equal(pd["fixed"], (s["grains/flags"] & tf.FLAG_FIXED) != 0)
    np.testing.assert_array_equal(pd["driven"], (s["grains/flags"] & tf.FLAG_DRIVEN) != 0)
    assert pd["fixed"].sum() > 0


def test_run_vtk_frames_read_by_meshio(vtk_run):
    out = vtk_run / "out"
    snaps = sorted(out.glob("meshio-test.output*.bin"))
    assert len(snaps) == 3
    entries = pvd_entries(out / "meshio-test.grains.pvd")
    assert [f for _, f in entries] == [f"meshio-test.grains.{i:05d}.vtu" for i in range(3)]
    for (t, f), snap in zip(entries, snaps):
        assert t == float(tf.read(str(snap))["time/t"])
        expect_vtu_matches(out / f, snap)
    assert len(pvd_entries(out / "meshio-test.walls.pvd")) == 3


def test_convert_snapshots_read_by_meshio(vtk_run):
    out = vtk_run / "out"
    conv = vtk_run / "conv"
    snaps = sorted(str(p) for p in out.glob("meshio-test.output*.bin"))
    run(["vtk"] + snaps[::-1] + ["--output-dir", str(conv), "--jobs", "2", "--quiet"], cwd=vtk_run)
    entries = pvd_entries(conv / "meshio-test.grains.pvd")
    times = [t for t, _ in entries]
    assert times == sorted(times) and len(times) == 3
    for (_, f), snap in zip(entries, snaps):
        expect_vtu_matches(conv / f, snap)
    # The converted frames hold the same data as those the run wrote.
    for _, f in entries:
        a, b = meshio.read(str(conv / f)), meshio.read(str(out / f))
        np.testing.assert_array_equal(a.points, b.points)


def test_fluid_run_writes_vti_and_grain_fluid_arrays(tmp_path):
    sim = Simulation("meshio-fluid")
    sim.set_domain(length=(0.12, 0.12, 0.3), periodic=(True, True))
    sim.add_random_grains(150, radius_mean=0.01, seed=1)
    sim.set_top_wall(mode="fixed")
    sim.set_fluid((3, 3, 5), eta=2.08e-7, p_top=1000.0)  # (water's 1e-3 Pa s couples unstably to 1 cm grains)
    sim.set_time(t_end=0.002, file_dt=0.002)
    inp = sim.write(str(tmp_path / "input" / "meshio-fluid.bin"))
    out = tmp_path / "out"
    run(["run", inp, "--backend", "cpu", "--output-dir", str(out), "--vtk", "--quiet"], cwd=tmp_path)
    entries = pvd_entries(out / "meshio-fluid.fluid.pvd")
    assert [f for _, f in entries] == [f"meshio-fluid.fluid.{i:05d}.vti" for i in range(2)]
    s = tf.read(str(out / "meshio-fluid.output00001.bin"))
    m = meshio.read(str(out / "meshio-fluid.grains.00001.vtu"))
    n = s["grains/radius"].shape[0]
    assert m.point_data["fluid_force"].shape == (n, 3)
    assert m.point_data["pressure"].shape == (n,)
    assert m.point_data["stability_ratio"].shape == (n,)
    # The .vti's XML header (before the appended binary): extent and spacing of the grid.
    head = (out / entries[1][1]).read_bytes().split(b"<AppendedData")[0].decode()
    assert 'WholeExtent="0 3 0 3 0 5"' in head
    sp = [float(v) for v in head.split('Spacing="')[1].split('"')[0].split()]
    np.testing.assert_allclose(sp, [0.04, 0.04, 0.06], rtol=1e-12)
    for name in ("pressure", "porosity", "permeability", "dphi_dt", "darcy_flux", "relative_fluid_velocity"):
        assert f'Name="{name}"' in head, name
