"""Random dense packings (placement='grow', tillsim.packing): the volume fraction reached, no
overlap, the time for 1e4 grains."""
import math
import time

import numpy as np
import pytest

from tillsim.builder import Simulation


def worst_overlap(x, r, length, periodic):
    """max over pairs of (r_i + r_j - |x_i - x_j|) / (r_i + r_j), minimum image on periodic x, y:
    every pair closer than 2 r_max in z, found in the order of z (z is never periodic)."""
    order = np.argsort(x[:, 2])
    x, r = x[order], r[order]
    worst, reach = -np.inf, 2 * r.max()
    for k in range(1, len(x)):
        d = x[k:] - x[:-k]
        if np.all(d[:, 2] >= reach):
            break
        for a in range(2):
            if periodic[a]:
                d[:, a] -= length[a] * np.round(d[:, a] / length[a])
        rr = r[k:] + r[:-k]
        worst = max(worst, float(np.max((rr - np.sqrt(np.einsum("ij,ij->i", d, d))) / rr)))
    return worst


def box_for(n, r_mean, fraction, shape):
    v = n * 4.0 / 3.0 * math.pi * r_mean ** 3 * (1 + 3 * 0.05 ** 2) / fraction  # <r^3> of the uniform radii
    k = (v / np.prod(shape)) ** (1.0 / 3.0)
    return tuple(k * s for s in shape)


def check(sim, periodic):
    x, r, L = sim.x, sim.radius, sim.length
    assert worst_overlap(x, r, L, periodic) <= 0.0
    for a in range(3):
        if a < 2 and periodic[a]:
            assert np.all((x[:, a] >= 0) & (x[:, a] < L[a]))
        else:
            assert np.all(x[:, a] - r >= 0) and np.all(x[:, a] + r <= L[a])
    return float(np.sum(4.0 / 3.0 * math.pi * r ** 3) / np.prod(L))


@pytest.mark.parametrize("periodic", [(True, True), (False, True)])
def test_300_grains_at_a_fraction_of_035_in_a_cube(periodic):
    """Random addition and the lattice could not place these (a cube too small for the lattice's rows)."""
    sim = Simulation("cube")
    sim.set_domain(length=box_for(300, 0.01, 0.35, (1, 1, 1)), periodic=periodic)
    sim.add_random_grains(300, radius_mean=0.01, seed=42)
    assert check(sim, periodic) == pytest.approx(0.35, rel=0.02)


def test_ten_thousand_grains_at_a_fraction_of_055():
    sim = Simulation("dense")
    sim.set_domain(length=box_for(10000, 0.01, 0.55, (1, 1, 2)), periodic=(True, True))
    t = time.perf_counter()
    sim.add_random_grains(10000, radius_mean=0.01, seed=7, placement="grow")
    took = time.perf_counter() - t
    assert check(sim, (True, True)) >= 0.55
    assert took < 10.0  # (about 1 s on an idle core)


def test_grow_avoids_earlier_grains_and_keeps_to_z_range():
    sim = Simulation("two")
    sim.set_domain(length=(0.15, 0.15, 0.2))
    sim.add_random_grains(150, radius_mean=0.01, seed=1, z_range=(0.0, 0.06), placement="grow")  # fraction 0.47
    assert np.all(sim.x[:, 2] + sim.radius <= 0.06)
    sim.add_random_grains(150, radius_mean=0.008, seed=2, z_range=(0.04, 0.1), placement="grow")
    assert len(sim.radius) == 300 and np.all(sim.x[150:, 2] - sim.radius[150:] >= 0.04)
    check(sim, (True, True))


def test_too_dense_names_n():
    sim = Simulation("full")
    sim.set_domain(length=box_for(300, 0.01, 0.72, (1, 1, 1)), periodic=(True, True))
    with pytest.raises(ValueError, match=r"^n: 300 grains .*volume fraction 0\.7.*\(grow placement\)"):
        sim.add_random_grains(300, radius_mean=0.01, seed=1, placement="grow")
