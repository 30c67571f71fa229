"""A researcher's workflow in Python: one's own grains (add_grains), a stage from a snapshot
(Simulation.from_snapshot), the seed's stages (tillsim.stages), a top wall on a packing that fills
the domain, and experiments and examples that use the public API only."""
import pathlib
import re

import numpy as np
import pytest

import tillsim.format as tf
import tillsim.stages as st
from synthetic import lattice
from tillsim.builder import FLAG_DRIVEN, FLAG_FIXED, Simulation

PY = pathlib.Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("height", [0.6, 0.9])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_top_wall_on_a_packing_that_fills_the_domain(height, seed):
    """The README's builder example: a dense packing reaches the domain top; the wall goes on it."""
    sim = Simulation("mybox")
    sim.set_domain(length=(0.16, 0.16, height), periodic=(True, True))
    sim.add_random_grains(1500, radius_mean=0.01, radius_rel_std=0.05, seed=seed)
    sim.set_top_wall(mode="stress", sigma0=20e3, mass=1.0)
    sim.set_time(t_end=1.0, file_dt=0.05)
    s = sim.sections()
    top = float(np.max(s["grains/x"][:, 2] + s["grains/radius"]))
    z = float(s["walls/top/z"])
    assert z <= height and top - z <= 1e-15  # on the packing (a grain clipped to the top may pass it by rounding)
    assert z == min(top + 1e-3 * np.mean(sim.radius), height)


def test_a_wall_the_user_placed_too_high_names_the_call():
    sim = Simulation("high")
    sim.set_domain(length=(0.2, 0.2, 0.2))
    sim.add_random_grains(10, radius_mean=0.01, seed=1)
    sim.set_time(1.0, 0.1)
    sim.set_top_wall("fixed", z=0.25)
    with pytest.raises(ValueError, match=r"^z: set_top_wall\(z=0\.25\) is above the domain top 0\.2 of set_domain"):
        sim.sections()


def own_packing():
    sim = Simulation("own")
    sim.set_domain(length=(0.1, 0.1, 0.1), periodic=(True, False))
    x = np.array([[0.02, 0.02, 0.011], [0.05, 0.05, 0.03], [0.08, 0.08, 0.05]])
    sim.add_grains(x, radius=[0.01, 0.009, 0.011], flags=[FLAG_FIXED, 0, FLAG_DRIVEN],
                   velocity=[[1.0, 0, 0], [0.0, 0.5, 0.0], [0, 0, -0.1]])
    sim.set_time(1.0, 0.1)
    return sim, x


def test_add_grains_writes_what_was_given():
    sim, x = own_packing()
    sim.add_grains([[0.05, 0.02, 0.07]], radius=0.01)  # one number for all; flags and velocity 0
    s = sim.sections()
    np.testing.assert_array_equal(s["grains/x"][:3], x)
    assert list(s["grains/radius"]) == [0.01, 0.009, 0.011, 0.01]
    assert list(s["grains/flags"]) == [FLAG_FIXED, 0, FLAG_DRIVEN, 0]
    # a FIXED grain does not move: its velocity is written as zero
    np.testing.assert_array_equal(s["grains/velocity"], [[0, 0, 0], [0, 0.5, 0], [0, 0, -0.1], [0, 0, 0]])


