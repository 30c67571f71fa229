"""tillsim.builder: validation of every setter, placement without overlap, written sections."""
import copy
import inspect
import math
import os

import numpy as np
import pytest

import tillsim.format as tf
from tillsim.builder import Simulation


def base(name="b", n=300, **kw):
    sim = Simulation(name)
    sim.set_domain(length=(0.2, 0.2, 0.3), periodic=kw.pop("periodic", (True, True)))
    sim.add_random_grains(n, radius_mean=0.01, seed=5, **kw)
    sim.set_time(t_end=1.0, file_dt=0.1)
    return sim


def min_gap(x, r, length, periodic):
    """Smallest |x_i - x_j| - r_i - r_j over all pairs (minimum image on periodic axes)."""
    d = x[:, None, :] - x[None, :, :]
    for a in range(2):
        if periodic[a]:
            d[..., a] -= length[a] * np.round(d[..., a] / length[a])
    dist = np.sqrt(np.sum(d * d, axis=-1))
    gap = dist - (r[:, None] + r[None, :])
    np.fill_diagonal(gap, np.inf)
    return gap.min()


@pytest.mark.parametrize("placement", ["random", "lattice"])
@pytest.mark.parametrize("periodic", [(True, True), (False, True), (False, False)])
@pytest.mark.parametrize("distribution", ["uniform", "lognormal"])
def test_placement_does_not_overlap(placement, periodic, distribution):
    sim = base(n=400, periodic=periodic, placement=placement, distribution=distribution)
    x, r = sim.x, sim.radius
    assert x.shape == (400, 3)
    assert min_gap(x, r, sim.length, periodic) >= 0
    for a in range(3):
        if a < 2 and periodic[a]:
            assert np.all(x[:, a] >= 0) and np.all(x[:, a] < sim.length[a])
        else:
            assert np.all(x[:, a] - r >= 0) and np.all(x[:, a] + r <= sim.length[a])


def test_dense_packing_uses_the_lattice():
    sim = Simulation("dense")
    sim.set_domain(length=(0.16, 0.16, 0.9))
    sim.add_random_grains(2000, radius_mean=0.01, seed=42)  # volume fraction 0.36: beyond random addition
    assert min_gap(sim.x, sim.radius, sim.length, (True, True)) >= 0


def test_second_batch_avoids_the_first_and_z_range():
    for placement in ("random", "lattice"):
        sim = Simulation("two")
        sim.set_domain(length=(0.2, 0.2, 0.4))
        sim.add_random_grains(150, radius_mean=0.01, seed=1, z_range=(0.0, 0.1), placement=placement)
        assert np.all(sim.x[:, 2] + sim.radius <= 0.1)
        sim.add_random_grains(150, radius_mean=0.008, seed=2, z_range=(0.05, 0.2), placement=placement)
        assert len(sim.radius) == 300
        assert min_gap(sim.x, sim.radius, sim.length, (True, True)) >= 0


def test_radius_statistics():
    for dist in ("uniform", "lognormal"):
        sim = Simulation("stats")
        sim.set_domain(length=(1.0, 1.0, 1.0))
        sim.add_random_grains(3000, radius_mean=0.01, radius_rel_std=0.05, distribution=dist, seed=9)
        r = sim.radius
        assert abs(r.mean() / 0.01 - 1) < 0.005
        assert abs(r.std() / r.mean() - 0.05) < 0.005
        if dist == "uniform":
            assert r.max() <= 0.01 * (1 + 0.05 * math.sqrt(3)) and r.min() >= 0.01 * (1 - 0.05 * math.sqrt(3))


def test_same_seed_same_packing():
    a, b = base("s1"), base("s2")
    assert np.array_equal(a.x, b.x) and np.array_equal(a.radius, b.radius)
    c = Simulation("s3")
    c.set_domain(length=(0.2, 0.2, 0.3))
    c.add_random_grains(300, radius_mean=0.01, seed=6)
    assert not np.array_equal(a.x, c.x)


