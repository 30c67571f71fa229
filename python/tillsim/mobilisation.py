"""Grain mobilisation under a horizontal pore-pressure gradient (the seed's second experiment).

    critical_gradient      G_c = mu (rho_s - rho_f) |g|: eq. 6 for a grain loaded by its own buoyant weight
    gradient_ratio         |G| / G_c
    load_bearing           grains with a vertical contact load and >= min_contacts contacts (no rattlers)
    mobilised_fraction     eq. 6 ratio > threshold among the free, load-bearing grains
    rattler_fraction       free grains that carry no load (left out of the fraction above)
    mobilisation_events    cascades in a v_x/V_sh (depth, time) map: connected regions beyond the threshold
    onset_of_mobilisation  the start of the first lasting event: time and depth, each with an uncertainty

A depth bin counts as mobilised when its v_x / V_sh exceeds ``threshold`` (1: faster than the imposed
shear, the seed's Fig. 3) AND, when a reference map is given (the run without a gradient), the largest
value that reference reached at that depth: what the shear alone does (grains next to the driven
layer move at about V_sh, with fluctuations above it) is not mobilisation by the gradient.
Units are SI.
"""
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["critical_gradient", "gradient_ratio", "load_bearing", "rattler_fraction", "MobilisationEvent",
           "mobilisation_threshold", "mobilisation_events", "event_counts", "Onset", "onset_of_mobilisation"]

RHO_F = 1000.0  # kg/m^3, fluid density when a snapshot has no fluid/rho_f


def critical_gradient(s):
    """G_c (Pa/m) = mu (rho_s - rho_f) |g|: eq. 6, mu f_z = |grad p| V, for a grain whose vertical
    load f_z is its own buoyant weight (rho_s - rho_f) |g| V (a grain of the top layer, no
    overburden). Below it such a grain is stable; deeper grains carry more load and need more."""
    mu = float(s["material/mu"])
    rho_s = float(s["material/rho_s"])
    rho_f = float(s.get("fluid/rho_f", RHO_F))
    g = float(np.linalg.norm(np.asarray(s.get("gravity", (0.0, 0.0, -9.81)), dtype=float)))
    gc = mu * (rho_s - rho_f) * g
    if not gc > 0:
        raise ValueError(f"critical_gradient: mu (rho_s - rho_f) |g| = {gc} is not > 0 (no gravity or a light solid)")
    return gc


def gradient_ratio(s, gradient=None):
    """|G| / G_c: the imposed horizontal gradient (fluid/gradient, or `gradient` Pa/m) over critical_gradient."""
    G = np.asarray(s.get("fluid/gradient", (0.0, 0.0)) if gradient is None else np.atleast_1d(gradient), dtype=float)
    return float(np.hypot(*G[:2]) if G.size >= 2 else abs(G[0])) / critical_gradient(s)


def load_bearing(s, min_contacts=2):
    """Mask of the grains that carry load: a vertical contact load > 0 (fluid/grain_load, else the net
    vertical contact force) and, when the snapshot has grains/n_contacts, at least min_contacts
    contacts. A rattler (fewer contacts, no load) has an infinite eq. 6 ratio for any gradient:
    it is free to move, not mobilised by the gradient."""
    from .analysis import _contact_force  # noqa: PLC0415 (analysis imports this module)
    n = len(s["grains/radius"])
    load = s.get("fluid/grain_load")
    fz = np.asarray(load, dtype=float) if load is not None and len(load) == n else np.abs(_contact_force(s)[:, 2])
    m = fz > 0
    nc = s.get("grains/n_contacts")
    if nc is not None and len(nc) == n:
        m &= np.asarray(nc) >= int(min_contacts)
    return m


def rattler_fraction(s, min_contacts=2):
    """Fraction of the free grains that are not load_bearing (nan without free grains)."""
    free = np.asarray(s["grains/flags"]) == 0
    if not free.any():
        return float("nan")
    return float(np.mean(~load_bearing(s, min_contacts)[free]))


@dataclass
class MobilisationEvent:
    """One cascade: a connected region of mobilised (depth bin, snapshot) cells of a v_x/V_sh map.
    start/end: times of its first and last snapshot (s); start_depth: excess-weighted mean depth of
    its cells at the start (m below the top), start_spread their weighted standard deviation (m); top/bottom: its shallowest and deepest bin centre (m);
    size: its number of cells; bins_max: the most bins it spans at one time; peak: its largest v/V_sh."""
    start: float
    end: float
    start_depth: float
    start_spread: float
    top: float
    bottom: float
    size: int
    snapshots: int
    bins_max: int
    peak: float


