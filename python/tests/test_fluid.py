"""The pore-pressure grid in the Python package: builder.set_fluid checks, the fluid/ sections,
and the C++ program reading them (round trip, `tillsim info`)."""
import os
import subprocess

import numpy as np
import pytest

import tillsim.format as tf
from tillsim.builder import Simulation


def _sim():
    sim = Simulation("fl")
    sim.set_domain(length=(0.12, 0.12, 0.16))
    sim.add_random_grains(30, radius_mean=0.01, seed=2, z_range=(0.0, 0.1))
    sim.set_time(0.01, 0.005)
    return sim


@pytest.mark.parametrize("kwargs, param", [
    (dict(grid=(2, 3, 3)), "grid"),
    (dict(grid=(3, 3)), "grid"),
    (dict(grid=(3, 3, 3), eta=0), "eta"),
    (dict(grid=(3, 3, 3), beta_f=-1.0), "beta_f"),
    (dict(grid=(3, 3, 3), k_c=0.0), "k_c"),
    (dict(grid=(3, 3, 3), rho_f=-1.0), "rho_f"),
    (dict(grid=(3, 3, 3), phi_min=0.5, phi_max=0.4), "phi_max"),
    (dict(grid=(3, 3, 3), tolerance=0), "tolerance"),
    (dict(grid=(3, 3, 3), max_iter=0), "max_iter"),
    (dict(grid=(3, 3, 3), n_dem=0), "n_dem"),
    (dict(grid=(3, 3, 3), max_unconverged=0), "max_unconverged"),
    (dict(grid=(3, 3, 3), side_bc=("no-flow", "open")), r"side_bc\[1\]"),
    (dict(grid=(3, 3, 3), gradient=(1.0, float("nan"))), r"gradient\[1\]"),
    (dict(grid=(3, 3, 3), porosity=0.95), "porosity"),
    (dict(grid=(3, 3, 3), p_initial=np.zeros((3, 3, 2))), "p_initial"),
])
def test_set_fluid_names_the_parameter(kwargs, param):
    with pytest.raises(ValueError, match=rf"^{param}"):
        _sim().set_fluid(**kwargs)


def test_cells_smaller_than_a_grain_are_refused():
    sim = _sim().set_fluid(grid=(3, 3, 12))  # 13 mm cells, grains up to ~21 mm
    with pytest.raises(ValueError, match="^grid: .* smaller than the largest grain diameter"):
        sim.sections()


def test_sections_and_schema(tmp_path):
    sim = _sim().set_fluid(grid=(3, 3, 4), eta=2.08e-7, p_top=100.0, gradient=(50.0, 0.0), n_dem=2,
                           side_bc=("fixed-pressure", "no-flow"))
    path = sim.write(tmp_path / "f.bin")
    s = tf.read(path)
    assert int(s["fluid/enabled"]) == 1
    assert list(s["fluid/grid"]) == [3, 3, 4]
    assert s["fluid/pressure"].shape == (4, 3, 3)
    assert np.all(s["fluid/pressure"] == 100.0)
    assert "fluid/porosity" not in s and int(s["fluid/fixed_porosity"]) == 0
    bad = dict(s)
    bad["fluid/pressure"] = np.zeros((3, 3, 3))
    with pytest.raises(tf.FormatError, match="fluid/pressure"):
        tf.write(tmp_path / "bad.bin", bad)


def _tool(env):
    p = os.environ.get(env)
    if not p or not os.path.exists(p):
        pytest.skip(f"{env} is not set (ctest sets it)")
    return p


def test_cpp_round_trip_keeps_the_fluid(tmp_path):
    tool = _tool("TILLSIM_FORMAT_TOOL")
    sim = _sim().set_fluid(grid=(3, 3, 4), porosity=0.4, p_initial=np.arange(36.0).reshape(4, 3, 3))
    src = sim.write(tmp_path / "in.bin")
    out = tmp_path / "out.bin"
    subprocess.run([tool, str(src), str(out)], check=True)
    a, b = tf.read(src), tf.read(out)
    for name in ("fluid/grid", "fluid/pressure", "fluid/porosity", "fluid/fixed_porosity", "fluid/eta"):
        assert np.array_equal(a[name], b[name]), name


