"""Shear-zone thickness from a fitted velocity profile, without a cut-off.

    fit_profile          least-squares fit of v/V_sh(depth) to an exponential, erf or tanh profile:
                         its width (decay length) and standard error
    thickness_over_snapshots
                         the width fitted to each snapshot's profile: mean and standard error
    cutoff_thickness     depth where the profile falls below 2 / 5 / 10 % (analysis.shear_zone_thickness)

Models (d: depth below the top, m):
    exponential  A exp(-d / w)                   w: the e-folding (decay) length
    erf          A/2 erfc((d - d0) / w)          w: the half-width of the transition at d0
    tanh         A/2 (1 - tanh((d - d0) / w))

The cut-off depths hinge on the level (a 2 % depth is ln 5 decay lengths deeper than a 10 % one for
an exponential); the fitted width does not.  Units are SI.
"""
import math
from dataclasses import dataclass

import numpy as np

from . import analysis as an

__all__ = ["ProfileFit", "fit_profile", "thickness_over_snapshots", "cutoff_thickness", "MODELS"]

_erfc = np.vectorize(math.erfc)

MODELS = {
    "exponential": lambda d, A, w: A * np.exp(-d / w),
    "erf": lambda d, A, d0, w: 0.5 * A * _erfc((d - d0) / w),
    "tanh": lambda d, A, d0, w: 0.5 * A * (1.0 - np.tanh((d - d0) / w)),
}


@dataclass
class ProfileFit:
    """model, width (m) and its standard error, all parameters (A, [d0,] w) with their standard
    errors (from the residuals and the Jacobian of the fit), rms residual."""
    model: str
    width: float
    width_err: float
    params: np.ndarray
    params_err: np.ndarray
    rms: float


def _start(model, d, r):
    A = float(np.max(r))
    half = d[np.argmin(np.abs(r - 0.5 * A))]
    w = max(float(np.ptp(d)) / 4.0, 1e-12)
    if model == "exponential":
        pos = r > 0.05 * A
        if pos.sum() >= 2:
            slope = np.polyfit(d[pos], np.log(r[pos]), 1)[0]
            if slope < 0:
                w = -1.0 / slope
        return np.array([A, w])
    return np.array([A, float(half), w])


def _jacobian(f, d, p):
    J = np.empty((len(d), len(p)))
    for k in range(len(p)):
        dp = 1e-7 * max(abs(p[k]), 1e-9)
        a, b = p.copy(), p.copy()
        a[k] += dp
        b[k] -= dp
        J[:, k] = (f(d, *a) - f(d, *b)) / (2 * dp)
    return J


def fit_profile(depth, ratio, model="exponential", iterations=200):
    """Least-squares (Levenberg-Marquardt) fit of a v/V_sh profile ordered by depth (NaN bins left out)
    to MODELS[model]; needs more finite bins than parameters. Returns a ProfileFit."""
    if model not in MODELS:
        raise ValueError(f"model must be one of {sorted(MODELS)}, not {model!r}")
    d = np.asarray(depth, dtype=float)
    r = np.asarray(ratio, dtype=float)
    ok = np.isfinite(d) & np.isfinite(r)
    d, r = d[ok], r[ok]
    f = MODELS[model]
    p = _start(model, d, r)
    if len(d) <= len(p):
        raise ValueError(f"fit_profile: {len(d)} finite bins for {len(p)} parameters of the {model} model")
    lam = 1e-3
    cost = float(np.sum((f(d, *p) - r) ** 2))
    for _ in range(iterations):
        J = _jacobian(f, d, p)
        g = J.T @ (r - f(d, *p))
        A = J.T @ J
        step = np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-30), g)
        trial = p + step
        if model != "exponential":
            trial[-1] = abs(trial[-1])
        c = float(np.sum((f(d, *trial) - r) ** 2))
        if c < cost:
            done = cost - c <= 1e-15 * max(cost, 1e-300)
            p, cost, lam = trial, c, lam * 0.3
            if done:
                break
        else:
            lam *= 10.0
            if lam > 1e12:
                break
    J = _jacobian(f, d, p)
    dof = len(d) - len(p)
    s2 = cost / dof
    cov = s2 * np.linalg.pinv(J.T @ J)
    err = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return ProfileFit(model, float(abs(p[-1])), float(err[-1]), p, err, math.sqrt(cost / len(d)))


def thickness_over_snapshots(depth, ratio_map, model="exponential"):
    """(mean width, standard error over snapshots, widths): the width fitted to each column of a
    ratio map [n_z, n_t] (velocity_ratio_map), each snapshot one sample."""
    widths = np.array([fit_profile(depth, ratio_map[:, k], model).width for k in range(np.shape(ratio_map)[1])])
    n = len(widths)
    err = float(np.std(widths, ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
    return float(np.mean(widths)), err, widths


def cutoff_thickness(depth, ratio, levels=(0.02, 0.05, 0.10)):
    """{level: depth where the profile first falls below it} (analysis.shear_zone_thickness)."""
    return {float(lv): an.shear_zone_thickness(depth, ratio, lv) for lv in levels}
