"""Analysis of tillsim snapshots (``{section: array}`` dictionaries from ``tillsim.format.read``).

Grain profiles (with depth ``axis="z"`` or across ``axis="y"``):
    porosity_profile       exact solid volume of every sphere slice in each bin (periodic images included)
    velocity_profile       volume-weighted mean grain velocity per bin (grains binned by centre)
    shear_strain_rate_profile   d<v_x>/dz (or d<v_x>/dy) of the velocity profile
Bulk: bulk_porosity, layer_height, volumetric_strain (+ its rate), normal_stress (the top wall's
z-force over the area: the effective normal stress, the wall force comes from the grains only),
shear_stress (from the x-forces on the DRIVEN grains, or on the FIXED base), friction.
Fluid (when the snapshot has ``fluid/`` sections, docs/format.md): fluid_profile (porosity,
permeability, pressure, ... per cell layer), pressure_gradient, darcy_flux, relative_fluid_velocity
(q / phi), transmissivity and horizontal_discharge (per column), stability_ratio (seed eq. 6, per
grain) and mobilised_fraction.
Time series: velocity_ratio_map (grain v_x / V_sh by depth and time, the seed's Fig. 3),
onset_of_mobilisation (tillsim.mobilisation: cascades, onset with uncertainties, rattlers, G_c),
steady_trend (is a quantity steady, i.e. a critical state?).
Margin hydraulics (k(y, z), T(y), flux and their enhancement): tillsim.hydraulics; shear-zone
thickness from a fitted profile: tillsim.shear_zone.

Units are SI.  Depth is measured down from the top of the layer (the top wall when there is one).
"""

import math
from dataclasses import dataclass

import numpy as np

from . import format as _fmt
from . import mobilisation as _mob

__all__ = [
    "Profile", "grain_volume", "layer_bounds", "layer_height", "porosity_profile", "velocity_profile",
    "shear_strain_rate_profile", "bulk_porosity", "volumetric_strain", "volumetric_strain_rate", "normal_stress",
    "shear_stress", "friction", "has_fluid", "fluid_cell_centres", "pressure_gradient", "darcy_flux",
    "relative_fluid_velocity", "fluid_profile", "transmissivity", "horizontal_discharge", "stability_ratio",
    "mobilised_fraction", "free_grains", "velocity_ratio_map", "onset_of_mobilisation", "time_series",
    "interpolate_cells", "grain_map", "shear_zone_thickness", "mean_snapshot_quantity", "fluid_profile_yz",
    "SteadyTrend", "steady_trend", "kozeny_carman",
]

_AX = {"x": 0, "y": 1, "z": 2}


@dataclass
class Profile:
    """A binned profile: bin edges and centres along the axis, the value per bin (NaN where a
    grain-binned profile has no grains), the volume-weighted mean coordinate of the grains in each
    bin (``coord``, equal to ``centre`` for exact slicing) and the number of grains per bin."""
    axis: str
    edges: np.ndarray
    centre: np.ndarray
    value: np.ndarray
    coord: np.ndarray
    count: np.ndarray


def _axis(axis):
    if axis not in _AX:
        raise ValueError(f"axis must be 'x', 'y' or 'z', not {axis!r}")
    return _AX[axis]


def grain_volume(s):
    r = np.asarray(s["grains/radius"], dtype=float)
    return 4.0 / 3.0 * math.pi * r ** 3


def _periodic(s):
    p = s.get("domain/periodic")
    p = (1, 1) if p is None else [int(v) for v in p]
    return (bool(p[0]), bool(p[1]), False)


def layer_bounds(s):
    """(z_bottom, z_top) of the granular layer: the domain bottom and the top wall (when active),
    else the top of the highest grain."""
    z0 = float(s["domain/origin"][2])
    mode = int(s.get("walls/top/mode", 0))
    if mode:
        return z0, float(s["walls/top/z"])
    x, r = s["grains/x"], s["grains/radius"]
    return z0, float(np.max(x[:, 2] + r))


