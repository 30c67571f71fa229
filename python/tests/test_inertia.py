"""The inertia number I = gamma_dot d sqrt(rho_s / p) of a shear stage: chosen below the quasi-static
bound by tillsim.stages.shear, warned about when the user's velocity exceeds it, measured from snapshots."""
import math
import warnings

import numpy as np
import pytest

import tillsim.format as tf
import tillsim.inertia as inr
import tillsim.stages as st
from synthetic import lattice


def test_inertia_number_by_hand():
    # 0.5 1/s, d = 0.02 m, quartz-like 2600 kg/m^3 at 10 kPa: 0.5 * 0.02 * sqrt(0.26) = 5.099e-3
    assert inr.inertia_number(0.5, 0.02, 2600.0, 1e4) == pytest.approx(5.0990195e-3, rel=1e-7)
    assert inr.inertia_number(0.0, 0.02, 2600.0, 1e4) == 0.0
    with pytest.raises(ValueError, match=r"^p: the confining normal stress must be > 0 Pa"):
        inr.inertia_number(0.5, 0.02, 2600.0, 0.0)


def test_profile_shear_rate_is_the_steepest_segment():
    # the shear-margin ramp: 0 -> 1 over 0.01 m, flat, 1 -> 0 over 0.02 m
    assert inr.profile_gradient([0.035, 0.045, 0.115, 0.135], [0.0, 1.0, 1.0, 0.0]) == pytest.approx(100.0)
    assert inr.profile_gradient([0.0], [1.0]) == 0.0  # uniform: no ramp


def _consolidated(tmp_path, sigma0=1e4):
    """A consolidated-looking input: a lattice of 5 layers of d = 0.02 m under a stress wall at sigma0."""
    s = lattice(n=(4, 8, 5))
    s["walls/top/sigma0"] = np.float64(sigma0)
    s["walls/top/mass"] = np.float64(1.0)
    p = tmp_path / "cons.bin"
    tf.write(p, s)
    return p


RAMP = ([0.035, 0.045, 0.115, 0.125], [0.0, 1.0, 1.0, 0.0])  # 0 -> V over 0.01 m: 100 /m


def _shear(path, **kw):
    return st.shear(path, "shear", RAMP, t_end=0.1, file_dt=0.05, driven_depth=0.02, fixed_height=0.02, **kw)


