"""tillsim.hydraulics and tillsim.shear_zone on analytic fields and profiles of known answer."""
import math

import numpy as np
import pytest

import tillsim.analysis as an
import tillsim.hydraulics as hy
import tillsim.shear_zone as sz
from synthetic import lattice


def _margin(phi_near=0.45, phi_far=0.40, k_c=1e-10):
    """A 4 x 8 x 5 fluid grid (cells 0.02 m; y centres 0.01..0.15) with porosity phi_near in the
    y columns next to the discontinuities y = 0.04 and 0.12, phi_far elsewhere; no permeability section."""
    s = lattice(n=(4, 8, 5), fluid=(4, 8, 5))
    _, yc, _ = an.fluid_cell_centres(s)
    near = np.min(np.abs(yc[:, None] - np.array([0.04, 0.12])[None, :]), axis=1) <= 0.011
    s["fluid/porosity"] = np.broadcast_to(np.where(near, phi_near, phi_far)[None, :, None], (5, 8, 4)).copy()
    s["fluid/k_c"] = np.float64(k_c)
    del s["fluid/permeability"]
    return s, yc, near


def kc(phi, k_c=1e-10):
    return k_c * phi ** 3 / (1 - phi) ** 2


def test_permeability_transmissivity_and_flux_of_a_layered_field():
    s, yc, near = _margin()
    k = hy.permeability_yz(s)
    np.testing.assert_allclose(k, np.broadcast_to(np.where(near, kc(0.45), kc(0.40)), (5, 8)), rtol=1e-12)
    T = hy.transmissivity_y(s)
    np.testing.assert_allclose(T, np.where(near, kc(0.45), kc(0.40)) * 0.1 / 1e-3, rtol=1e-12)  # H = 0.1 m
    q, Q = hy.margin_flux(s, gradient=-500.0)
    np.testing.assert_allclose(Q, T * 500.0, rtol=1e-12)
    np.testing.assert_allclose(q, k * 500.0 / 1e-3, rtol=1e-12)
    # along x the cells of a row are in series: the harmonic mean, not the arithmetic one
    s["fluid/porosity"][:, :, 0] = 0.3
    k = hy.permeability_yz(s)
    np.testing.assert_allclose(k[:, 0], 4 / (1 / kc(0.3) + 3 / kc(0.40)), rtol=1e-12)


def test_permeability_uses_the_engines_porosity_clamp():
    s, _, _ = _margin(phi_near=0.95)  # beyond phi_max = 0.9: the engine clamps before Kozeny-Carman
    _, k = an.fluid_profile(s, "permeability", axis="y")
    assert k.max() == pytest.approx(kc(0.9), rel=1e-12)
    s["fluid/phi_max"] = np.float64(0.92)
    assert hy.permeability_yz(s).max() == pytest.approx(kc(0.92), rel=1e-12)


def test_enhancement_at_the_discontinuities_with_its_uncertainty():
    s, yc, near = _margin()
    start = hy.transmissivity_y(_margin(phi_near=0.40)[0])  # before shearing: uniform
    snaps = [hy.transmissivity_y(_margin(phi_near=p)[0]) for p in (0.44, 0.45, 0.46)]
    e = hy.margin_enhancement(yc, snaps, (0.04, 0.12), 0.011, far_distance=0.025, start=start)
    ratios = [kc(p) / kc(0.40) for p in (0.44, 0.45, 0.46)]
    assert e.n == 3
    assert e.far == pytest.approx(np.mean(ratios), rel=1e-12)
    assert e.far_err == pytest.approx(np.std(ratios, ddof=1) / math.sqrt(3), rel=1e-9)
    assert e.start == pytest.approx(np.mean(ratios), rel=1e-12)  # the far field did not change here
    near_T = [kc(p) * 0.1 / 1e-3 for p in (0.44, 0.45, 0.46)]  # the near-bin means themselves, with errors
    assert e.near == pytest.approx(np.mean(near_T), rel=1e-12)
    assert e.near_err == pytest.approx(np.std(near_T, ddof=1) / math.sqrt(3), rel=1e-9)
    assert e.far_field == pytest.approx(kc(0.40) * 0.1 / 1e-3, rel=1e-12) and e.far_field_err == pytest.approx(0.0)
    one = hy.margin_enhancement(yc, snaps[1], (0.04, 0.12), 0.011, far_distance=0.025)
    assert one.far == pytest.approx(kc(0.45) / kc(0.40)) and math.isnan(one.far_err) and math.isnan(one.start)
    with pytest.raises(ValueError, match="^margin_enhancement: no bins near"):
        hy.margin_enhancement(yc, snaps, (0.04,), 0.001)


DEPTH = 0.01 + 0.02 * np.arange(12)  # bin centres, m


@pytest.mark.parametrize("model, params", [("exponential", (1.0, 0.04)), ("erf", (1.0, 0.06, 0.03)),
                                           ("tanh", (1.0, 0.08, 0.025))])
def test_fitted_width_of_a_profile_of_known_width(model, params):
    r = sz.MODELS[model](DEPTH, *params)
    f = sz.fit_profile(DEPTH, r, model)
    assert f.width == pytest.approx(params[-1], rel=1e-6)
    assert f.width_err < 1e-6 * params[-1]
    # with noise: the width within three standard errors, and an error that is not zero
    rng = np.random.default_rng(3)
    fits = [sz.fit_profile(DEPTH, r + rng.normal(0, 0.02, r.size), model) for _ in range(20)]
    assert all(abs(x.width - params[-1]) < 3.5 * x.width_err for x in fits)
    assert all(0 < x.width_err < 0.3 * params[-1] for x in fits)


def test_width_over_snapshots_and_the_cutoffs_it_replaces():
    lam = 0.04
    rng = np.random.default_rng(5)
    maps = np.stack([np.exp(-DEPTH / (lam * (1 + 0.05 * rng.normal()))) for _ in range(8)], axis=1)
    mean, err, widths = sz.thickness_over_snapshots(DEPTH, maps)
    assert len(widths) == 8 and abs(mean - lam) < 4 * err and err > 0
    cut = sz.cutoff_thickness(DEPTH, np.exp(-DEPTH / lam))
    # an exponential falls below level at lam ln(1/level): each cut-off is a different thickness
    for level, d in cut.items():
        assert d == pytest.approx(lam * math.log(1 / level), rel=0.05)
    with pytest.raises(ValueError, match="^model"):
        sz.fit_profile(DEPTH, maps[:, 0], "gauss")
    with pytest.raises(ValueError, match="finite bins"):
        sz.fit_profile(DEPTH[:2], maps[:2, 0])


def test_solved_discharge_is_the_imposed_flux_without_excess_pressure_gradients():
    """Q_x(y) from the pressure solution (imposed gradient and the solved excess pressure): equal to
    T |G| when the excess pressure varies with depth only (hydrostatic-like), and opposite in sign to
    the imposed dp/dx (the flux runs down the gradient)."""
    s, yc, near = _margin()
    s["fluid/gradient"] = np.array([-500.0, 0.0])
    s["fluid/pressure"] = np.broadcast_to(np.linspace(100.0, 0.0, 5)[:, None, None], (5, 8, 4)).copy()
    Q = hy.solved_discharge_y(s)
    np.testing.assert_allclose(Q, hy.margin_flux(s)[1], rtol=1e-12)
    assert np.all(Q > 0)
    s["fluid/gradient"] = np.array([500.0, 0.0])
    np.testing.assert_allclose(hy.solved_discharge_y(s), -hy.margin_flux(s)[1], rtol=1e-12)
