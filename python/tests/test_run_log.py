"""The run log output/NAME.log.tsv: written by `tillsim run`, read by tillsim.series.read_log,
plotted by tillsim.plots.run_log."""
import os

import numpy as np
import pytest

import tillsim.format as tf
from tillsim import plots
from tillsim.builder import Simulation
from tillsim.run import run
from tillsim.series import log_path, read_log

COLUMNS = {"step": "-", "t": "s", "ke_trans": "J", "ke_rot": "J", "wall_z": "m", "wall_vz": "m/s",
           "wall_force": "N", "wall_stress": "Pa", "porosity": "-", "coordination": "-", "fluid_sweeps": "-",
           "fluid_residual": "-", "wall_s_per_step": "s"}


def _exe():
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it)")
    return exe


def test_a_run_writes_the_log_that_read_log_and_run_log_use(tmp_path, capfd):
    exe = _exe()
    os.chdir(tmp_path)
    sim = Simulation("lg")
    sim.set_domain(length=(0.06, 0.06, 0.12), periodic=(True, True))
    sim.add_random_grains(20, radius_mean=0.008, seed=2)
    sim.set_bottom_wall(True)
    sim.set_top_wall(mode="stress", sigma0=1e3, mass=0.1)
    sim.set_fluid(grid=(3, 3, 6), eta=2.08e-7, beta_f=4.5e-10, k_c=5e-15, p_top=0.0)  # a few sweeps a step
    sim.set_time(t_end=0.0006, file_dt=0.0003)
    snaps = run(sim.write(), backend="cpu", tillsim=exe, threads=1,
                extra_args=["--log-every", "100"])
    log = read_log(log_path("lg"))
    assert list(log.keys()) == list(COLUMNS) and log.units == COLUMNS
    last = tf.read(snaps[-1])
    n = int(last["time/step"])
    want = list(range(0, n, 100)) + [n]
    assert log["step"].tolist() == want and log.rows == len(want)
    dt = float(last["time/t"]) / n
    np.testing.assert_allclose(log["t"], log["step"] * dt, rtol=1e-6)
    assert np.isclose(log["wall_z"][-1], float(last["walls/top/z"]), rtol=1e-8)
    assert np.all(log["ke_trans"][1:] > 0) and np.all(log["ke_rot"] >= 0)
    assert np.all((log["porosity"] > 0) & (log["porosity"] < 1))
    assert np.all(log["fluid_sweeps"][1:] > 0)  # a pressure solve every step
    assert np.isnan(log["wall_s_per_step"][0]) and np.all(log["wall_s_per_step"][1:] > 0)
    files = plots.run_log(log, tmp_path / "fig" / "log")
    assert [os.path.basename(p) for p in files] == ["log.png", "log.pdf"]
    assert read_log("lg").rows == log.rows  # a name is looked up in output/


def test_read_log_drops_a_row_cut_short_and_names_a_bad_file(tmp_path):
    p = tmp_path / "x.log.tsv"
    p.write_text("step[-]\tt[s]\n0\t0\n10\t0.5\n20\t")
    log = read_log(p)
    assert log["step"].dtype == np.int64 and log["step"].tolist() == [0, 10]
    assert log["t"].tolist() == [0.0, 0.5] and log.units == {"step": "-", "t": "s"}
    p.write_text("step\tt\n0\t0\n")
    with pytest.raises(ValueError, match="x.log.tsv: header column 'step'"):
        read_log(p)
    p.write_text("step[-]\tt[s]\n0\t0\n1\n2\t3\n")
    with pytest.raises(ValueError, match="x.log.tsv: line 3 has 1 fields"):
        read_log(p)