def layer_height(s):
    z0, z1 = layer_bounds(s)
    return z1 - z0


def _edges(s, a, bins, range_):
    if np.ndim(bins) == 1:
        e = np.asarray(bins, dtype=float)
        if len(e) < 2 or np.any(np.diff(e) <= 0):
            raise ValueError("bins must be an integer >= 1 or strictly increasing edges")
        return e
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or bins < 1:
        raise ValueError(f"bins must be an integer >= 1 or a sequence of edges, not {bins!r}")
    if range_ is None:
        if a == 2:
            range_ = layer_bounds(s)
        else:
            o, L = float(s["domain/origin"][a]), float(s["domain/length"][a])
            range_ = (o, o + L)
    lo, hi = float(range_[0]), float(range_[1])
    if not hi > lo:
        raise ValueError(f"range must satisfy min < max, not {range_!r}")
    return np.linspace(lo, hi, int(bins) + 1)


def _slab(c, r, a, b):
    """Volume of spheres (centres c, radii r) between the planes a < b (arrays broadcast)."""
    lo = np.clip(a - c, -r, r)
    hi = np.clip(b - c, -r, r)
    F = lambda u: math.pi * (r * r * u - u ** 3 / 3.0)  # noqa: E731
    return F(hi) - F(lo)


def _section_area(s, a):
    """Cross-section of a bin normal to axis a: the box (for y and x bins, over the layer height)."""
    L = np.asarray(s["domain/length"], dtype=float)
    H = layer_height(s)
    if a == 2:
        return L[0] * L[1]
    if a == 1:
        return L[0] * H
    return L[1] * H


def porosity_profile(s, axis="z", bins=20, range=None, mask=None):  # noqa: A002 (numpy's name)
    """Porosity per bin: 1 - (exact volume of the grain slices in the bin) / (bin volume).

    Across x or y the bin spans the layer height (layer_bounds).  Spheres crossing a periodic
    boundary count with their image.  mask: only these grains (boolean array)."""
    a = _axis(axis)
    e = _edges(s, a, bins, range)
    x = np.asarray(s["grains/x"], dtype=float)
    r = np.asarray(s["grains/radius"], dtype=float)
    if mask is not None:
        x, r = x[mask], r[mask]
    c = x[:, a]
    shifts = [0.0]
    if _periodic(s)[a]:
        L = float(s["domain/length"][a])
        shifts = [0.0, -L, L]
    vs = np.zeros(len(e) - 1)
    cnt = np.zeros(len(e) - 1, dtype=int)
    for sh in shifts:
        v = _slab(c[:, None] + sh, r[:, None], e[None, :-1], e[None, 1:])
        vs += v.sum(axis=0)
        cnt += (v > 1e-12 * r[:, None] ** 3).sum(axis=0)
    bin_vol = np.diff(e) * _section_area(s, a)
    centre = 0.5 * (e[:-1] + e[1:])
    return Profile(axis, e, centre, 1.0 - vs / bin_vol, centre.copy(), cnt)


def _binned_mean(s, a, e, values, mask):
    x = np.asarray(s["grains/x"], dtype=float)
    w = grain_volume(s)
    if mask is not None:
        x, w, values = x[mask], w[mask], values[mask]
    c = x[:, a]
    idx = np.digitize(c, e) - 1
    ok = (idx >= 0) & (idx < len(e) - 1)
    nb = len(e) - 1
    wsum = np.bincount(idx[ok], weights=w[ok], minlength=nb)
    cnt = np.bincount(idx[ok], minlength=nb)
    with np.errstate(invalid="ignore", divide="ignore"):
        coord = np.bincount(idx[ok], weights=(w * c)[ok], minlength=nb) / wsum
        if values.ndim == 1:
            val = np.bincount(idx[ok], weights=(w * values)[ok], minlength=nb) / wsum
        else:
            val = np.stack([np.bincount(idx[ok], weights=(w * values[:, k])[ok], minlength=nb) / wsum
                            for k in range(values.shape[1])], axis=1)
    coord[cnt == 0] = np.nan
    return coord, val, cnt


