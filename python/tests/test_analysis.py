"""tillsim.analysis on synthetic snapshots with known answers."""
import math

import numpy as np
import pytest

import tillsim.analysis as an
from synthetic import lattice

SC = 1.0 - math.pi / 6.0  # porosity of a simple-cubic packing of touching spheres


@pytest.mark.parametrize("axis, bins", [("z", 5), ("y", 4), ("x", 2), ("z", 1)])
def test_simple_cubic_porosity_profiles(axis, bins):
    s = lattice(n=(4, 4, 5))
    p = an.porosity_profile(s, axis=axis, bins=bins)
    np.testing.assert_allclose(p.value, SC, rtol=0, atol=1e-12)
    assert len(p.centre) == bins


def test_simple_cubic_porosity_with_offset_bins_and_periodic_images():
    s = lattice(n=(4, 4, 5))
    # bins shifted by a/3 across y: every full period still holds one sphere's volume (with images)
    a = 0.02
    edges = np.arange(5) * a + a / 3
    edges = edges[edges <= 0.08]
    p = an.porosity_profile(s, axis="y", bins=edges)
    np.testing.assert_allclose(p.value, SC, atol=1e-12)
    # quarter-grain bins along z differ, but their mean is the packing's
    q = an.porosity_profile(s, axis="z", bins=20)
    assert not np.allclose(q.value, SC)
    assert np.mean(q.value) == pytest.approx(SC, abs=1e-12)


def test_bulk_porosity_and_height():
    s = lattice(n=(3, 4, 6))
    assert an.layer_height(s) == pytest.approx(0.12)
    assert an.bulk_porosity(s) == pytest.approx(SC, abs=1e-12)
    s2 = lattice(n=(3, 4, 6), top_wall=False)  # top of the highest grain
    assert an.bulk_porosity(s2) == pytest.approx(SC, abs=1e-12)


def test_linear_velocity_profile_gives_the_shear_strain_rate():
    s = lattice(n=(4, 4, 6))
    rate = 0.7
    s["grains/velocity"][:, 0] = rate * s["grains/x"][:, 2] + 0.01
    p = an.velocity_profile(s, axis="z", bins=6)
    np.testing.assert_allclose(p.value, rate * p.coord + 0.01, atol=1e-14)
    np.testing.assert_allclose(p.coord, p.centre, atol=1e-14)
    g = an.shear_strain_rate_profile(s, axis="z", bins=6)
    np.testing.assert_allclose(g.value, rate, rtol=1e-12)
    # bins that do not line up with the grain layers: still exact (derivative in the mean coordinate)
    g = an.shear_strain_rate_profile(s, axis="z", bins=4)
    np.testing.assert_allclose(g.value, rate, rtol=1e-12)


def test_velocity_profile_across_y_and_selection():
    s = lattice(n=(4, 8, 4))
    y = s["grains/x"][:, 1]
    s["grains/velocity"][:, 0] = np.where(y > 0.08, 1.0, 0.0)
    p = an.velocity_profile(s, axis="y", bins=8)
    np.testing.assert_allclose(p.value, [0, 0, 0, 0, 1, 1, 1, 1])
    dv = an.shear_strain_rate_profile(s, axis="y", bins=8)
    assert dv.value[3] == pytest.approx(0.5 / 0.02) and dv.value[0] == 0
    q = an.velocity_profile(s, axis="z", bins=4, y_range=(0.09, 0.16))
    np.testing.assert_allclose(q.value, 1.0)
    s["grains/flags"][y > 0.08] = 2
    q = an.velocity_profile(s, axis="z", bins=4, exclude_flagged=True)
    np.testing.assert_allclose(q.value, 0.0)
    e = an.velocity_profile(s, axis="z", bins=4, range=(0.2, 0.3))
    assert np.all(np.isnan(e.value)) and np.all(e.count == 0)


def test_bins_and_axis_are_checked():
    s = lattice()
    with pytest.raises(ValueError, match="^axis"):
        an.porosity_profile(s, axis="w")
    with pytest.raises(ValueError, match="^bins"):
        an.porosity_profile(s, bins=0)
    with pytest.raises(ValueError, match="^bins"):
        an.velocity_profile(s, bins=[0.1, 0.05])


