"""tillsim.builder: validation of every setter, placement without overlap, written sections."""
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
    (lambda s: s.set_profile([0.0, 1.0], [0.0]), "vx"),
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