def _grain_mask(s, mask, y_range, z_range, exclude_flagged):
    n = len(s["grains/radius"])
    m = np.ones(n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).copy()
    x = s["grains/x"]
    if y_range is not None:
        m &= (x[:, 1] >= y_range[0]) & (x[:, 1] <= y_range[1])
    if z_range is not None:
        m &= (x[:, 2] >= z_range[0]) & (x[:, 2] <= z_range[1])
    if exclude_flagged and "grains/flags" in s:
        m &= np.asarray(s["grains/flags"]) == 0
    return m


def velocity_profile(s, axis="z", bins=20, range=None, component="x", mask=None, y_range=None,  # noqa: A002
                     z_range=None, exclude_flagged=False):
    """Volume-weighted mean grain velocity (component 'x', 'y', 'z' or None for all three) of the
    grains whose centre lies in each bin; y_range / z_range / mask select grains."""
    a = _axis(axis)
    e = _edges(s, a, bins, range)
    v = np.asarray(s["grains/velocity"], dtype=float)
    if component is not None:
        v = v[:, _axis(component)]
    m = _grain_mask(s, mask, y_range, z_range, exclude_flagged)
    coord, val, cnt = _binned_mean(s, a, e, v, m)
    return Profile(axis, e, 0.5 * (e[:-1] + e[1:]), val, coord, cnt)


def shear_strain_rate_profile(s, axis="z", bins=20, range=None, component="x", **kw):  # noqa: A002
    """d<v_component>/d(axis) per bin (1/s): the derivative of velocity_profile with respect to the
    grains' mean coordinate in each bin (exact for a linear velocity field).  NaN in empty bins."""
    p = velocity_profile(s, axis=axis, bins=bins, range=range, component=component, **kw)
    ok = np.isfinite(p.coord) & np.isfinite(p.value)
    out = np.full(len(p.value), np.nan)
    if ok.sum() >= 2:
        out[ok] = np.gradient(p.value[ok], p.coord[ok])
    return Profile(axis, p.edges, p.centre, out, p.coord, p.count)


def bulk_porosity(s):
    """1 - (total grain volume) / (L_x L_y H), H the layer height (layer_bounds)."""
    L = np.asarray(s["domain/length"], dtype=float)
    return 1.0 - float(np.sum(grain_volume(s))) / (L[0] * L[1] * layer_height(s))


def time_series(snapshots, fn):
    """(t, fn(snapshot)) over an iterable of snapshots (a tillsim.series.Series)."""
    ts, vs = [], []
    for s in snapshots:
        ts.append(float(s["time/t"]))
        vs.append(fn(s))
    return np.array(ts), np.array(vs)


def volumetric_strain(snapshots, reference=None):
    """(t, eps_v): (V - V_ref)/V_ref of the layer volume V = L_x L_y H; V_ref of the first
    snapshot, or of the snapshot `reference`."""
    t, H = time_series(snapshots, layer_height)
    if reference is not None:
        H0 = layer_height(reference)
    else:
        H0 = H[0] if len(H) else np.nan
    return t, (H - H0) / H0


def volumetric_strain_rate(snapshots=None, snapshot=None):
    """d eps_v/dt (1/s).  From a series: the time derivative of (V(t) - V_0)/V_0 (with its times);
    from one snapshot (snapshot=...): the top wall velocity over the layer height, vz/H."""
    if snapshot is not None:
        return float(snapshot.get("walls/top/vz", 0.0)) / layer_height(snapshot)
    t, H = time_series(snapshots, layer_height)
    if len(t) < 2:
        return t, np.zeros(len(t))
    return t, np.gradient(H, t) / H