def test_volumetric_strain_and_rate():
    snaps = []
    for t in (0.0, 1.0, 2.0, 3.0):
        s = lattice(n=(2, 2, 5), t=t)
        s["walls/top/z"] = np.float64(0.1 * (1 - 0.01 * t))
        snaps.append(s)
    t, eps = an.volumetric_strain(snaps)
    np.testing.assert_allclose(eps, [0, -0.01, -0.02, -0.03], atol=1e-12)
    t, rate = an.volumetric_strain_rate(snaps)
    np.testing.assert_allclose(rate * np.array([1, 0.99, 0.98, 0.97]), -0.01, rtol=1e-9)
    s = snaps[0]
    s["walls/top/vz"] = np.float64(-0.002)
    assert an.volumetric_strain_rate(snapshot=s) == pytest.approx(-0.002 / 0.1)


def test_normal_and_shear_stress_and_friction():
    s = lattice(n=(4, 5, 3))  # area 0.08 x 0.1
    A = 0.08 * 0.1
    s["walls/top/force"] = np.float64(1000.0 * A)
    assert an.normal_stress(s) == pytest.approx(1000.0)
    top = s["grains/x"][:, 2] > 0.04
    s["grains/flags"][top] = 2
    s["grains/force"][top, 0] = -3.0
    s["grains/force"][~top, 0] = 99.0  # not driven: ignored
    n_top = int(top.sum())
    assert an.shear_stress(s) == pytest.approx(3.0 * n_top / A)
    # fluid force is removed from the total force
    s["fluid/grain_force"] = np.zeros_like(s["grains/force"])
    s["fluid/grain_force"][top, 0] = -1.0
    assert an.shear_stress(s) == pytest.approx(2.0 * n_top / A)
    assert an.friction(s) == pytest.approx(2.0 * n_top / A / 1000.0)
    y = s["grains/x"][:, 1]
    half = an.shear_stress(s, y_range=(0.0, 0.05))
    assert half == pytest.approx(2.0 * int((top & (y <= 0.05)).sum()) / (0.08 * 0.05))
    assert an.shear_stress(s, width=0.05) == pytest.approx(2.0 * n_top / (0.08 * 0.05))
    with pytest.raises(ValueError, match="^width"):
        an.shear_stress(s, width=0)


def _fluid_snapshot(grid=(4, 4, 5)):
    return lattice(n=(4, 4, 5), fluid=grid)


def test_pressure_gradient_flux_and_transmissivity():
    s = _fluid_snapshot()
    xc, yc, zc = an.fluid_cell_centres(s)
    Z, Y, X = np.meshgrid(zc, yc, xc, indexing="ij")
    s["fluid/pressure"] = 500.0 * (0.1 - Z) + 3.0 * np.sin(2 * np.pi * X / 0.08) * 0  # linear in z
    s["fluid/gradient"] = np.array([-200.0, 50.0])
    g = an.pressure_gradient(s)
    np.testing.assert_allclose(g[..., 2], -500.0, rtol=1e-12)
    np.testing.assert_allclose(g[..., 0], -200.0, atol=1e-9)
    np.testing.assert_allclose(g[..., 1], 50.0, atol=1e-9)
    np.testing.assert_allclose(an.pressure_gradient(s, total=False)[..., 0], 0.0, atol=1e-9)
    q = an.darcy_flux(s)
    np.testing.assert_allclose(q[..., 0], 2e-12 / 1e-3 * 200.0, rtol=1e-12)
    np.testing.assert_allclose(an.relative_fluid_velocity(s)[..., 2], 2e-12 / 1e-3 * 500.0 / 0.4, rtol=1e-12)
    T = an.transmissivity(s)
    assert T.shape == (4, 4)
    np.testing.assert_allclose(T, 2e-12 / 1e-3 * 0.1, rtol=1e-12)  # all 5 layers lie in the packing
    Qx, Qy = an.horizontal_discharge(s)
    np.testing.assert_allclose(Qx, T * 200.0, rtol=1e-12)
    np.testing.assert_allclose(Qy, -T * 50.0, rtol=1e-12)
    # the layer above the wall is left out of the column sums
    s["walls/top/z"] = np.float64(0.08)
    np.testing.assert_allclose(an.transmissivity(s), 2e-12 / 1e-3 * 0.08, rtol=1e-12)