def test_info_shows_the_fluid(tmp_path):
    exe = _tool("TILLSIM_BIN")
    sim = _sim().set_fluid(grid=(3, 3, 4), eta=1e-3, beta_f=4.5e-10, k_c=1e-10)
    path = sim.write(tmp_path / "in.bin")
    r = subprocess.run([exe, "info", str(path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "fluid grid     3 x 3 x 4" in r.stdout
    assert "hydraulic diffusivity" in r.stdout and "Jacobi convergence factor" in r.stdout


def test_run_writes_fluid_snapshots_and_reports_nonconvergence(tmp_path):
    exe = _tool("TILLSIM_BIN")
    env = dict(os.environ, OMP_NUM_THREADS="1")  # 30 grains: threads cost more than they give
    sim = _sim()
    sim.set_time(2e-3, 1e-3)
    sim.set_fluid(grid=(3, 3, 4), eta=1e-3, beta_f=1e-8, k_c=1e-9, p_top=0.0, p_initial=1e3, gradient=(10.0, 0.0))
    path = sim.write(tmp_path / "in.bin")
    r = subprocess.run([exe, "run", str(path), "--backend", "cpu", "--output-dir", str(tmp_path / "out"), "--quiet"],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    snaps = sorted((tmp_path / "out").glob("fl.output*.bin"))
    assert len(snaps) >= 2
    s = tf.read(snaps[-1])
    assert s["fluid/pressure"].shape == (4, 3, 3) and s["fluid/grain_force"].shape == (30, 3)
    assert float(s["time/t"]) > 0 and np.all(s["fluid/pressure"] < 1e3)
    # max_iter = 1 cannot converge the transient: warned, then the run stops with a message.
    sim.set_fluid(grid=(3, 3, 4), eta=1e-3, beta_f=1e-8, k_c=1e-9, p_initial=1e3, max_iter=1, max_unconverged=400,
                  tolerance=1e-14)
    path = sim.write(tmp_path / "bad.bin")
    r = subprocess.run([exe, "run", str(path), "--backend", "cpu", "--output-dir", str(tmp_path / "out2"), "--quiet"],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 3, r.stderr
    assert "did not converge" in r.stderr
    assert "consecutive fluid steps" in r.stderr.splitlines()[-1]


def test_the_readme_settling_box_with_water_viscosity_is_refused_naming_the_largest_stable_eta(tmp_path):
    """The README's fluid settings with water's viscosity (1e-3 Pa s, the builder's default) couple
    grains and pressure unstably (a grain of a settling run was thrown out through the top): the
    run is refused at once in one line naming fluid/eta and the largest stable value, exit 2; that
    value runs, and so does the README's scaled viscosity."""
    import re
    exe = _tool("TILLSIM_BIN")

    def box(eta):
        sim = Simulation("wet")
        sim.set_domain(length=(0.16, 0.16, 0.9), periodic=(True, True))
        sim.add_random_grains(200, radius_mean=0.01, radius_rel_std=0.05, seed=1)
        sim.set_material(E=7e8, mu=0.5, rho_s=2600.0)
        sim.set_bottom_wall(True)
        sim.set_fluid(grid=(7, 7, 15), eta=eta, beta_f=4.5e-10, k_c=3.5e-13, p_top=0.0, gradient=(-500.0, 0.0))
        sim.set_time(t_end=2e-5, file_dt=1e-5)
        return sim.write(tmp_path / "wet.bin")

    def run(eta):
        return subprocess.run([exe, "run", str(box(eta)), "--backend", "cpu", "--threads", "1", "--quiet",
                               "--overwrite", "--output-dir", str(tmp_path / "out")], capture_output=True, text=True)
    r = run(1e-3)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "section 'fluid/eta'" in r.stderr and "wet.bin" in r.stderr, r.stderr
    eta_max = float(re.search(r"the largest stable fluid/eta is (\S+) Pa s", r.stderr).group(1))
    assert 1e-6 < eta_max < 1e-4, r.stderr
    for eta in (eta_max, 2.08e-7):
        ok = run(eta)
        assert ok.returncode == 0, ok.stderr