def normal_stress(s):
    """Effective normal stress on the top wall (Pa): the grains' z-force on it over L_x L_y, positive
    in compression.  (The wall force comes from the grain contacts alone, so it is effective.)"""
    L = np.asarray(s["domain/length"], dtype=float)
    return abs(float(s.get("walls/top/force", 0.0))) / (L[0] * L[1])


def _contact_force(s):
    f = np.asarray(s["grains/force"], dtype=float)
    if "fluid/grain_force" in s and np.shape(s["fluid/grain_force"]) == f.shape:
        f = f - np.asarray(s["fluid/grain_force"], dtype=float)
    return f


def shear_stress(s, y_range=None, width=None, layer="driven"):
    """Shear stress (Pa) from the x-forces on a boundary layer of grains (fluid force removed), over
    the area L_x * width (default the width of y_range, else L_y).

    layer="driven": minus the sum over the DRIVEN grains (those with y in y_range, default all):
    what the imposed motion costs.  It includes the friction of the top wall on the driven grains
    (the wall does not move along x), about mu sigma_n when they slide along it.
    layer="fixed": plus the sum over the FIXED grains: the shear stress that reaches the base of the
    layer, free of the wall's friction (equal to the driven-layer value less the wall part once the
    free grains no longer accelerate on average).
    Summing a whole layer cancels the forces between its grains; width = the fast band's width gives
    the stress under that band when the slow part carries none."""
    flags = np.asarray(s["grains/flags"])
    if layer == "driven":
        m, sign = (flags & _fmt.FLAG_DRIVEN) != 0, -1.0
    elif layer == "fixed":
        m, sign = (flags & _fmt.FLAG_FIXED) != 0, 1.0
    else:
        raise ValueError(f"layer must be 'driven' or 'fixed', not {layer!r}")
    L = np.asarray(s["domain/length"], dtype=float)
    w = L[1]
    if y_range is not None:
        y = s["grains/x"][:, 1]
        m &= (y >= y_range[0]) & (y <= y_range[1])
        w = float(y_range[1]) - float(y_range[0])
    if width is not None:
        w = _positive_width(width)
    if not m.any():
        return 0.0
    return sign * float(np.sum(_contact_force(s)[m, 0])) / (L[0] * w)


def _positive_width(w):
    w = float(w)
    if not w > 0:
        raise ValueError(f"width must be > 0, not {w}")
    return w


def friction(s, y_range=None, width=None, layer="driven"):
    """Shear stress (shear_stress's arguments) over effective normal stress at the top (NaN without a
    wall load)."""
    n = normal_stress(s)
    return shear_stress(s, y_range, width, layer) / n if n > 0 else float("nan")


# ---- the pore-pressure grid --------------------------------------------------------------------
def has_fluid(s):
    return "fluid/enabled" in s and int(s["fluid/enabled"]) == 1 and "fluid/pressure" in s


def _need_fluid(s, what):
    if not has_fluid(s):
        raise ValueError(f"{what}: the snapshot has no pore-pressure grid (fluid/ sections)")


def _grid(s):
    nx, ny, nz = (int(v) for v in s["fluid/grid"])
    o = np.asarray(s["domain/origin"], dtype=float)
    L = np.asarray(s["domain/length"], dtype=float)
    return (nx, ny, nz), o, L / np.array([nx, ny, nz])


def fluid_cell_centres(s):
    """(x[nx], y[ny], z[nz]) cell-centre coordinates of the fluid grid."""
    _need_fluid(s, "fluid_cell_centres")
    (nx, ny, nz), o, h = _grid(s)
    return tuple(o[a] + (np.arange(n) + 0.5) * h[a] for a, n in enumerate((nx, ny, nz)))