def test_periodic_gradient_and_interpolation():
    s = _fluid_snapshot()
    xc, yc, zc = an.fluid_cell_centres(s)
    Z, Y, X = np.meshgrid(zc, yc, xc, indexing="ij")
    s["fluid/pressure"] = np.cos(2 * np.pi * X / 0.08)
    g = an.pressure_gradient(s)
    h = 0.02
    expect = (np.cos(2 * np.pi * (X + h) / 0.08) - np.cos(2 * np.pi * (X - h) / 0.08)) / (2 * h)  # wraps
    np.testing.assert_allclose(g[..., 0], expect, atol=1e-9)
    # trilinear interpolation reproduces a field linear in z between cell centres
    lin = 7.0 * Z + 1.0
    pts = np.array([[0.03, 0.05, 0.035], [0.07, 0.01, 0.05], [0.079, 0.0, 0.085]])
    np.testing.assert_allclose(an.interpolate_cells(s, lin, pts), 7.0 * pts[:, 2] + 1.0, rtol=1e-12)
    # clamped below the first and above the last centre
    out = an.interpolate_cells(s, lin, np.array([[0.01, 0.01, 0.001], [0.01, 0.01, 0.099]]))
    np.testing.assert_allclose(out, [7.0 * zc[0] + 1.0, 7.0 * zc[-1] + 1.0])


def test_fluid_profiles():
    s = _fluid_snapshot()
    xc, yc, zc = an.fluid_cell_centres(s)
    Z, Y, X = np.meshgrid(zc, yc, xc, indexing="ij")
    s["fluid/porosity"] = 0.3 + Z + 0 * Y
    z, phi = an.fluid_profile(s, "porosity", axis="z")
    np.testing.assert_allclose(phi, 0.3 + zc)
    y, phi_y = an.fluid_profile(s, "porosity", axis="y")
    np.testing.assert_allclose(phi_y, 0.3 + zc.mean())
    s["fluid/porosity"] = 0.3 + Y
    y, phi_y = an.fluid_profile(s, "porosity", axis="y")
    np.testing.assert_allclose(phi_y, 0.3 + yc)
    assert an.fluid_profile_yz(s, "porosity").shape == (5, 4)
    del s["fluid/permeability"]
    _, k = an.fluid_profile(s, "permeability", axis="y")
    np.testing.assert_allclose(k, 1e-10 * (0.3 + yc) ** 3 / (0.7 - yc) ** 2)
    with pytest.raises(ValueError, match="^component"):
        an.fluid_profile(s, "flux", axis="z")
    _, qxy = an.fluid_profile(s, "flux", axis="z", component="xy")
    np.testing.assert_allclose(qxy, 0.0)


def test_no_fluid_sections():
    s = lattice()
    assert not an.has_fluid(s)
    with pytest.raises(ValueError, match="no pore-pressure grid"):
        an.darcy_flux(s)
    np.testing.assert_array_equal(an.stability_ratio(s), 0.0)
    assert an.mobilised_fraction(s) == 0.0


def test_stability_ratio_eq6_and_mobilised_fraction():
    s = _fluid_snapshot()
    N = len(s["grains/radius"])
    V = 4 / 3 * math.pi * 0.01 ** 3
    G = 3000.0
    s["fluid/gradient"] = np.array([-G * 0.6, G * 0.8])  # |grad_xy| = G
    fz = np.linspace(0.01, 0.2, N)
    s["grains/force"][:, 2] = -fz + 0.05  # total force includes the fluid part 0.05
    s["fluid/grain_force"][:, 2] = 0.05
    M = an.stability_ratio(s)
    np.testing.assert_allclose(M, G * V / (0.5 * fz), rtol=1e-12)
    assert an.mobilised_fraction(s) == pytest.approx(np.mean(G * V / (0.5 * fz) > 1))
    assert 0 < an.mobilised_fraction(s) < 1
    s["grains/force"][0, 2] = 0.05  # no contact force: infinitely unstable
    assert np.isinf(an.stability_ratio(s)[0])
    s["grains/flags"][:] = 1
    assert math.isnan(an.mobilised_fraction(s))


def test_stability_ratio_uses_the_engines_vertical_contact_load():
    # With fluid/grain_load (the engine's sum of |f_n . z| over the contacts) the ratio uses it,
    # not the net vertical contact force (here the same for every grain: its buoyant weight).
    s = _fluid_snapshot()
    N = len(s["grains/radius"])
    V = 4 / 3 * math.pi * 0.01 ** 3
    G = 3000.0
    s["fluid/gradient"] = np.array([G, 0.0])
    s["grains/force"][:, 2] = 0.0
    s["fluid/grain_force"][:, 2] = -0.07
    load = np.linspace(0.1, 2.0, N)
    s["fluid/grain_load"] = load
    np.testing.assert_allclose(an.stability_ratio(s), G * V / (0.5 * load), rtol=1e-12)
    del s["fluid/grain_load"]
    np.testing.assert_allclose(an.stability_ratio(s), G * V / (0.5 * 0.07), rtol=1e-12)