def mobilisation_threshold(depth, threshold=1.0, reference=None):
    """Per depth bin the v/V_sh a bin must exceed: max(threshold, the reference map's largest value at
    that depth). reference: (depth_ref, ratio_ref[n_z, n_t]) of the run without a gradient."""
    d = np.asarray(depth, dtype=float)
    thr = np.full(d.shape, float(threshold))
    if reference is not None:
        d_ref, r_ref = reference
        r_ref = np.asarray(r_ref, dtype=float)
        fin = np.isfinite(r_ref)
        top = np.where(fin.any(axis=1), np.max(np.where(fin, r_ref, -np.inf), axis=1), -np.inf)
        ok = np.isfinite(top)
        if ok.any():
            ref_at = np.interp(d, np.asarray(d_ref, dtype=float)[ok], top[ok])
            thr = np.maximum(thr, ref_at)
    return thr


def _components(hit):
    """Labels of the 4-connected components (depth and time neighbours) of a boolean [n_z, n_t] map."""
    lab = np.zeros(hit.shape, dtype=int)
    n = 0
    for z0, t0 in zip(*np.nonzero(hit)):
        if lab[z0, t0]:
            continue
        n += 1
        stack = [(z0, t0)]
        lab[z0, t0] = n
        while stack:
            z, t = stack.pop()
            for dz, dt in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                a, b = z + dz, t + dt
                if 0 <= a < hit.shape[0] and 0 <= b < hit.shape[1] and hit[a, b] and not lab[a, b]:
                    lab[a, b] = n
                    stack.append((a, b))
    return lab, n


def mobilisation_events(t, depth, ratio, threshold=1.0, reference=None):
    """The cascades of a v_x/V_sh map (velocity_ratio_map's t, depth, ratio[n_z, n_t]): connected
    regions of cells beyond mobilisation_threshold, in order of their start. A list of MobilisationEvent."""
    t = np.asarray(t, dtype=float)
    d = np.asarray(depth, dtype=float)
    r = np.asarray(ratio, dtype=float)
    thr = mobilisation_threshold(d, threshold, reference)[:, None]
    excess = np.nan_to_num(r - thr, nan=-np.inf)
    lab, n = _components(excess > 0)
    events = []
    for k in range(1, n + 1):
        zz, tt = np.nonzero(lab == k)
        c0 = tt.min()
        first = zz[tt == c0]
        w = excess[first, c0]
        mean = float(np.sum(w * d[first]) / np.sum(w))
        spread = float(math.sqrt(np.sum(w * (d[first] - mean) ** 2) / np.sum(w)))
        per_t = np.bincount(tt - c0)
        events.append(MobilisationEvent(
            start=float(t[c0]), end=float(t[tt.max()]), start_depth=mean, start_spread=spread,
            top=float(d[zz].min()), bottom=float(d[zz].max()), size=int(len(zz)),
            snapshots=int(tt.max() - c0 + 1), bins_max=int(per_t.max()), peak=float(np.max(r[zz, tt]))))
    events.sort(key=lambda e: (e.start, e.start_depth))
    return events


def event_counts(events, t):
    """Number of events started at or before each time of t (cascades counted over time)."""
    starts = np.sort([e.start for e in events])
    return np.searchsorted(starts, np.asarray(t, dtype=float), side="right")


@dataclass
class Onset:
    """Onset of mobilisation: time (s) of the first snapshot of the first event lasting >= min_snapshots,
    time_err (s) the interval since the snapshot before (the onset lies in (time - time_err, time]),
    depth (m below the top) the excess-weighted mean depth of its cells at that snapshot, depth_err (m)
    the larger of half a bin and their weighted spread; nan when nothing is mobilised."""
    time: float
    time_err: float
    depth: float
    depth_err: float

    def __iter__(self):  # t, depth = onset_of_mobilisation(...)
        return iter((self.time, self.depth))


def onset_of_mobilisation(t, depth, ratio, threshold=1.0, reference=None, min_snapshots=2):
    """The Onset of mobilisation in a v_x/V_sh map (arguments as mobilisation_events): the first event
    that lasts at least min_snapshots snapshots (one snapshot above the threshold is noise)."""
    nan = float("nan")
    t = np.asarray(t, dtype=float)
    d = np.asarray(depth, dtype=float)
    r = np.asarray(ratio, dtype=float)
    lasting = [e for e in mobilisation_events(t, d, r, threshold, reference) if e.snapshots >= int(min_snapshots)]
    if not lasting:
        return Onset(nan, nan, nan, nan)
    e = lasting[0]
    c = int(np.searchsorted(t, e.start))
    half_bin = 0.5 * float(np.median(np.diff(d))) if len(d) > 1 else nan
    t_err = float(t[c] - t[c - 1]) if c > 0 else nan
    return Onset(e.start, t_err, e.start_depth, max(half_bin, e.start_spread))