def _diff(a, axis, h, periodic):
    """Centred difference along axis (array axis), one-sided at the edges when not periodic (the
    engine's cell_gradient)."""
    if periodic:
        return (np.roll(a, -1, axis=axis) - np.roll(a, 1, axis=axis)) / (2.0 * h)
    return np.gradient(a, h, axis=axis, edge_order=1)


def pressure_gradient(s, total=True):
    """grad p at the cell centres, shape [Z, Y, X, 3] (Pa/m); total=True adds the imposed gradient."""
    _need_fluid(s, "pressure_gradient")
    p = np.asarray(s["fluid/pressure"], dtype=float)
    _, _, h = _grid(s)
    per = _periodic(s)
    g = np.stack([_diff(p, 2, h[0], per[0]), _diff(p, 1, h[1], per[1]), _diff(p, 0, h[2], False)], axis=-1)
    if total and "fluid/gradient" in s:
        G = np.asarray(s["fluid/gradient"], dtype=float)
        g[..., 0] += G[0]
        g[..., 1] += G[1]
    return g


def kozeny_carman(phi, k_c, phi_min=0.1, phi_max=0.9):
    """k = k_c phi^3 / (1 - phi)^2 (m^2) of the porosity clamped to [phi_min, phi_max], as the engine
    computes it per fluid cell (docs/physics.md)."""
    phi = np.clip(np.asarray(phi, dtype=float), phi_min, phi_max)
    return float(k_c) * phi ** 3 / (1.0 - phi) ** 2


def _fluid_field(s, name):
    if name == "permeability" and "fluid/permeability" not in s and "fluid/porosity" in s:
        return kozeny_carman(s["fluid/porosity"], s.get("fluid/k_c", 1e-12), float(s.get("fluid/phi_min", 0.1)),
                             float(s.get("fluid/phi_max", 0.9)))
    key = "fluid/" + name
    if key not in s:
        raise ValueError(f"field: the snapshot has no section {key!r}")
    return np.asarray(s[key], dtype=float)


def darcy_flux(s):
    """q = -(k/eta) grad p_total at the cell centres, [Z, Y, X, 3] (m/s)."""
    _need_fluid(s, "darcy_flux")
    k = _fluid_field(s, "permeability")
    eta = float(s.get("fluid/eta", 1e-3))
    return -(k / eta)[..., None] * pressure_gradient(s, total=True)


def relative_fluid_velocity(s):
    """Fluid velocity relative to the grains, q / phi, [Z, Y, X, 3] (m/s)."""
    _need_fluid(s, "relative_fluid_velocity")
    return darcy_flux(s) / _fluid_field(s, "porosity")[..., None]


def _cell_mask_in_layer(s):
    _, _, zc = fluid_cell_centres(s)
    z0, z1 = layer_bounds(s)
    return (zc >= z0) & (zc <= z1)


def _cell_field(s, field, component):
    """A scalar cell field [Z, Y, X]: a fluid section, 'flux', 'relative_velocity' or an array;
    a vector field reduced to its component 'x'/'y'/'z' or its horizontal magnitude 'xy'."""
    if isinstance(field, str):
        f = {"flux": darcy_flux, "relative_velocity": relative_fluid_velocity}.get(field)
        f = f(s) if f else _fluid_field(s, field)
    else:
        f = np.asarray(field, dtype=float)
    if f.ndim == 4:
        if component == "xy":
            f = np.hypot(f[..., 0], f[..., 1])
        elif component in ("x", "y", "z"):
            f = f[..., _AX[component]]
        else:
            raise ValueError(f"component must be 'x', 'y', 'z' or 'xy' for a vector field, not {component!r}")
    return f


