"""Permeability, transmissivity and water flux across a shear margin (the seed's Fig. 2, right).

    permeability_yz    k(y, z) on the fluid grid (Kozeny-Carman of the clamped porosity, as the engine)
    transmissivity_y   T(y) = integral of k dz / eta over the granular layer (m^2 / (Pa s))
    margin_flux        Darcy flux q_x(y, z) = k G / eta and discharge Q(y) = T G (m^2/s) under a gradient G along x
    solved_discharge_y Q_x(y) (m^2/s) of the pressure solution: the imposed gradient and the solved excess
                       pressure's (dilation, compaction), mean over x
    Enhancement, margin_enhancement
                       a profile next to the velocity discontinuities over its far field and over the
                       start of shearing, mean and standard error over snapshots

Flow along x (along the margin) crosses the cells of an x row in series, so k(y, z) is the
harmonic mean over x; the layers of a column carry it in parallel, so T(y) sums k h_z over z.
Units are SI.
"""
import math
from dataclasses import dataclass

import numpy as np

from . import analysis as an

__all__ = ["permeability_yz", "transmissivity_y", "margin_flux", "solved_discharge_y", "Enhancement",
           "margin_enhancement"]


def _harmonic_mean(a, axis):
    a = np.asarray(a, dtype=float)
    return a.shape[axis] / np.sum(1.0 / a, axis=axis)


def permeability_yz(s):
    """k(y, z), [Z, Y] (m^2): the harmonic mean over x of the cells' permeability (the section
    fluid/permeability, else Kozeny-Carman of fluid/porosity clamped to [phi_min, phi_max])."""
    an._need_fluid(s, "permeability_yz")
    return _harmonic_mean(an._fluid_field(s, "permeability"), axis=2)


def transmissivity_y(s):
    """T(y) = sum over the cell layers inside the granular layer of k(y, z) h_z / eta, [Y] (m^2/(Pa s)):
    the discharge per unit width along x is Q = -T dp/dx."""
    k = permeability_yz(s)
    eta = float(s.get("fluid/eta", 1e-3))
    _, _, h = an._grid(s)
    inside = an._cell_mask_in_layer(s)
    return np.sum(k[inside], axis=0) * h[2] / eta


def margin_flux(s, gradient=None):
    """(q_x [Z, Y] m/s, Q [Y] m^2/s): the Darcy flux and its depth integral under the gradient |G|
    along x (Pa/m; default the snapshot's imposed |fluid/gradient|), q = k |G| / eta, Q = T |G|."""
    G = float(np.hypot(*np.asarray(s.get("fluid/gradient", (0.0, 0.0)), dtype=float)[:2])) if gradient is None \
        else abs(float(gradient))
    eta = float(s.get("fluid/eta", 1e-3))
    return permeability_yz(s) * G / eta, transmissivity_y(s) * G


def solved_discharge_y(s):
    """Q_x(y), [Y] (m^2/s): the depth-integrated Darcy flux along x of the snapshot's pressure field
    (analysis.horizontal_discharge: -k/eta d(p + G x)/dx over the granular layer), mean over x."""
    Qx, _ = an.horizontal_discharge(s)
    return Qx.mean(axis=1)


@dataclass
class Enhancement:
    """A profile next to the discontinuities over its far field (far, far_err: mean and standard error
    of the per-snapshot ratios) and over the start of shearing (start, start_err; nan without a
    start profile); n the number of snapshots; near and far_field: the mean values themselves over the
    snapshots, near_err and far_field_err their standard errors."""
    far: float
    far_err: float
    start: float
    start_err: float
    n: int
    near: float
    far_field: float
    near_err: float
    far_field_err: float


def _mean_err(x):
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if not len(x):
        return float("nan"), float("nan")
    err = float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else float("nan")
    return float(np.mean(x)), err


def margin_enhancement(y, profiles, y_disc, half_width, far_distance=None, start=None):
    """Enhancement of profiles [n_snapshots, n_y] (or one profile [n_y]) at y next to the
    discontinuities y_disc (a number or a list): the mean over the bins within half_width of any of
    them, over the mean of the bins at least far_distance (default 3 half_width) from all of them,
    per snapshot; and over the same near-bin mean of the profile `start` (the start of shearing).
    Mean and standard error over the snapshots (successive snapshots of one run are correlated: the
    error is a lower bound)."""
    y = np.asarray(y, dtype=float)
    P = np.atleast_2d(np.asarray(profiles, dtype=float))
    dist = np.min(np.abs(y[:, None] - np.atleast_1d(np.asarray(y_disc, dtype=float))[None, :]), axis=1)
    near = dist <= float(half_width)
    far = dist >= (3.0 * float(half_width) if far_distance is None else float(far_distance))
    if not near.any() or not far.any():
        raise ValueError(f"margin_enhancement: no bins {'near' if not near.any() else 'far from'} the "
                         f"discontinuities {y_disc} (half_width {half_width}, y {y.min()}..{y.max()})")
    pn, pf = P[:, near].mean(axis=1), P[:, far].mean(axis=1)
    ratio_far, err_far = _mean_err(pn / pf)
    ratio_start, err_start = float("nan"), float("nan")
    if start is not None:
        ratio_start, err_start = _mean_err(pn / float(np.mean(np.asarray(start, dtype=float)[near])))
    (near_mean, near_err), (far_mean, far_err) = _mean_err(pn), _mean_err(pf)
    return Enhancement(ratio_far, err_far, ratio_start, err_start, int(P.shape[0]), near_mean, far_mean, near_err,
                       far_err)