@pytest.mark.parametrize("kw, message", [
    (dict(x=[[0.01, 0.01]], radius=0.01), r"^x must have shape \[n, 3\], not \[1, 2\]"),
    (dict(x=np.zeros((0, 3)), radius=0.01), r"^x must hold at least one grain"),
    (dict(x=[[0.01, np.nan, 0.02]], radius=0.01), r"^x must be finite \(row 0"),
    (dict(x=[[0.05, 0.05, 0.05]], radius=0.0), r"^radius must be > 0"),
    (dict(x=[[0.05, 0.05, 0.05]], radius=[0.01, 0.01]), r"^radius must have shape \[1\], not \[2\]"),
    (dict(x=[[0.05, 0.05, 0.05]], radius=[np.inf]), r"^radius must be finite"),
    (dict(x=[[0.05, 0.05, 0.05]], radius=0.01, flags=[4]), r"^flags\[0\] is 4: use 0, FLAG_FIXED"),
    (dict(x=[[0.05, 0.05, 0.05]], radius=0.01, flags=[0.5]), r"^flags must be 1 integers"),
    (dict(x=[[0.05, 0.05, 0.05]], radius=0.01, velocity=[1, 2, 3]), r"^velocity must have shape \[1, 3\]"),
    (dict(x=[[0.1, 0.05, 0.05]], radius=0.01), r"^x: grain 0 has x = 0\.1 m, outside the domain \[0\.0, 0\.1\)"),
    (dict(x=[[0.05, 0.11, 0.05]], radius=0.01), r"^x: grain 0 has y = 0\.11 m, outside the domain \[0\.0, 0\.1\]"),
    (dict(x=[[0.05, 0.05, -0.001]], radius=0.01), r"^x: grain 0 has z = -0\.001 m"),
    (dict(x="grains", radius=0.01), r"^x must be an array of numbers"),
])
def test_add_grains_names_the_bad_parameter(kw, message):
    sim = Simulation("bad")
    sim.set_domain(length=(0.1, 0.1, 0.1), periodic=(True, False))
    with pytest.raises(ValueError, match=message):
        sim.add_grains(**kw)
    assert len(sim.radius) == 0


def snapshot(tmp_path, fluid=None, name="snap.bin"):
    s = lattice(n=(4, 4, 5), fluid=fluid, t=0.7)
    s["domain/length"] = np.array([0.08, 0.08, 0.15])  # room above the layer
    n = len(s["grains/radius"])
    rng = np.random.default_rng(1)
    s.update({"time/step": np.int64(7000), "time/file_index": np.int64(7), "params/dt": np.float64(1e-4),
              "grains/velocity": rng.normal(size=(n, 3)), "grains/angular_velocity": rng.normal(size=(n, 3)),
              "grains/angular_position": rng.normal(size=(n, 3)), "grains/force": rng.normal(size=(n, 3)),
              "grains/torque": rng.normal(size=(n, 3)), "grains/n_contacts": np.full(n, 1, dtype=np.uint32),
              "history/offset": np.arange(n + 1, dtype=np.uint64),
              "history/partner": ((np.arange(n) + 1) % n).astype(np.uint32),
              "history/delta_t": rng.normal(size=(n, 3)) * 1e-6, "walls/top/vz": np.float64(-0.01),
              "walls/top/force": np.float64(12.5), "walls/top/mass": np.float64(2.0),
              "walls/top/sigma0": np.float64(1e4), "material/gamma_n": np.float64(0.3),
              "stop/enabled": np.int32(1), "stop/rate": np.float64(1e-3), "stop/hold_time": np.float64(0.1),
              "stop/below_since": np.float64(0.5)})
    if fluid:
        gx, gy, gz = fluid
        s["fluid/pressure"] = rng.normal(size=(gz, gy, gx))
        s["fluid/dphi_dt"] = rng.normal(size=(gz, gy, gx))
        s["fluid/grain_force"] = rng.normal(size=(n, 3))
    p = tmp_path / name
    tf.write(p, s)
    return p, s


@pytest.mark.parametrize("fluid", [None, (3, 3, 3)])
def test_from_snapshot_keeps_the_state(tmp_path, fluid):
    """A stage from a snapshot writes the snapshot back as it was, but for the name and a new time."""
    p, s = snapshot(tmp_path, fluid)
    sim = Simulation.from_snapshot(p, name="next")
    sim.set_time(t_end=2.0, file_dt=0.5, dt=1e-4)
    out = sim.sections()
    restarted = {"meta/name": tf.name_array("next"), "time/t": 0.0, "time/step": 0, "time/file_index": 0,
                 "time/t_end": 2.0, "time/file_dt": 0.5, "stop/below_since": -1.0}
    for k, v in s.items():
        want = restarted.get(k, v)
        assert k in out and np.array_equal(out[k], want), k
    tf.write(tmp_path / "next.bin", out)  # a valid file