def fluid_profile(s, field="porosity", axis="z", component=None, layer_only=True):
    """Mean of a cell field over the two other axes: per cell layer along z, or per column row
    across y or x (then over the cells whose centre lies in the granular layer when layer_only).

    field: a fluid section name ('porosity', 'permeability', 'pressure', 'dphi_dt', 'velocity'),
    'flux' (Darcy flux), 'relative_velocity' (q/phi), or an array [Z, Y, X] / [Z, Y, X, 3];
    component 'x'/'y'/'z' (or 'xy': the horizontal magnitude) of a vector field.  Returns
    (cell-centre coordinates, values)."""
    _need_fluid(s, "fluid_profile")
    a = _axis(axis)
    f = _cell_field(s, field, component)
    centres = fluid_cell_centres(s)
    if a == 2:
        return centres[2], f.mean(axis=(1, 2))
    if layer_only:
        keep = _cell_mask_in_layer(s)
        if keep.any():
            f = f[keep]
    other = 2 if a == 1 else 1  # array axes [Z, Y, X]: y is 1, x is 2
    return centres[a], f.mean(axis=(0, other))


def transmissivity(s, layer_only=True):
    """Horizontal transmissivity per column, sum over cell layers of (k/eta) h_z, [Y, X] (m^2/(Pa s)):
    the horizontal discharge per unit width is -T grad_xy p."""
    _need_fluid(s, "transmissivity")
    k = _fluid_field(s, "permeability")
    eta = float(s.get("fluid/eta", 1e-3))
    _, _, h = _grid(s)
    w = (k / eta) * h[2]
    if layer_only:
        w = w * _cell_mask_in_layer(s)[:, None, None]
    return w.sum(axis=0)


def horizontal_discharge(s, layer_only=True):
    """Darcy flux integrated over depth per column, (Q_x, Q_y) each [Y, X] (m^2/s)."""
    q = darcy_flux(s)
    _, _, h = _grid(s)
    if layer_only:
        q = q * _cell_mask_in_layer(s)[:, None, None, None]
    Q = q.sum(axis=0) * h[2]
    return Q[..., 0], Q[..., 1]


def _interp_axis(x, o, h, n, periodic):
    u = (x - o) / h - 0.5
    if periodic:
        fl = np.floor(u)
        w = u - fl
        i0 = np.mod(fl.astype(int), n)
        return i0, np.mod(i0 + 1, n), w
    fl = np.floor(u)
    i0 = np.clip(fl.astype(int), 0, n - 1)
    i1 = np.clip(i0 + 1, 0, n - 1)
    w = np.where(u <= 0, 0.0, np.where(u >= n - 1, 0.0, u - fl))
    return i0, i1, w


def interpolate_cells(s, field, points):
    """Trilinear interpolation of a cell field [Z, Y, X] or [Z, Y, X, C] at points [N, 3] (the
    engine's grid-to-grain weights: periodic wrap on periodic axes, clamped at the other edges)."""
    (nx, ny, nz), o, h = _grid(s)
    per = _periodic(s)
    p = np.asarray(points, dtype=float)
    i0, i1, wx = _interp_axis(p[:, 0], o[0], h[0], nx, per[0])
    j0, j1, wy = _interp_axis(p[:, 1], o[1], h[1], ny, per[1])
    k0, k1, wz = _interp_axis(p[:, 2], o[2], h[2], nz, False)
    f = np.asarray(field, dtype=float)
    out = 0.0
    for c in range(8):
        ii, wi = (i1, wx) if c & 1 else (i0, 1 - wx)
        jj, wj = (j1, wy) if c & 2 else (j0, 1 - wy)
        kk, wk = (k1, wz) if c & 4 else (k0, 1 - wz)
        w = wi * wj * wk
        out = out + (w[:, None] * f[kk, jj, ii] if f.ndim == 4 else w * f[kk, jj, ii])
    return out