def test_cannot_place_names_n():
    sim = Simulation("full")
    sim.set_domain(length=(0.05, 0.05, 0.05), periodic=(False, False))
    with pytest.raises(ValueError, match=r"^n: "):
        sim.add_random_grains(500, radius_mean=0.01, seed=1)
    with pytest.raises(ValueError, match=r"^n: .*placement='lattice'"):
        sim.add_random_grains(60, radius_mean=0.005, seed=1, placement="random", max_attempts=50)


def test_write_default_path_and_contents(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sim = base("writer")
    sim.set_material(E=2e8, mu=0.3, rho_s=2650.0)
    sim.set_top_wall("stress", mass=3.0, sigma0=2e4)
    sim.set_stop(rate=1e-3, hold_time=0.05)
    sim.set_max_contacts(32)
    nf = sim.fix_grains_below(0.03)
    nd = sim.drive_grains_above(0.2)
    sim.set_profile([0.0, 0.1], [0.0, 0.011])
    path = sim.write()
    assert path == os.path.join("input", "writer.bin") and os.path.exists(path)
    s = tf.read(path)
    assert tf.get_name(s) == "writer" and int(s["meta/seed"]) == 5
    assert float(s["material/E"]) == 2e8 and float(s["material/mu"]) == 0.3
    assert int(s["walls/top/mode"]) == 2 and float(s["walls/top/mass"]) == 3.0
    top = float(np.max(s["grains/x"][:, 2] + s["grains/radius"]))
    assert top < float(s["walls/top/z"]) < top + 0.001
    assert int(s["stop/enabled"]) == 1 and float(s["stop/rate"]) == 1e-3 and float(s["stop/below_since"]) == -1
    assert int(s["params/max_contacts"]) == 32
    flags = s["grains/flags"]
    assert np.sum(flags & tf.FLAG_FIXED != 0) == nf > 0 and np.sum(flags & tf.FLAG_DRIVEN != 0) == nd > 0
    assert list(s["profile/vx"]) == [0.0, 0.011]
    assert list(s["domain/periodic"]) == [1, 1]


def test_auto_dt_is_eps_sqrt_m_over_k():
    sim = base("dt")
    sim.set_material(E=1e8, rho_s=2600.0)
    sim.set_time(t_end=1.0, file_dt=0.1, dt_eps=0.07)
    s = sim.sections()
    m_min = 4 / 3 * math.pi * sim.radius.min() ** 3 * 2600.0
    k_max = 1e8 * math.pi * sim.radius.max()
    assert math.isclose(float(s["params/dt"]), 0.07 * math.sqrt(m_min / k_max), rel_tol=1e-12)
    sim.set_time(t_end=1.0, file_dt=0.1, dt=1e-6)
    assert float(sim.sections()["params/dt"]) == 1e-6


@pytest.mark.parametrize("call, param", [
    (lambda s: s.set_domain(length=(0.1, -1, 0.1)), "length"),
    (lambda s: s.set_domain(length=(0.1, 0.1)), "length"),
    (lambda s: s.set_domain(length=(1, 1, 1), origin=(0, float("nan"), 0)), "origin"),
    (lambda s: s.set_domain(length=(1, 1, 1), periodic=(True,)), "periodic"),
    (lambda s: s.add_random_grains(0, radius_mean=0.01), "n"),
    (lambda s: s.add_random_grains(10, radius_mean=-0.01), "radius_mean"),
    (lambda s: s.add_random_grains(10, radius_mean=0.01, radius_rel_std=-1), "radius_rel_std"),
    (lambda s: s.add_random_grains(10, radius_mean=0.01, radius_rel_std=0.9), "radius_rel_std"),
    (lambda s: s.add_random_grains(10, radius_mean=0.01, distribution="normal"), "distribution"),
    (lambda s: s.add_random_grains(10, radius_mean=0.01, seed=-1), "seed"),
    (lambda s: s.add_random_grains(10, radius_mean=0.01, z_range=(0.5, 0.1)), "z_range"),
    (lambda s: s.add_random_grains(10, radius_mean=0.01, placement="hex"), "placement"),
    (lambda s: s.set_material(E=0), "E"),
    (lambda s: s.set_material(mu=-0.1), "mu"),
    (lambda s: s.set_material(rho_s=float("inf")), "rho_s"),
    (lambda s: s.set_material(gamma_n=-1), "gamma_n"),
    (lambda s: s.set_bottom_wall("yes"), "enabled"),
    (lambda s: s.set_top_wall("pressure"), "mode"),
    (lambda s: s.set_top_wall("stress", mass=0, sigma0=1e3), "mass"),
    (lambda s: s.set_top_wall("fixed", z=-1.0), "z"),
    (lambda s: s.set_top_wall("velocity", velocity=float("nan")), "velocity"),
    (lambda s: s.set_time(t_end=0, file_dt=0.1), "t_end"),
    (lambda s: s.set_time(t_end=1, file_dt=0), "file_dt"),
    (lambda s: s.set_time(t_end=1, file_dt=0.1, dt=-1e-6), "dt"),
    (lambda s: s.set_time(t_end=1, file_dt=0.1, dt_eps=2), "dt_eps"),
    (lambda s: s.set_profile([0.0, 0.0], [0, 1]), "y"),
    (lambda s: s.set_profile(list(range(65)), [0] * 65), "y"),
    (lambda s: s.set_profile([0.0, 0.1], [0.0]), "vx"),
    (lambda s: s.set_stop(rate=0, hold_time=1), "rate"),
    (lambda s: s.set_stop(rate=1e-3, hold_time=-1), "hold_time"),
    (lambda s: s.set_max_contacts(0), "n"),
    (lambda s: s.set_max_contacts(300), "n"),
    (lambda s: s.fix_grains_below(float("nan")), "z"),
    (lambda s: s.fix_grains_below(-1.0), "z"),
    (lambda s: s.drive_grains_above(10.0), "z"),
])
def test_setters_name_the_parameter(call, param):
    sim = Simulation("v")
    sim.set_domain(length=(0.2, 0.2, 0.3))
    sim.add_random_grains(20, radius_mean=0.01, seed=1)
    with pytest.raises(ValueError, match=rf"^{param}\b"):
        call(sim)


def test_name_and_order_checks(tmp_path):
    with pytest.raises(ValueError, match="^name"):
        Simulation("a/b")
    with pytest.raises(ValueError, match="^name"):
        Simulation("")
    sim = Simulation("order")
    with pytest.raises(ValueError, match="set_domain"):
        sim.add_random_grains(10, radius_mean=0.01)
    sim.set_domain(length=(0.2, 0.2, 0.2))
    with pytest.raises(ValueError, match="^n: no grains"):
        sim.write(tmp_path / "x.bin")
    sim.add_random_grains(10, radius_mean=0.01, seed=1)
    with pytest.raises(ValueError, match="^t_end"):
        sim.write(tmp_path / "x.bin")
    sim.set_time(1.0, 0.1)
    sim.set_top_wall("fixed", z=0.15)
    if np.max(sim.x[:, 2]) > 0.15:
        with pytest.raises(ValueError, match="^z"):
            sim.write(tmp_path / "x.bin")
    sim.set_top_wall("fixed", z=0.25)  # above the domain top 0.2
    with pytest.raises(ValueError, match="^z"):
        sim.write(tmp_path / "x.bin")


@pytest.mark.parametrize("n, length, periodic", [
    (1500, (0.16, 0.16, 0.6), (True, True)),     # the README example: volume fraction 0.41
    (1200, (0.16, 0.17, 0.5), (False, True)),
    (450, (0.1, 0.1, 0.5), (False, False)),
])
def test_lattice_reaches_dense_packings(n, length, periodic):
    sim = Simulation("dense2")
    sim.set_domain(length=length, periodic=periodic)
    sim.add_random_grains(n, radius_mean=0.01, seed=3, placement="lattice")
    x, r = sim.x, sim.radius
    assert min_gap(x, r, length, periodic) >= 0
    for a in range(3):
        if a < 2 and periodic[a]:
            assert np.all(x[:, a] >= 0) and np.all(x[:, a] < length[a])
        else:
            assert np.all(x[:, a] - r >= 0) and np.all(x[:, a] + r <= length[a])


# ---- one validation rule for every parameter (tillsim/_checks.py) ------------------------------

_TEMPLATES = {}


def _sim_for(setter):
    """A simulation in the state each setter expects: no domain for set_domain, a domain for
    add_random_grains, a domain with 20 grains for the others (copies of one built once)."""
    kind = {"set_domain": "bare", "add_random_grains": "domain"}.get(setter, "grains")
    if kind not in _TEMPLATES:
        sim = Simulation("checks")
        if kind != "bare":
            sim.set_domain(length=(0.2, 0.2, 0.3), periodic=(True, False))
        if kind == "grains":
            sim.add_random_grains(20, radius_mean=0.01, seed=1)
        _TEMPLATES[kind] = sim
    return copy.deepcopy(_TEMPLATES[kind])


_REQUIRED = {"set_domain": dict(length=(0.2, 0.2, 0.3)), "add_random_grains": dict(n=10, radius_mean=0.01, seed=1),
             "set_time": dict(t_end=1.0, file_dt=0.1), "set_fluid": dict(grid=(3, 3, 3)),
             "set_stop": dict(rate=1e-3, hold_time=0.1), "set_profile": dict(y=[0.05, 0.1], vx=[0.0, 0.01]),
             "fix_grains_below": dict(z=0.1), "drive_grains_above": dict(z=0.05), "set_max_contacts": dict(n=24),
             "set_top_wall": dict(mode="stress", sigma0=1e3)}


def _call(setter, **kw):
    sim = _sim_for(setter)
    return getattr(sim, setter)(**{**_REQUIRED.get(setter, {}), **kw}), sim


# (setter, parameter, a valid value): every scalar number a setter takes.
REAL_PARAMS = [
    ("add_random_grains", "radius_mean", 0.01), ("add_random_grains", "radius_rel_std", 0.05),
    ("set_material", "E", 7e8), ("set_material", "mu", 0.5), ("set_material", "rho_s", 2600.0),
    ("set_material", "gamma_n", 0.0),
    ("set_top_wall", "z", 0.29), ("set_top_wall", "mass", 1.0), ("set_top_wall", "sigma0", 1e3),
    ("set_top_wall", "sigma_amp", 10.0), ("set_top_wall", "sigma_freq", 1.0), ("set_top_wall", "velocity", 0.0),
    ("set_top_wall", "mu", 0.0),
    ("set_time", "t_end", 1.0), ("set_time", "file_dt", 0.1), ("set_time", "dt", 1e-6), ("set_time", "dt_eps", 0.07),
    ("fix_grains_below", "z", 0.1), ("drive_grains_above", "z", 0.05),
    ("set_stop", "rate", 1e-3), ("set_stop", "hold_time", 0.1),
    ("set_fluid", "eta", 1e-3), ("set_fluid", "beta_f", 4.5e-10), ("set_fluid", "k_c", 1e-12),
    ("set_fluid", "rho_f", 1000.0), ("set_fluid", "phi_min", 0.1), ("set_fluid", "phi_max", 0.9),
    ("set_fluid", "p_top", 0.0), ("set_fluid", "p_top_amp", 0.0), ("set_fluid", "p_top_freq", 0.0),
    ("set_fluid", "tolerance", 1e-8),
]
# (setter, parameter, a valid value, the largest value allowed): every integer a setter takes.
INT_PARAMS = [
    ("add_random_grains", "n", 10, 0xFFFFFFEF), ("add_random_grains", "seed", 1, 2**64 - 1),
    ("add_random_grains", "max_attempts", 500, None), ("set_max_contacts", "n", 24, 256),
    ("set_fluid", "max_iter", 10000, 2**31 - 1), ("set_fluid", "n_dem", 1, 2**31 - 1),
    ("set_fluid", "max_unconverged", 10, 2**31 - 1),
]
# (setter, parameter, a valid value): sequences of numbers, checked entry by entry.
VECTOR_PARAMS = [
    ("set_domain", "length", (0.2, 0.2, 0.3)), ("set_domain", "origin", (0.0, 0.0, 0.0)),
    ("set_gravity", "g", (0.0, 0.0, -9.81)), ("set_fluid", "gradient", (0.0, 0.0)),
    ("set_fluid", "grid", (3, 3, 3)), ("add_random_grains", "z_range", (0.0, 0.3)),
    ("set_profile", "y", [0.05, 0.1]), ("set_profile", "vx", [0.0, 0.01]),
]
# (setter, parameter): booleans.
FLAG_PARAMS = [("set_domain", "periodic"), ("set_bottom_wall", "enabled")]


def _expect_refused(setter, param, value, *pieces):
    with pytest.raises(ValueError) as e:
        _call(setter, **{param: value})
    msg = str(e.value)
    assert msg.startswith(param), msg
    for p in pieces:
        assert p in msg, (p, msg)
    return msg


@pytest.mark.parametrize("setter, param, good", REAL_PARAMS + [p[:3] for p in INT_PARAMS])
def test_numbers_refuse_bools_strings_and_others(setter, param, good):
    default = inspect.signature(getattr(Simulation, setter)).parameters[param].default
    for bad in (True, False, np.bool_(True), "7e8", "1", b"1", None, [1.0], 1 + 2j):
        if bad is None and default is None:  # None: "choose it for me"
            continue
        _expect_refused(setter, param, bad, repr(bad))


@pytest.mark.parametrize("setter, param, good", REAL_PARAMS)
def test_reals_accept_numpy_scalars_and_refuse_non_finite(setter, param, good):
    for v in (np.float64(good), np.float32(good), np.array(good)):
        _, sim = _call(setter, **{param: v})
    for bad in (float("nan"), float("inf"), -float("inf")):
        _expect_refused(setter, param, bad, repr(bad))


@pytest.mark.parametrize("setter, param, good, hi", INT_PARAMS)
def test_integers_are_checked_against_their_range(setter, param, good, hi):
    for v in (good, np.int64(good), np.uint32(good)):
        _call(setter, **{param: v})
    if hi is not None:
        msg = _expect_refused(setter, param, hi + 1, repr(hi + 1), str(hi))
        assert "integer" in msg
    _expect_refused(setter, param, -1, "-1", "integer")
    _expect_refused(setter, param, float(good), repr(float(good)), "integer")  # 3.0 is not an integer


def test_fluid_integers_no_longer_wrap():
    """max_iter=2**32+5 and n_dem=2**32+1 were written as 5 and 1 (the i32 of the file)."""
    _expect_refused("set_fluid", "max_iter", 2**32 + 5, "4294967301", "2147483647", "i32", "fluid/max_iter")
    _expect_refused("set_fluid", "n_dem", 2**32 + 1, "4294967297", "2147483647", "fluid/n_dem")
    _expect_refused("set_fluid", "grid", (2**31, 3, 3), "grid[0]", "2147483648", "2147483647")


@pytest.mark.parametrize("setter, param, good", VECTOR_PARAMS)
def test_vectors_check_every_entry(setter, param, good):
    _call(setter, **{param: tuple(np.float64(v) if isinstance(v, float) else np.int64(v) for v in good)})
    bad = list(good)
    bad[1] = True
    _expect_refused(setter, param, bad, f"{param}[1]", "True")
    bad[1] = "0.1"
    _expect_refused(setter, param, bad, f"{param}[1]", "'0.1'")
    _expect_refused(setter, param, "abc", repr("abc"))


@pytest.mark.parametrize("setter, param", FLAG_PARAMS)
def test_flags_refuse_numbers_and_strings(setter, param):
    good = (True, False) if param == "periodic" else True
    _call(setter, **{param: good})
    for bad in ("yes", 2, 1.0, None):
        v = (bad, False) if param == "periodic" else bad
        _expect_refused(setter, param, v, repr(bad))


@pytest.mark.parametrize("setter, param, bad, pieces", [
    ("set_material", "E", 0.0, ("0.0", "> 0")),
    ("set_material", "mu", -0.5, ("-0.5", ">= 0")),
    ("set_time", "dt_eps", 2.0, ("2.0", "(0.0, 1.0]")),
    ("set_fluid", "phi_max", 1.0, ("1.0", "(0.0, 1.0)")),
    ("set_max_contacts", "n", 0, ("0", "1 .. 256")),
    ("set_top_wall", "sigma_freq", -1.0, ("-1.0", ">= 0")),
    ("set_top_wall", "mu", -0.1, ("-0.1", ">= 0")),
    ("set_top_wall_friction", "mu", float("inf"), ("inf", "finite")),
    ("set_profile", "y", [0.05, 0.05], ("y[1]", "0.05", "increasing")),
    ("set_profile", "y", [0.05, 0.5], ("y[1]", "0.5", "[0.0, 0.2]")),      # outside the domain along y
    ("set_profile", "y", [[0.05, 0.1]], ("1-D", "(1, 2)")),                # a 2-D y
    ("set_profile", "y", list(np.linspace(0, 0.2, 65)), ("65", "1 .. 64")),
    ("set_profile", "vx", [0.0], ("vx", "1", "2")),
])
def test_messages_name_the_parameter_the_value_and_the_range(setter, param, bad, pieces):
    _expect_refused(setter, param, bad, *pieces)


def test_top_wall_friction_is_written_only_when_given_and_read_back(tmp_path):
    """walls/top/mu: absent for a wall with the grains' friction (the files of before), written for
    a wall with its own (0: frictionless), and kept by from_snapshot."""
    sim = base("wmu")
    sim.set_material(E=7e8, mu=0.4, rho_s=2600.0)
    sim.set_top_wall("stress", sigma0=1e3)
    assert "walls/top/mu" not in tf.read(sim.write(str(tmp_path / "grains.bin")))
    sim.set_top_wall("stress", sigma0=1e3, mu=0.0)
    s = tf.read(sim.write(str(tmp_path / "own.bin")))
    assert s["walls/top/mu"].dtype == np.float64 and s["walls/top/mu"].shape == () and float(s["walls/top/mu"]) == 0.0
    assert float(s["material/mu"]) == 0.4
    again = Simulation.from_snapshot(str(tmp_path / "own.bin"), name="again")
    assert again.top["mu"] == 0.0
    again.set_time(t_end=1.0, file_dt=0.1)
    assert float(tf.read(again.write(str(tmp_path / "again.bin")))["walls/top/mu"]) == 0.0
    # set_top_wall_friction changes the friction only: the wall's mode, load and motion stay
    again.top_state = (0.01, 5.0)
    again.set_top_wall_friction(0.25)
    s = tf.read(again.write(str(tmp_path / "quarter.bin")))
    assert float(s["walls/top/mu"]) == 0.25 and float(s["walls/top/sigma0"]) == 1e3 and int(s["walls/top/mode"]) == 2
    assert float(s["walls/top/vz"]) == 0.01 and float(s["walls/top/force"]) == 5.0
    again.set_top_wall_friction(None)  # back to the grains'
    assert "walls/top/mu" not in tf.read(again.write(str(tmp_path / "none.bin")))


def test_profile_needs_the_domain():
    with pytest.raises(ValueError, match="^y: call set_domain"):
        Simulation("p").set_profile([0.0, 1.0], [0.0, 0.0])