def test_from_snapshot_changes_what_the_user_sets(tmp_path):
    p, s = snapshot(tmp_path, fluid=(3, 3, 3))
    sim = Simulation.from_snapshot(p)
    assert sim.name == "syn" and sim.t_end is None
    sim.set_time(t_end=1.0, file_dt=0.1)
    sim.set_top_wall("velocity", velocity=-0.01)  # a new wall starts at rest, on the packing
    sim.set_fluid(grid=(3, 3, 4), eta=2e-3)          # another grid: the cell fields start afresh
    sim.add_grains([[0.01, 0.01, 0.095]], radius=0.004)
    out = sim.sections()
    n = len(s["grains/radius"]) + 1
    assert float(out["walls/top/vz"]) == 0.0 and float(out["walls/top/force"]) == 0.0
    assert int(out["walls/top/mode"]) == 3
    assert "fluid/dphi_dt" not in out and np.all(out["fluid/pressure"] == 0.0) and float(out["fluid/eta"]) == 2e-3
    assert out["grains/force"].shape == (n, 3) and np.all(out["grains/force"][-1] == 0)
    assert list(out["history/offset"][-2:]) == [n - 1, n - 1]  # the new grain has no contacts yet
    np.testing.assert_array_equal(out["history/partner"], s["history/partner"])
    tf.write(tmp_path / "changed.bin", out)
    sim.set_fluid(grid=(3, 3, 3), p_initial=5.0)  # the snapshot's grid again: its state, but the given p
    out = sim.sections()
    np.testing.assert_array_equal(out["fluid/dphi_dt"], s["fluid/dphi_dt"])
    assert np.all(out["fluid/pressure"] == 5.0)
    sim.remove_fluid()
    assert not any(k.startswith("fluid/") for k in sim.sections())


def test_stages_from_a_snapshot(tmp_path):
    p, s = snapshot(tmp_path)
    sim = st.consolidate(p, "cons", sigma0=2e4, t_end=1.0, file_dt=0.1, stop_rate=1e-2, stop_hold=0.05,
                         wall_gap=0.001, trim_margin=0.01)
    out = sim.sections()
    top = float(np.max(s["grains/x"][:, 2] + s["grains/radius"]))
    assert float(out["walls/top/z"]) == top + 0.001 and int(out["walls/top/mode"]) == 2
    assert float(out["walls/top/mass"]) == pytest.approx(80 * 4 / 3 * np.pi * 1e-6 * 2600.0)
    assert float(out["domain/length"][2]) == pytest.approx(top + 0.011)
    assert float(out["stop/rate"]) == 1e-2 and float(out["material/gamma_n"]) == 0.3  # damping kept
    tf.write(tmp_path / "cons.bin", out)
    sh = st.shear(tmp_path / "cons.bin", "shear", profile=([0.02, 0.06], [0.0, 1.0]), velocity=1e-3, t_end=1.0,
                  file_dt=0.1, driven_depth=0.02, fixed_height=0.02, free=lambda x: x[:, 1] < 0.02,
                  fluid=dict(cell=0.025, eta=2e-7))
    out = sh.sections()
    z, y, fl = out["grains/x"][:, 2], out["grains/x"][:, 1], out["grains/flags"]
    assert np.all(fl[z < 0.02] == FLAG_FIXED) and np.all(fl[(z > 0.08) & (y > 0.02)] == FLAG_DRIVEN)
    assert np.all(fl[(z > 0.02) & (z < 0.08)] == 0) and np.all(fl[(z > 0.08) & (y < 0.02)] == 0)
    assert np.all(out["grains/velocity"][fl == FLAG_FIXED] == 0)
    assert list(out["fluid/grid"]) == [3, 3, 4] and int(out["stop/enabled"]) == 0
    assert float(out["material/gamma_n"]) == 0.0 and list(out["profile/vx"]) == [0.0, 1e-3]
    assert "walls/top/mu" not in s and float(out["walls/top/mu"]) == 0.0  # the shear's wall: frictionless
    for mu, want in ((0.5, 0.5), (None, None)):
        o = st.shear(tmp_path / "cons.bin", "shear", profile=([0.02, 0.06], [0.0, 1.0]), velocity=1e-3, t_end=1.0,
                     file_dt=0.1, driven_depth=0.02, fixed_height=0.02, top_wall_mu=mu).sections()
        assert (float(o["walls/top/mu"]) if "walls/top/mu" in o else None) == want
    settled = Simulation("settle")
    settled.set_domain(length=(0.1, 0.1, 0.3))
    settled.add_random_grains(50, radius_mean=0.01, seed=1)
    settled.set_material(E=1e7, rho_s=2600.0)
    st.settle(settled, t_end=0.5, file_dt=0.1, damping_ratio=0.2, reference_radius=0.01)
    m, k = 4 / 3 * np.pi * 1e-6 * 2600.0, 1e7 * np.pi * 0.01
    assert settled.gamma_n == pytest.approx(0.4 * np.sqrt(k * m)) and settled.top["mode"] == 0