def stability_ratio(s):
    """Seed eq. 6 per grain: M_i = |grad_xy p_total| V_i / (mu f_z,i), f_z the vertical contact
    load sum_c |f_n,c . z| (section fluid/grain_load, written by the engine with each snapshot: mu
    f_z is the frictional resistance of the grain's contacts); files without it fall back to the
    net vertical contact force (the total force less the fluid force), which at rest is only the
    buoyant weight.  inf where f_z = 0 and the gradient is not.  Zeros without a pore-pressure grid."""
    n = len(s["grains/radius"])
    if not has_fluid(s):
        return np.zeros(n)
    g = interpolate_cells(s, pressure_gradient(s, total=False), s["grains/x"])
    G = np.asarray(s.get("fluid/gradient", np.zeros(2)), dtype=float)
    gxy = np.hypot(g[:, 0] + G[0], g[:, 1] + G[1])
    num = gxy * grain_volume(s)
    load = s.get("fluid/grain_load")
    fz = np.asarray(load, dtype=float) if load is not None and len(load) == n else np.abs(_contact_force(s)[:, 2])
    den = float(s["material/mu"]) * fz
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / den, np.where(num > 0, np.inf, 0.0))


def free_grains(s):
    """Mask of the grains neither FIXED nor DRIVEN."""
    return np.asarray(s["grains/flags"]) == 0


def mobilised_fraction(s, threshold=1.0, mask=None, min_contacts=2):
    """Fraction of the free (or mask), load-bearing grains with stability ratio > threshold (nan when
    there are none). Rattlers (mobilisation.load_bearing: no vertical load, fewer than min_contacts
    contacts) have an infinite ratio for any gradient and are left out: they move freely already."""
    m = free_grains(s) if mask is None else np.asarray(mask, dtype=bool)
    if not has_fluid(s):  # no pore pressure: nothing is mobilised by it
        return 0.0 if m.any() else float("nan")
    m = m & _mob.load_bearing(s, min_contacts)
    if not m.any():
        return float("nan")
    return float(np.mean(stability_ratio(s)[m] > threshold))


def velocity_ratio_map(snapshots, v_sh, y_range=None, bins=20, exclude_flagged=True):
    """Grain v_x / V_sh by depth and time (the seed's Fig. 3).

    Returns (t[n_t], depth[n_z] (bin centres, m below the top of the layer), ratio[n_z, n_t]);
    grains of y_range (default all), free grains only unless exclude_flagged=False.  Bins are
    fixed in depth below the top of the layer of each snapshot."""
    if not v_sh:
        raise ValueError("v_sh must be non-zero")
    ts, cols, depth = [], [], None
    for s in snapshots:
        z0, z1 = layer_bounds(s)
        if depth is None:
            H = z1 - z0
            de = np.linspace(0.0, H, int(bins) + 1)
            depth = 0.5 * (de[:-1] + de[1:])
        e = z1 - de[::-1]  # increasing z edges
        p = velocity_profile(s, axis="z", bins=e, y_range=y_range, exclude_flagged=exclude_flagged)
        cols.append(p.value[::-1] / v_sh)  # ordered by depth
        ts.append(float(s["time/t"]))
    if depth is None:
        raise ValueError("snapshots: none given")
    return np.array(ts), depth, np.array(cols).T


onset_of_mobilisation = _mob.onset_of_mobilisation  # the first lasting cascade (mobilisation.py)


