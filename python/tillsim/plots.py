"""Plots of tillsim runs (matplotlib with the Agg backend, no LaTeX; PNG and PDF).

    from tillsim import plots
    plots.fig2_shear_margin(snapshots, v_sh=1.114e-2, path="figures/fig2")    # fig2.png, fig2.pdf
    plots.fig3_velocity_ratio({dpdx: series, ...}, v_sh, y_range, path="figures/fig3")
    plots.stress_strain(series, v_sh, y_range, path="figures/stress_strain")
    plots.porosity_time({"consolidation": s1, "shear": s2}, path="figures/porosity_time")
    plots.run_log(read_log("output/shear.log.tsv"), path="figures/shear_log")   # the run log

Each function returns the list of files written (``path`` + ".png" and ".pdf").
"""

import os
import warnings

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import analysis as an  # noqa: E402

__all__ = ["save", "gradient_label", "fig2_shear_margin", "fig3_velocity_ratio", "stress_strain", "porosity_time",
           "profiles_with_depth", "run_log"]

plt.rcParams.update({"text.usetex": False, "font.size": 9, "figure.dpi": 110})


def _nanmean(a, axis=None):
    """np.nanmean without the warning for all-NaN slices (empty bins): they stay NaN."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(a, axis=axis)


FORMATS = ("png", "pdf")  # what every plot function writes


def save(fig, path, formats=None):
    """Save fig as path.png and path.pdf (or the given formats, default FORMATS; folders created);
    closes it; returns the paths."""
    formats = FORMATS if formats is None else formats
    path = os.fspath(path)
    base = path[:-4] if path.endswith((".png", ".pdf")) else path
    d = os.path.dirname(base)
    if d:
        os.makedirs(d, exist_ok=True)
    out = []
    for f in formats:
        p = f"{base}.{f}"
        fig.savefig(p, bbox_inches="tight")
        out.append(p)
    plt.close(fig)
    return out


def _depth_extent(s):
    z0, z1 = an.layer_bounds(s)
    return z0, z1


def fig2_shear_margin(snapshots, v_sh, path, bins=(16, 12), y_discontinuity=None):
    """The seed's Fig. 2 analogue, averaged over the given (critical-state) snapshots and over x:
    maps in the (y, z) plane of grain velocity v_x / V_sh, porosity, and the fluid velocity
    relative to the grains (|q/phi| horizontal; from the fluid grid when there is one), with the
    profiles across y below them.  y_discontinuity: y of the imposed discontinuities (a number or
    a list), drawn as dashed lines."""
    snaps = list(snapshots)
    if not snaps:
        raise ValueError("snapshots: none given")
    s0 = snaps[-1]
    zr = _depth_extent(s0)
    fluid = an.has_fluid(s0)
    vx = an.mean_snapshot_quantity(snaps, lambda s: an.grain_map(s, "vx", bins, z_range=zr)[2]) / v_sh
    ye, ze, _ = an.grain_map(s0, "vx", bins, z_range=zr)
    # porosity from the grains (finer than the fluid grid); its profile across y from exact slicing
    phi = an.mean_snapshot_quantity(snaps, lambda s: an.grain_map(s, "porosity", bins, z_range=zr)[2])
    phi_y = an.mean_snapshot_quantity(snaps, lambda s: an.porosity_profile(s, "y", bins=bins[0]).value)
    rel = None
    if fluid:
        xc, yc, zc = an.fluid_cell_centres(s0)
        rel = an.mean_snapshot_quantity(snaps, lambda s: an.fluid_profile_yz(s, "relative_velocity", component="xy"))
        h = np.diff(yc[:2])[0] if len(yc) > 1 else 1.0
        hz = np.diff(zc[:2])[0] if len(zc) > 1 else 1.0
        fy = np.concatenate([yc - h / 2, [yc[-1] + h / 2]])
        fz = np.concatenate([zc - hz / 2, [zc[-1] + hz / 2]])
        in_layer = (zc >= zr[0]) & (zc <= zr[1])
        rel_y = _nanmean(rel[in_layer] if in_layer.any() else rel, axis=0)
    fig, ax = plt.subplots(2, 3, figsize=(11, 6), gridspec_kw={"height_ratios": [2, 1]}, constrained_layout=True)
    m = ax[0, 0].pcolormesh(ye, ze, vx, cmap="viridis", shading="flat")
    fig.colorbar(m, ax=ax[0, 0], label=r"$v_x / V_{sh}$")
    ax[0, 0].set_title("grain velocity")
    m = ax[0, 1].pcolormesh(ye, ze, phi, cmap="magma", shading="flat")
    fig.colorbar(m, ax=ax[0, 1], label="porosity")
    ax[0, 1].set_title("porosity (grains)")
    if rel is not None:
        m = ax[0, 2].pcolormesh(fy, fz, rel, cmap="cividis", shading="flat")
        fig.colorbar(m, ax=ax[0, 2], label=r"$|q_{xy}/\phi|$ (m/s)")
        ax[0, 2].set_title("fluid velocity relative to grains")
    else:
        ax[0, 2].text(0.5, 0.5, "no pore-pressure grid\nin these snapshots", ha="center", va="center",
                      transform=ax[0, 2].transAxes)
        ax[0, 2].set_title("fluid velocity relative to grains")
    for a in ax[0]:
        a.set_xlabel("y (m)")
        a.set_ylabel("z (m)")
        a.set_ylim(zr)
    yc_g = 0.5 * (ye[:-1] + ye[1:])
    ax[1, 0].plot(yc_g, _nanmean(vx, axis=0), "k.-")
    ax[1, 0].set_ylabel(r"depth-mean $v_x/V_{sh}$")
    ax[1, 1].plot(yc_g, phi_y, "k.-")
    ax[1, 1].set_ylabel("porosity of the layer")
    if rel is not None:
        ax[1, 2].plot(yc, rel_y, "k.-")
        ax[1, 2].set_ylabel(r"layer-mean $|q_{xy}/\phi|$ (m/s)")
    for a in ax[1]:
        a.set_xlabel("y (m)")
        for yd in np.atleast_1d(y_discontinuity if y_discontinuity is not None else []):
            a.axvline(float(yd), color="0.6", lw=0.8, ls="--")
    t0, t1 = float(snaps[0]["time/t"]), float(snaps[-1]["time/t"])
    fig.suptitle(f"Shear margin: mean over x and t = {t0:.3g}..{t1:.3g} s ({len(snaps)} snapshots)")
    return save(fig, path)


def gradient_label(dpdx, g_c=None):
    """Panel title of an imposed gradient dp/dx (Pa/m): "G/G_c = 0.5 (dp/dx = -1.5e+03 Pa/m)" with the
    critical gradient g_c (mobilisation.critical_gradient), else "dp/dx = ... Pa/m"; a zero gradient
    reads 0, never -0."""
    v = float(dpdx) + 0.0  # -0.0 + 0.0 is +0.0
    base = f"dp/dx = {v:.3g} Pa/m"
    if g_c:
        return f"G/G_c = {abs(v) / float(g_c):.3g} ({base})"
    return base


def fig3_velocity_ratio(runs, v_sh, path, y_range=None, bins=12, vmax=None, g_c=None):
    """The seed's Fig. 3 analogue: v_grains / V_sh of the grains in y_range over depth (vertical)
    and time (horizontal), one panel per dp/dx.  runs: {dp/dx (Pa/m): snapshots}; the free grains
    (neither FIXED nor DRIVEN) are averaged.  g_c: the critical gradient (Pa/m), to title each panel
    with G/G_c (gradient_label)."""
    keys = list(runs)
    if not keys:
        raise ValueError("runs: none given")
    maps = {k: an.velocity_ratio_map(runs[k], v_sh, y_range=y_range, bins=bins) for k in keys}
    top = max(float(np.nanmax(m[2])) if np.isfinite(m[2]).any() else 1.0 for m in maps.values())
    vmax = vmax or max(1.5, float(top))
    fig, ax = plt.subplots(1, len(keys), figsize=(3.4 * len(keys) + 1, 3.4), squeeze=False, sharey=True,
                           constrained_layout=True)
    m = None
    for a, k in zip(ax[0], keys):
        t, depth, r = maps[k]
        dt = np.diff(t).mean() if len(t) > 1 else 1.0
        te = np.concatenate([t - dt / 2, [t[-1] + dt / 2]])
        dd = depth[1] - depth[0] if len(depth) > 1 else 1.0
        de = np.concatenate([depth - dd / 2, [depth[-1] + dd / 2]])
        m = a.pcolormesh(te, de, r, cmap="RdYlBu", vmin=0.0, vmax=vmax, shading="flat")
        a.set_title(gradient_label(k, g_c))
        a.set_xlabel("t (s)")
        a.invert_yaxis() if a is ax[0, 0] else None
    ax[0, 0].set_ylabel("depth below the top (m)")
    fig.colorbar(m, ax=ax[0, -1], label=r"$v_{grains} / V_{sh}$")
    return save(fig, path)


def stress_strain(snapshots, v_sh, path, y_range=None, label=None, width=None, t0=None):
    """Shear stress and friction (tau / sigma_n') against the shear strain V_sh (t - t0) / H: from
    the DRIVEN layer and, when there are FIXED grains, at the base (analysis.shear_stress).  t0 (s):
    when the shear began; default the first snapshot's time (pass it when early snapshots are gone)."""
    snaps = list(snapshots)
    t = np.array([float(s["time/t"]) for s in snaps])
    H = np.array([an.layer_height(s) for s in snaps])
    gamma = v_sh * (t - (t[0] if t0 is None else float(t0))) / H
    tau = np.array([an.shear_stress(s, y_range, width) for s in snaps])
    has_base = any(np.any(np.asarray(s["grains/flags"]) & 1) for s in snaps[:1])
    base = np.array([an.shear_stress(s, y_range, width, layer="fixed") for s in snaps]) if has_base else None
    sig = np.array([an.normal_stress(s) for s in snaps])
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.4), constrained_layout=True)
    ax[0].plot(gamma, tau / 1e3, "k.-", label="shear stress (driven layer, incl. wall friction)")
    if base is not None:
        ax[0].plot(gamma, base / 1e3, "r.-", label="shear stress at the base (FIXED layer)")
    ax[0].plot(gamma, sig / 1e3, "b.-", label="effective normal stress")
    ax[0].set_xlabel("shear strain")
    ax[0].set_ylabel("stress (kPa)")
    ax[0].legend(fontsize=7)
    with np.errstate(invalid="ignore", divide="ignore"):
        ax[1].plot(gamma, tau / sig, "k.-", label="driven layer")
        if base is not None:
            ax[1].plot(gamma, base / sig, "r.-", label="base")
    ax[1].legend(fontsize=7)
    ax[1].set_xlabel("shear strain")
    ax[1].set_ylabel(r"$\tau / \sigma_n'$")
    if label:
        fig.suptitle(label)
    return save(fig, path)