def test_velocity_ratio_map_and_onset():
    snaps = []
    v_sh = 0.01
    for t in (0.0, 1.0, 2.0):
        s = lattice(n=(4, 4, 5), t=t)
        z = s["grains/x"][:, 2]
        depth = 0.1 - z
        v = v_sh * np.clip(1 - depth / 0.05, 0, 1)
        if t == 2.0:
            v = np.where(np.abs(depth - 0.05) < 0.011, 2.5 * v_sh, v)  # a fast layer at 5 cm depth
        s["grains/velocity"][:, 0] = v
        snaps.append(s)
    t, depth, r = an.velocity_ratio_map(snaps, v_sh, bins=5)
    np.testing.assert_allclose(depth, [0.01, 0.03, 0.05, 0.07, 0.09])
    np.testing.assert_allclose(r[:, 0], [0.8, 0.4, 0.0, 0.0, 0.0], atol=1e-12)
    assert r.shape == (5, 3)
    t_on, d_on = an.onset_of_mobilisation(t, depth, r, min_snapshots=1)
    assert t_on == 2.0 and d_on == pytest.approx(0.05)
    assert all(math.isnan(v) for v in an.onset_of_mobilisation(t[:2], depth, r[:, :2], min_snapshots=1))
    # one snapshot above the threshold is not a lasting event (the default asks for two)
    assert all(math.isnan(v) for v in an.onset_of_mobilisation(t, depth, r))
    assert an.shear_zone_thickness(depth, r[:, 0], 0.1) == pytest.approx(0.03 + 0.02 * 0.3 / 0.4)


def test_grain_map():
    s = lattice(n=(4, 4, 5))
    s["grains/velocity"][:, 0] = s["grains/x"][:, 1]
    ye, ze, phi = an.grain_map(s, "porosity", bins=(4, 5))
    np.testing.assert_allclose(phi, SC, atol=1e-12)  # one whole sphere per bin column cell
    ye, ze, vx = an.grain_map(s, "vx", bins=(4, 5))
    np.testing.assert_allclose(vx, np.broadcast_to(0.5 * (ye[:-1] + ye[1:]), (5, 4)))


def test_shear_stress_at_the_fixed_base():
    s = lattice(n=(4, 5, 3))
    A = 0.08 * 0.1
    z = s["grains/x"][:, 2]
    s["grains/flags"][z < 0.02] = 1
    s["grains/force"][z < 0.02, 0] = 0.5
    s["grains/flags"][z > 0.04] = 2
    s["grains/force"][z > 0.04, 0] = -0.8  # the driven layer also feels the wall's friction
    n = int((z < 0.02).sum())
    assert an.shear_stress(s, layer="fixed") == pytest.approx(0.5 * n / A)
    assert an.shear_stress(s) == pytest.approx(0.8 * n / A)
    with pytest.raises(ValueError, match="^layer"):
        an.shear_stress(s, layer="top")


def test_steady_trend_tells_a_drift_from_fluctuations():
    rng = np.random.default_rng(7)
    t = np.linspace(2.0, 6.0, 12)
    noise = rng.normal(0.0, 0.05, t.size)
    flat = an.steady_trend(t, 0.8 + noise)
    assert flat.steady
    assert flat.mean == pytest.approx(0.8, abs=0.05)
    assert flat.scatter == pytest.approx(0.05, rel=0.6)
    # a drift of 0.5 over the window, ten times the fluctuations: not steady, and the change is found
    ramp = an.steady_trend(t, 0.8 + 0.125 * (t - 2.0) + noise)
    assert not ramp.steady
    assert ramp.change == pytest.approx(0.5, abs=4 * ramp.change_err)
    # an exact line: the change is exact, its error zero
    line = an.steady_trend([0.0, 1.0, 2.0, 3.0], [1.0, 1.5, 2.0, 2.5])
    assert line.change == pytest.approx(1.5) and line.change_err == pytest.approx(0.0, abs=1e-12)
    assert not line.steady
    with pytest.raises(ValueError, match="3 finite points"):
        an.steady_trend([1.0, 2.0], [0.1, 0.2])
    with pytest.raises(ValueError, match="distinct times"):
        an.steady_trend([1.0, 1.0, 1.0], [0.1, 0.2, 0.3])