def grain_map(s, quantity="vx", bins=(10, 10), y_range=None, z_range=None, exclude_flagged=False):
    """A (y, z) map averaged over x from the grains binned by centre: quantity 'vx'/'vy'/'vz'
    (volume-weighted mean velocity) or 'porosity' (1 - grain volume / bin volume).

    Returns (y edges, z edges, values[nz, ny]) (NaN where a velocity bin has no grains)."""
    ny, nz = bins
    o = np.asarray(s["domain/origin"], dtype=float)
    L = np.asarray(s["domain/length"], dtype=float)
    ye = np.linspace(*(y_range or (o[1], o[1] + L[1])), int(ny) + 1)
    ze = np.linspace(*(z_range or layer_bounds(s)), int(nz) + 1)
    x = np.asarray(s["grains/x"], dtype=float)
    V = grain_volume(s)
    m = np.ones(len(V), dtype=bool)
    if exclude_flagged and quantity != "porosity":
        m = free_grains(s)
    vol, _, _ = np.histogram2d(x[m, 2], x[m, 1], bins=(ze, ye), weights=V[m])
    if quantity == "porosity":
        return ye, ze, 1.0 - vol / (L[0] * np.diff(ze)[:, None] * np.diff(ye)[None, :])
    if quantity not in ("vx", "vy", "vz"):
        raise ValueError(f"quantity must be 'vx', 'vy', 'vz' or 'porosity', not {quantity!r}")
    v = np.asarray(s["grains/velocity"], dtype=float)[:, _AX[quantity[1]]]
    num, _, _ = np.histogram2d(x[m, 2], x[m, 1], bins=(ze, ye), weights=(V * v)[m])
    with np.errstate(invalid="ignore", divide="ignore"):
        return ye, ze, num / vol


def shear_zone_thickness(depth, ratio, level=0.1):
    """Depth (m below the top) where a v_x/V_sh profile ordered by depth first falls below level;
    the full depth when it never does."""
    r = np.asarray(ratio, dtype=float)
    d = np.asarray(depth, dtype=float)
    below = np.where(np.isfinite(r) & (r < level))[0]
    if not len(below):
        return float(d[-1])
    k = below[0]
    if k == 0:
        return float(d[0])
    # linear interpolation between the last bin above the level and the first below
    r0, r1 = r[k - 1], r[k]
    if not np.isfinite(r0) or r0 == r1:
        return float(d[k])
    return float(d[k - 1] + (r0 - level) / (r0 - r1) * (d[k] - d[k - 1]))


@dataclass
class SteadyTrend:
    """A least-squares line through a time series: ``change`` = slope x the series' time span (how
    much the line moves over the window), ``change_err`` its standard error (from the residuals),
    ``scatter`` the residuals' standard deviation, ``mean`` the series' mean.  ``steady`` when the
    change is within two standard errors of zero, i.e. no drift the fluctuations do not explain."""
    mean: float
    change: float
    change_err: float
    scatter: float

    @property
    def steady(self):
        return bool(abs(self.change) <= 2.0 * self.change_err)


def steady_trend(t, values):
    """Whether values(t) has stopped drifting (the critical state of a sheared packing: friction and
    porosity fluctuate about constant means).  Needs at least 3 points with distinct times."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(values, dtype=float)
    ok = np.isfinite(t) & np.isfinite(y)
    t, y = t[ok], y[ok]
    if t.size < 3 or np.ptp(t) <= 0:
        raise ValueError("steady_trend: needs at least 3 finite points at distinct times")
    tc = t - t.mean()
    slope = float(np.sum(tc * (y - y.mean())) / np.sum(tc * tc))
    res = y - y.mean() - slope * tc
    scatter = float(np.sqrt(np.sum(res * res) / (t.size - 2)))
    slope_err = scatter / math.sqrt(float(np.sum(tc * tc)))
    span = float(np.ptp(t))
    return SteadyTrend(mean=float(y.mean()), change=slope * span, change_err=slope_err * span, scatter=scatter)


def mean_snapshot_quantity(snapshots, fn):
    """Mean of fn(snapshot) (arrays of one shape) over snapshots, ignoring NaN."""
    vals = [np.asarray(fn(s), dtype=float) for s in snapshots]
    if not vals:
        raise ValueError("snapshots: none given")
    with np.errstate(invalid="ignore"):
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanmean(np.stack(vals), axis=0)


def fluid_profile_yz(s, field="porosity", component=None):
    """A cell field (as in fluid_profile) averaged over x: [Z, Y] on the fluid grid's cells."""
    _need_fluid(s, "fluid_profile_yz")
    f = _cell_field(s, field, component)
    return f.mean(axis=2)