def test_consolidation_with_the_fluid_carries_it_into_the_shear(tmp_path):
    """consolidate(fluid=...) puts the pore-pressure grid on the consolidation (buoyancy from its start,
    not switched on at the shear's); shear from a snapshot with a grid keeps that grid and domain, so
    the consolidated pressure and porosity carry on, whatever cell= and trim_margin say."""
    p, s = snapshot(tmp_path)
    cons = st.consolidate(p, "cons", sigma0=1e4, t_end=1.0, file_dt=0.1, stop_rate=1e-2, stop_hold=0.05,
                          trim_margin=0.01, fluid=dict(cell=0.025, eta=2e-7, beta_f=4.5e-8, n_dem=5))
    out = cons.sections()
    assert int(out["fluid/enabled"]) == 1 and float(out["fluid/eta"]) == 2e-7 and int(out["fluid/n_dem"]) == 5
    assert list(out["fluid/grid"]) == list(cons.fluid_grid(0.025))  # the grid over the trimmed domain
    assert float(out["domain/length"][2]) == pytest.approx(0.1 + 0.01)  # the wall on the top grain, 1 cm above
    p2, s2 = snapshot(tmp_path, fluid=(3, 3, 4), name="cons.output00003.bin")  # as the consolidation ends
    s2["fluid/porosity"] = np.random.default_rng(2).uniform(0.35, 0.45, size=(4, 3, 3))
    tf.write(p2, s2)
    sh = st.shear(p2, "shear", profile=([0.02, 0.06], [0.0, 1.0]), t_end=1.0, file_dt=0.1, driven_depth=0.02,
                  fixed_height=0.02, trim_margin=0.01, fluid=dict(cell=0.04, eta=2e-7, gradient=(-50.0, 0.0)))
    out = sh.sections()
    assert list(out["domain/length"]) == list(s2["domain/length"]) and list(out["fluid/grid"]) == [3, 3, 4]
    for k in ("fluid/pressure", "fluid/porosity", "fluid/dphi_dt", "fluid/grain_force"):
        np.testing.assert_array_equal(out[k], s2[k], err_msg=k)
    assert list(out["fluid/gradient"]) == [-50.0, 0.0] and float(out["fluid/eta"]) == 2e-7
    dry = st.shear(p, "dry", profile=([0.02, 0.06], [0.0, 1.0]), t_end=1.0, file_dt=0.1, driven_depth=0.02,
                   fixed_height=0.02, trim_margin=0.01, fluid=dict(cell=0.04, eta=2e-7)).sections()
    assert float(dry["domain/length"][2]) < 0.15 and list(dry["fluid/grid"]) == [3, 3, 3]  # a new grid, trimmed


RAW = [r"\btf\.write\(", r"_fluid_sections", r"\bs\[\"[a-z_]+/[a-z_/]+\"\]\s*=", r"\.update\(\{\s*\"(walls|stop|time)",
       r"name_array", r"\bsim\.(x|radius|flags)\s*="]


@pytest.mark.parametrize("path", sorted((PY / "experiments").glob("*.py")) + sorted((PY / "examples").glob("*.py")),
                         ids=lambda p: p.name)
def test_experiments_and_examples_use_the_public_api(path):
    """No raw section edits or private helpers: the stages and the builder do that."""
    text = path.read_text()
    for pat in RAW:
        assert not re.search(pat, text), (path.name, pat)