def test_shear_chooses_a_quasi_static_velocity(tmp_path):
    p = _consolidated(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the chosen velocity warns about nothing
        sim = _shear(p)
    v = np.asarray(sim.profile_vx)
    V = float(np.max(np.abs(v)))
    # I = V * 100 /m * 0.02 m * sqrt(2600 / 1e4) = INERTIA_TARGET: V = 5e-4 / (2 * 0.5099) = 4.903e-4 m/s
    assert inr.INERTIA_TARGET < inr.INERTIA_MAX == 1e-3
    assert V == pytest.approx(inr.INERTIA_TARGET / (100.0 * 0.02 * math.sqrt(0.26)), rel=1e-12)
    assert V == pytest.approx(4.903e-4, rel=1e-3)
    np.testing.assert_allclose(v, V * np.array(RAMP[1]))
    # a profile without a ramp: the free height between the FIXED base and the DRIVEN layer
    # (0.1 - 0.02 - 0.02 = 0.06 m) sets the shear rate V / 0.06 m
    flat = st.shear(p, "flat", ([0.0], [1.0]), t_end=0.1, file_dt=0.05, driven_depth=0.02, fixed_height=0.02)
    assert float(flat.profile_vx[0]) == pytest.approx(inr.INERTIA_TARGET * 0.06 / (0.02 * math.sqrt(0.26)))


def test_an_explicit_fast_velocity_warns_in_one_line(tmp_path):
    p = _consolidated(tmp_path)
    with pytest.warns(inr.InertiaWarning) as rec:
        sim = _shear(p, velocity=1.114e-2)  # the seed's V_sh: I = 1.114 * 0.02 * 0.5099 = 1.136e-2
    msg = str(rec[0].message)
    assert "\n" not in msg and "I = 0.0114" in msg and "1e-3" in msg and "velocity" in msg
    assert float(np.max(sim.profile_vx)) == 1.114e-2  # the user's choice is kept
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _shear(p, velocity=1e-4)  # I = 1e-4 * 1.02 = 1.0e-4: quiet


def test_the_profile_is_a_shape(tmp_path):
    p = _consolidated(tmp_path)
    with pytest.raises(ValueError, match=r"^profile: the shape u of v_x = velocity \* u must have max \|u\| = 1"):
        st.shear(p, "bad", ([0.0, 0.1], [0.0, 0.01]), t_end=0.1, file_dt=0.05, driven_depth=0.02,
                 fixed_height=0.02)  # an old-style profile in m/s
    with pytest.raises(ValueError, match=r"^velocity must be finite and > 0"):
        _shear(p, velocity=0.0)


def test_without_a_load_the_velocity_must_be_given(tmp_path):
    s = lattice(n=(4, 8, 5), top_wall=False)  # no wall: no confining stress to choose a velocity by
    p = tmp_path / "free.bin"
    tf.write(p, s)
    with pytest.raises(ValueError, match=r"^velocity: the snapshot has no confining stress .* give velocity="):
        _shear(p)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing to check it against: used as given, quietly
        assert float(np.max(_shear(p, velocity=0.01).profile_vx)) == 0.01


def test_measured_shear_rates_of_a_known_field():
    """v_x = V clip((y - 0.04) / 0.08, 0, 1) over the top two layers (V in the band y > 0.16) and
    v_x = V (1 - (depth - 0.04) / 0.06) below them: the transverse rate is V / 0.08 m, the vertical
    one in the band V / 0.06 m."""
    s = lattice(n=(4, 16, 8))  # y in [0, 0.32], z in [0, 0.16]; the top at 0.16
    x = s["grains/x"]
    V = 2e-3
    top = x[:, 2] > 0.12
    v = np.zeros_like(x)
    v[top, 0] = V * np.clip((x[top, 1] - 0.04) / 0.08, 0.0, 1.0)
    depth = 0.16 - x[:, 2]
    below = ~top
    v[below, 0] = V * np.clip(1.0 - (depth[below] - 0.04) / 0.06, 0.0, 1.0)
    s["grains/velocity"] = v
    rates = inr.measured_shear_rates(s, top_depth=0.04, y_range=(0.16, 0.32), bin_width=0.02)
    assert rates["transverse"] == pytest.approx(V / 0.08, rel=1e-9)
    assert rates["vertical"] == pytest.approx(V / 0.06, rel=1e-9)


def test_inertia_report_over_snapshots():
    snaps = []
    for V in (1e-3, 2e-3, 3e-3):
        s = lattice(n=(4, 16, 8))
        x = s["grains/x"]
        v = np.zeros_like(x)
        v[:, 0] = V * np.clip((x[:, 1] - 0.04) / 0.08, 0.0, 1.0)
        s["grains/velocity"] = v
        s["walls/top/sigma0"] = np.float64(1e4)
        snaps.append(s)
    rep = inr.inertia_report(snaps, top_depth=0.04, y_range=(0.0, 0.32), bin_width=0.02)
    # the mean flow's rate is 2 mm/s / 0.08 m, its standard error over the snapshots' 1, 2, 3 mm/s / 0.08 m
    rate = np.array([1e-3, 2e-3, 3e-3]) / 0.08
    I = rate * 0.02 * math.sqrt(0.26)
    assert rep["transverse_shear_rate_1_s"] == pytest.approx([rate.mean(), rate.std(ddof=1) / math.sqrt(3)], rel=1e-9)
    assert rep["inertia_number"] == pytest.approx(I.mean(), rel=1e-9) and rep["inertia_number_from"] == "transverse"
    assert rep["inertia_number_err"] == pytest.approx(I.std(ddof=1) / math.sqrt(3), rel=1e-9)
    assert rep["inertia_number_max_snapshot"] == pytest.approx(I.max(), rel=1e-9)
    assert rep["snapshots"] == 3 and rep["confining_stress_Pa"] == 1e4 and rep["mean_diameter_m"] == 0.02
    assert rep["quasi_static"] is True  # 2.5e-4 < 1e-3
    fast = inr.inertia_report(snaps, top_depth=0.04, y_range=(0.0, 0.32), bin_width=0.02, p=1e2)  # 100 Pa
    assert fast["inertia_number"] == pytest.approx(10 * I.mean(), rel=1e-9) and fast["quasi_static"] is False
