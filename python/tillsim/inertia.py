"""The inertia number of a sheared granular layer, I = gamma_dot d sqrt(rho_s / p).

    inertia_number          I of a shear rate gamma_dot (1/s), grain diameter d (m), density rho_s
                            (kg/m^3) and confining normal stress p (Pa)
    profile_gradient        the steepest |du/dy| (1/m) of a piecewise-linear v_x(y) shape u
    quasi_static_velocity   the shear velocity that gives I = INERTIA_TARGET for a profile
    check_velocity          I of a chosen velocity, with an InertiaWarning when I >= INERTIA_MAX
    measured_shear_rates    a snapshot's largest |dv_x/dy| (transverse, near the velocity ramp, in the
                            top layer) and |dv_x/dz| (vertical, in a band) from binned grain velocities
    inertia_report          I of the mean flow over snapshots with its standard error, and the rates
                            behind it

I is the ratio of the time a grain takes to rearrange under p, d sqrt(rho_s / p), to the time of
shear, 1 / gamma_dot.  Below about 1e-3 dense granular flow is quasi-static (its friction does not
depend on the rate; GDR MiDi, Eur. Phys. J. E 14, 341, 2004): the regime of till beneath ice, which
slides at metres per day.  A faster shear adds a rate-dependent (inertial) friction that till does
not have.  Units are SI.
"""
import math
import warnings

import numpy as np

from . import analysis as an

__all__ = ["INERTIA_MAX", "INERTIA_TARGET", "InertiaWarning", "inertia_number", "profile_gradient",
           "estimated_shear_rate", "quasi_static_velocity", "check_velocity", "confining_stress",
           "measured_shear_rates", "inertia_report"]

INERTIA_MAX = 1e-3  # the quasi-static bound
# What tillsim.stages.shear chooses: a factor of two below the bound, because the measured rate
# next to a ramp can exceed the prescribed profile's gradient (the free grains there shear too).
INERTIA_TARGET = 0.5 * INERTIA_MAX


class InertiaWarning(UserWarning):
    """A shear velocity whose inertia number is at or above INERTIA_MAX (not quasi-static)."""


def inertia_number(shear_rate, d, rho_s, p):
    """I = shear_rate d sqrt(rho_s / p): shear rate (1/s), mean grain diameter d (m), grain density
    rho_s (kg/m^3), confining normal stress p (Pa, > 0)."""
    if not float(p) > 0:
        raise ValueError(f"p: the confining normal stress must be > 0 Pa, not {p}")
    return float(shear_rate) * float(d) * math.sqrt(float(rho_s) / float(p))


def profile_gradient(y, u):
    """The steepest |du/dy| over the segments of a piecewise-linear profile (y_k, u_k) (units of u per
    m); 0 for a profile of one point (uniform)."""
    y = np.asarray(y, dtype=float)
    u = np.asarray(u, dtype=float)
    if len(y) < 2:
        return 0.0
    return float(np.max(np.abs(np.diff(u) / np.diff(y))))


def estimated_shear_rate(velocity, gradient, free_height):
    """The largest shear rate (1/s) a stage imposes: velocity (m/s) times the profile's steepest
    gradient (1/m; the transverse shear at the velocity ramp) or over the free height (m) between
    the FIXED base and the DRIVEN layer (the mean vertical shear), whichever is larger."""
    return abs(float(velocity)) * max(float(gradient), 1.0 / float(free_height))


def quasi_static_velocity(gradient, free_height, d, rho_s, p, target=INERTIA_TARGET):
    """The velocity (m/s) whose estimated_shear_rate gives I = target."""
    return float(target) / inertia_number(estimated_shear_rate(1.0, gradient, free_height), d, rho_s, p)


def check_velocity(velocity, gradient, free_height, d, rho_s, p, who="shear"):
    """I of a chosen velocity (estimated_shear_rate); an InertiaWarning (one line, naming `who` and
    the fix) when I >= INERTIA_MAX.  Returns I."""
    inertia = inertia_number(estimated_shear_rate(velocity, gradient, free_height), d, rho_s, p)
    if inertia >= INERTIA_MAX:
        quiet = quasi_static_velocity(gradient, free_height, d, rho_s, p)
        warnings.warn(f"{who}: velocity = {velocity:g} m/s gives an inertia number I = {inertia:.3g} >= 1e-3 near "
                      f"the velocity ramp (not quasi-static: rate-dependent friction); leave velocity out for "
                      f"{quiet:.3g} m/s (I = {INERTIA_TARGET:g})", InertiaWarning, stacklevel=3)
    return inertia