def porosity_time(stages, path):
    """Bulk porosity against time, one curve per stage.  stages: {label: snapshots}."""
    fig, ax = plt.subplots(figsize=(5, 3.4), constrained_layout=True)
    for label, snaps in stages.items():
        t, phi = an.time_series(snaps, an.bulk_porosity)
        ax.plot(t, phi, ".-", label=label)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("bulk porosity")
    ax.legend()
    return save(fig, path)


def run_log(log, path):
    """The run log (tillsim.series.read_log, or its path) against time: kinetic energy (translation
    and rotation, log scale), the top wall's position and stress, porosity and coordination number
    and, when the run had the fluid, the Jacobi sweeps of each logged pressure solve."""
    if not isinstance(log, dict):
        from .series import read_log
        log = read_log(log)
    t = log["t"]
    fluid = bool(np.any(log["fluid_sweeps"] > 0))
    n = 4 if fluid else 3
    fig, axes = plt.subplots(n, 1, figsize=(5.5, 1.9 * n), sharex=True, constrained_layout=True)
    ax = axes[0]
    for name, label in (("ke_trans", "translation"), ("ke_rot", "rotation")):
        e = np.where(log[name] > 0, log[name], np.nan)
        if np.any(np.isfinite(e)):
            ax.semilogy(t, e, label=label)
    ax.set_ylabel("kinetic energy (J)")
    ax.legend(fontsize=7)
    ax = axes[1]
    if np.any(np.isfinite(log["wall_z"])):
        ax.plot(t, log["wall_z"], color="C0")
        ax.set_ylabel("top wall z (m)", color="C0")
        ax2 = ax.twinx()
        ax2.plot(t, log["wall_stress"] / 1e3, color="C1")
        ax2.set_ylabel("wall stress (kPa)", color="C1")
    else:
        ax.text(0.5, 0.5, "no top wall", transform=ax.transAxes, ha="center", va="center")
    ax = axes[2]
    ax.plot(t, log["porosity"], color="C2")
    ax.set_ylabel("porosity", color="C2")
    ax2 = ax.twinx()
    ax2.plot(t, log["coordination"], color="C3")
    ax2.set_ylabel("coordination", color="C3")
    if fluid:
        axes[3].plot(t, log["fluid_sweeps"], ".", ms=2)
        axes[3].set_ylabel("Jacobi sweeps")
    axes[-1].set_xlabel("t (s)")
    return save(fig, path)


def profiles_with_depth(s, path, v_sh=None, bins=15, y_range=None):
    """Porosity, grain velocity and shear strain rate against depth (z) for one snapshot."""
    phi = an.porosity_profile(s, "z", bins=bins)
    vel = an.velocity_profile(s, "z", bins=bins, y_range=y_range)
    ssr = an.shear_strain_rate_profile(s, "z", bins=bins, y_range=y_range)
    fig, ax = plt.subplots(1, 3, figsize=(9, 3.4), sharey=True, constrained_layout=True)
    ax[0].plot(phi.value, phi.centre, "k.-")
    ax[0].set_xlabel("porosity")
    ax[0].set_ylabel("z (m)")
    scale = v_sh or 1.0
    ax[1].plot(vel.value / scale, vel.centre, "k.-")
    ax[1].set_xlabel(r"$v_x / V_{sh}$" if v_sh else r"$v_x$ (m/s)")
    ax[2].plot(ssr.value, ssr.centre, "k.-")
    ax[2].set_xlabel(r"$\partial v_x/\partial z$ (1/s)")
    fig.suptitle(f"t = {float(s['time/t']):.3g} s")
    return save(fig, path)
