"""tillsim.mobilisation and the pressure-gradient experiment's analysis on synthetic records with
known answers: no onset without a gradient, rattlers are not mobilised grains, the onset of a
cascade at intermediate depth with its uncertainty, the base stress under the fast band."""
import math
import pathlib
import sys

import numpy as np
import pytest

import tillsim.analysis as an
import tillsim.mobilisation as mob
from synthetic import lattice

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "experiments"))

V_SH = 1.114e-2
C = dict(Ly=0.16, y_d=0.04, fast_width=0.08, d=0.02, N=1000.0, rho_s=2600.0)  # lattice (4, 8, 10): 0.08 x 0.16 x 0.2 m


class Run(list):
    def last(self):
        return self[-1]


def _record(cascade, spikes, n_t=6, seepage_fx=0.0):
    """A 4 x 8 x 10 lattice over n_t snapshots (t = 0, 1, ...): top layer DRIVEN, bottom FIXED; free
    layers at v/V_sh = exp(-(depth - 0.03)/0.04) (1.0 just below the driven layer) with the spikes
    {t: ratio} there; with `cascade`, layers at 0.09 and 0.11 m depth at 1.5 from t = 3 on. All but
    every 5th free grain are rattlers (no load, no contacts); a small pressure gradient everywhere."""
    run = Run()
    for i in range(n_t):
        s = lattice(n=(4, 8, 10), fluid=(4, 8, 10), t=float(i))
        z = s["grains/x"][:, 2]
        layer = np.round(z / 0.02 - 0.5).astype(int)
        depth = 0.2 - z
        ratio = np.exp(-(depth - 0.03) / 0.04)
        ratio[layer == 8] = spikes.get(i, 1.0)
        if cascade and i >= 3:
            ratio[(layer == 5) | (layer == 4)] = 1.5
        s["grains/velocity"][:, 0] = ratio * V_SH
        s["grains/flags"][layer == 9] = 2
        s["grains/flags"][layer == 0] = 1
        s["grains/force"][layer == 0, 0] = seepage_fx
        s["walls/top/force"] = np.float64(-1000.0 * 0.08 * 0.16)
        s["profile/y"], s["profile/vx"] = np.array([0.035, 0.045, 0.115, 0.125]), np.array([0.0, V_SH, V_SH, 0.0])
        xc, yc, zc = an.fluid_cell_centres(s)
        Z, Y, X = np.meshgrid(zc, yc, xc, indexing="ij")
        s["fluid/pressure"] = 0.01 * np.sin(2 * np.pi * X / 0.08)
        free = np.nonzero(s["grains/flags"] == 0)[0]
        load = np.zeros(len(z))
        nc = np.zeros(len(z), dtype=np.uint32)
        load[free[::5]], nc[free[::5]] = 1.0, 6
        load[s["grains/flags"] != 0], nc[s["grains/flags"] != 0] = 1.0, 6
        s["fluid/grain_load"] = load
        s["grains/n_contacts"] = nc
        run.append(s)
    return run


def _map(run):
    return an.velocity_ratio_map(run, V_SH, bins=10)


def test_rattlers_are_not_mobilised_grains():
    s = _record(False, {})[0]
    free = s["grains/flags"] == 0
    assert np.isinf(an.stability_ratio(s)[free & (s["fluid/grain_load"] == 0)]).all()
    assert an.mobilised_fraction(s) == 0.0  # the old count: 0.8, every rattler "mobilised" at zero gradient
    assert mob.rattler_fraction(s) == pytest.approx(1 - 52 / 256)  # every 5th of the 256 free grains loaded
    # a loaded grain beyond eq. 6 still counts
    s["fluid/gradient"] = np.array([-1e6, 0.0])
    assert an.mobilised_fraction(s) == 1.0


def test_no_onset_without_a_gradient():
    t, depth, r = _map(_record(False, {1: 1.15, 4: 1.12}))
    assert math.isnan(an.onset_of_mobilisation(t, depth, r, 1.0, (depth, r)).time)
    # a fluctuation above V_sh next to the driven layer, one snapshot long: noise, not an onset
    on = an.onset_of_mobilisation(t, depth, r, 1.0)
    assert math.isnan(on.time) and math.isnan(on.depth)
    assert len(mob.mobilisation_events(t, depth, r, 1.0)) == 2


def test_onset_of_a_cascade_at_intermediate_depth_with_its_uncertainty():
    t0, d0, r0 = _map(_record(False, {1: 1.15}))
    t, depth, r = _map(_record(True, {1: 1.15, 2: 1.2}))
    on = an.onset_of_mobilisation(t, depth, r, 1.0, (d0, r0))
    assert on.time == 3.0 and on.time_err == 1.0
    assert on.depth == pytest.approx(0.10) and on.depth_err == pytest.approx(0.01)
    ev = mob.mobilisation_events(t, depth, r, 1.0, (d0, r0))
    assert [(e.start, e.size, e.snapshots) for e in ev] == [(2.0, 1, 1), (3.0, 6, 3)]
    assert ev[1].top == pytest.approx(0.09) and ev[1].bottom == pytest.approx(0.11) and ev[1].bins_max == 2
    np.testing.assert_array_equal(mob.event_counts(ev, t), [0, 0, 1, 2, 2, 2])


def test_critical_gradient_is_eq6_for_the_buoyant_weight():
    s = lattice()
    assert mob.critical_gradient(s) == pytest.approx(0.5 * 1600.0 * 9.81)
    s["fluid/gradient"] = np.array([-0.5 * 0.5 * 1600.0 * 9.81, 0.0])
    assert mob.gradient_ratio(s) == pytest.approx(0.5)
    s["gravity"] = np.zeros(3)
    with pytest.raises(ValueError, match="^critical_gradient"):
        mob.critical_gradient(s)


def test_pressure_gradient_analysis_rows():
    import pressure_gradient
    fx = 0.02  # N per FIXED grain: the seepage drag of the columns above it, the same across all y
    runs = {0.0: _record(False, {1: 1.15}, seepage_fx=fx), 3924.0: _record(True, {1: 1.15, 2: 1.2}, seepage_fx=fx)}
    rows = pressure_gradient.analyse(C, runs)
    r0, r1 = rows
    assert math.isnan(r0["onset_time_s"]) and r0["events"] == 0
    assert r0["mobilised_fraction_last"] == 0.0 and r0["rattler_fraction_last"] == pytest.approx(1 - 52 / 256)
    assert r1["onset_time_s"] == 3.0 and r1["onset_time_err_s"] == 1.0
    assert r1["onset_depth_m"] == pytest.approx(0.10) and r1["onset_depth_err_m"] == pytest.approx(0.01)
    assert r1["gradient_over_critical"] == pytest.approx(0.5) and r0["gradient_over_critical"] == 0.0
    # the inertia number of the mean flow, from the record's V_sh (its profile table) and N = 1 kPa
    assert r1["shear_velocity_m_s"] == V_SH and r1["inertia"]["confining_stress_Pa"] == 1000.0
    assert r1["inertia_number"] > 0 and r1["inertia"]["inertia_number_estimate"] == pytest.approx(
        V_SH / 0.01 * 0.02 * math.sqrt(2600.0 / 1000.0))
    # base stress: 32 FIXED grains x fx over the whole base = the stress under the fast band too
    assert r1["friction_base_last"] == pytest.approx(32 * fx / (0.08 * 0.16) / 1000.0)