def confining_stress(s):
    """The confining normal stress of a snapshot (Pa): the stress-controlled wall's sigma0, else the
    grains' force on the top wall over the area (analysis.normal_stress)."""
    if int(s.get("walls/top/mode", 0)) == 2 and float(s.get("walls/top/sigma0", 0.0)) > 0:
        return float(s["walls/top/sigma0"])
    return an.normal_stress(s)


def _rate_profiles(s, top_depth, y_range, bin_width):
    """The binned |dv_x/dy| (top layer) and |dv_x/dz| (grains of y_range) profiles of a snapshot."""
    z0, z1 = an.layer_bounds(s)
    o, L = float(s["domain/origin"][1]), float(s["domain/length"][1])
    y_edges = np.linspace(o, o + L, max(3, int(round(L / bin_width))) + 1)
    transverse = an.shear_strain_rate_profile(s, axis="y", bins=y_edges, z_range=(z1 - top_depth, z1)).value
    nz = max(3, int((z1 - z0) / bin_width))
    z_edges = z1 - bin_width * np.arange(nz, -1, -1)  # whole bins down from the top
    vertical = an.shear_strain_rate_profile(s, axis="z", bins=z_edges, y_range=y_range).value
    return dict(transverse=np.abs(transverse), vertical=np.abs(vertical[::-1]))  # (vertical: by depth)


def _nanmax(a):
    a = np.asarray(a, dtype=float)
    return float(np.nanmax(a)) if np.isfinite(a).any() else float("nan")


def measured_shear_rates(s, top_depth, y_range, bin_width):
    """The largest shear rates (1/s) of a snapshot's grain velocities (all grains, driven and fixed
    included), from volume-weighted v_x profiles in bins of bin_width (m; about a grain diameter):
    'transverse' |dv_x/dy| across the box over the grains within top_depth (m) of the top (the
    velocity ramp), 'vertical' |dv_x/dz| over the depth of the layer for the grains of y_range
    (m; e.g. the fast band)."""
    return {k: _nanmax(v) for k, v in _rate_profiles(s, top_depth, y_range, bin_width).items()}


def _mean_err(x):
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if not len(x):
        return float("nan"), float("nan")
    return float(np.mean(x)), float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else float("nan")


def _steepest_mean(profiles):
    """The largest value of the mean of rate profiles over snapshots, and its standard error from
    the snapshots' values in that bin."""
    P = np.array(profiles, dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # (bins empty in every snapshot stay NaN)
        mean = np.nanmean(P, axis=0)
    if not np.isfinite(mean).any():
        return float("nan"), float("nan")
    k = int(np.nanargmax(mean))
    return _mean_err(P[:, k])


def inertia_report(snapshots, top_depth, y_range, bin_width, p=None):
    """The inertia number of the mean flow over snapshots: per snapshot the binned shear-rate profiles
    of measured_shear_rates, their mean over the snapshots, the steepest bin of each and its
    standard error over the snapshots (a lower bound: successive snapshots are correlated); I of
    the larger rate with d = twice the mean radius, rho_s of the material and p (Pa; default
    confining_stress of the first snapshot).  Beside it the largest I of a single snapshot (the
    fluctuations on top of the mean flow).  quasi_static: I < INERTIA_MAX.  A dict for a run's
    summary."""
    snaps = list(snapshots)
    if not snaps:
        raise ValueError("snapshots: none given")
    first = snaps[0]
    d = 2.0 * float(np.mean(first["grains/radius"]))
    rho_s = float(first["material/rho_s"])
    p = confining_stress(first) if p is None else float(p)
    profiles = [_rate_profiles(s, top_depth, y_range, bin_width) for s in snaps]
    out = dict(snapshots=len(snaps), confining_stress_Pa=p, mean_diameter_m=d, rho_s=rho_s)
    rates = {}
    for k in ("transverse", "vertical"):
        rates[k] = _steepest_mean([pr[k] for pr in profiles])
        out[f"{k}_shear_rate_1_s"] = list(rates[k])
        out[f"inertia_number_{k}"] = inertia_number(rates[k][0], d, rho_s, p) if math.isfinite(rates[k][0]) \
            else float("nan")
    key = max(rates, key=lambda k: rates[k][0] if math.isfinite(rates[k][0]) else -1.0)
    rate, err = rates[key]
    out.update(inertia_number=inertia_number(rate, d, rho_s, p), inertia_number_err=inertia_number(err, d, rho_s, p)
               if math.isfinite(err) else float("nan"), inertia_number_from=key)
    per = [inertia_number(np.nanmax([_nanmax(pr["transverse"]), _nanmax(pr["vertical"])]), d, rho_s, p)
           for pr in profiles]
    out["inertia_number_max_snapshot"] = float(np.nanmax(per))
    out["quasi_static"] = bool(out["inertia_number"] < INERTIA_MAX)
    return out
