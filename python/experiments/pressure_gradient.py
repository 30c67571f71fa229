#!/usr/bin/env python3
"""The seed's second experiment: grain stability against horizontal pore-pressure gradients (Fig. 3).

    /usr/bin/python3 python/experiments/pressure_gradient.py [--small] [--gradients G1,G2,...] [--backend ...]

From the consolidated packing of shear_margin.py (made here when it is missing), one shear run per
imposed gradient magnitude |dp/dx| (Pa/m), all else as in the shear-margin experiment (the shear
velocity chosen quasi-static unless --v-shear gives one; the table reports the inertia number).  The
gradient is imposed as dp/dx = -|G| (the background field of the pore-pressure grid), so that the
seepage force -V grad p drags the grains along +x, the shear direction (seed: "adding a drag
along x").  Default gradients: 0, 0.5, 1 and 2 G_c with G_c = mu (rho_s - rho_f) g, the gradient at
which the seepage force on the solids, (1 - phi) G per volume, equals the frictional resistance
gained per unit depth, mu (1 - phi) (rho_s - rho_f) g: beyond it no depth is stable.

Writes, in WORKDIR/output/figures/: NAME-fig3.{png,pdf} (v_grains/V_sh of the fast part over depth
and time, one panel per gradient), NAME-table.{txt,json} (per gradient: mobilised fraction of the
free grains, eq. 6, in the last snapshot and its maximum over the run; onset time and depth of
v/V_sh > 1.1 in the fast band), and NAME-stress_strain-G.{png,pdf}.  NAME is pressure_gradient (or _small).
"""
import argparse
import json
import os
import pathlib
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import numpy as np  # noqa: E402

import shear_margin as sm  # noqa: E402
import tillsim.analysis as an  # noqa: E402
import tillsim.mobilisation as mob  # noqa: E402
from tillsim import plots  # noqa: E402
from tillsim.series import Series  # noqa: E402

G_ACC = 9.81
RHO_F = 1000.0


def default_gradients(c, factors=(0.0, 0.5, 1.0, 2.0)):
    g_c = c["mu"] * (c["rho_s"] - RHO_F) * G_ACC
    return [round(f * g_c, 1) for f in factors]


ONSET = 1.0  # v/V_sh above which a depth bin counts as mobilised (and above the zero-gradient run there)


def analyse(c, runs, mobilised_threshold=1.0):
    """Table rows per gradient: G/G_c, mobilised fraction of the load-bearing free grains (last, max
    over snapshots) and the rattler fraction, the cascades (mobilisation events) and the onset of the
    first lasting one with its uncertainty (v/V_sh beyond 1 and beyond the zero-gradient run at that
    depth), friction at the driven layer and at the base under the fast band."""
    rows = []
    maps = {G: an.velocity_ratio_map(series, sm.shear_velocity(series.last()), y_range=sm.fast_range(c), bins=10)
            for G, series in runs.items()}
    ref = maps.get(0.0)
    ref = (ref[1], ref[2]) if ref is not None else None
    band = (c["y_d"], c["Ly"] - c["y_d"])  # the fast band: the FIXED base under it, over its width
    for G, series in runs.items():
        fr = [an.mobilised_fraction(s, mobilised_threshold) for s in series]
        t, depth, ratio = maps[G]
        events = mob.mobilisation_events(t, depth, ratio, ONSET, ref)
        on = an.onset_of_mobilisation(t, depth, ratio, ONSET, ref)
        last = series.last()
        snaps = list(series)
        inertia = sm.inertia_summary(c, snaps[len(snaps) // 2:])  # the second half of the shear
        rows.append(dict(dpdx_Pa_per_m=-G, gradient_magnitude=G, gradient_over_critical=mob.gradient_ratio(last, G),
                         mobilised_fraction_last=fr[-1], mobilised_fraction_max=float(np.nanmax(fr)),
                         rattler_fraction_last=mob.rattler_fraction(last),
                         onset_time_s=on.time, onset_time_err_s=on.time_err, onset_depth_m=on.depth,
                         onset_depth_err_m=on.depth_err, events=len(events),
                         event_sizes=[e.size for e in events], event_depths_m=[e.start_depth for e in events],
                         event_starts_s=[e.start for e in events],
                         max_velocity_ratio=float(np.nanmax(ratio)) if np.isfinite(ratio).any() else float("nan"),
                         friction_last=an.friction(last, width=c["fast_width"]),
                         friction_base_last=an.friction(last, y_range=band, layer="fixed"),
                         fluid=an.has_fluid(last), shear_velocity_m_s=inertia["shear_velocity_m_s"],
                         inertia_number=inertia["inertia_number"], inertia_number_err=inertia["inertia_number_err"],
                         inertia=inertia))
    return rows


def write_table(rows, path):
    cols = ["gradient_magnitude", "dpdx_Pa_per_m", "gradient_over_critical", "mobilised_fraction_last",
            "mobilised_fraction_max", "rattler_fraction_last", "onset_time_s", "onset_time_err_s", "onset_depth_m",
            "onset_depth_err_m", "events", "max_velocity_ratio", "friction_last", "friction_base_last",
            "shear_velocity_m_s", "inertia_number", "inertia_number_err"]
    with open(path + ".txt", "w") as f:
        f.write(f"# |dp/dx| (Pa/m), dp/dx, G/G_c, mobilised fraction of the load-bearing free grains (eq. 6 > 1; "
                f"last, max), rattler fraction, onset of the first lasting cascade (v/V_sh > {ONSET} and above the "
                "zero-gradient run; time and its error s, depth and its error m below the top; nan: none), number "
                "of cascades, max v/V_sh, tau/sigma_n' (last; driven layer incl. wall friction, and at the FIXED "
                "base under the fast band), V_sh (m/s), inertia number I = gamma_dot d sqrt(rho_s / N) of the mean "
                "flow over the second half of the shear and its error\n")
        f.write("\t".join(cols) + "\n")
        for r in rows:
            f.write("\t".join(f"{r[k]:.6g}" for k in cols) + "\n")
    with open(path + ".json", "w") as f:
        json.dump(rows, f, indent=1)
    return [path + ".txt", path + ".json"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--small", action="store_true")
    ap.add_argument("--backend", default="auto", choices=("auto", "cpu", "cuda"))
    ap.add_argument("--tillsim", default=None)
    ap.add_argument("--workdir", default=str(sm.ROOT))
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--grains", type=int, default=None)
    ap.add_argument("--t-shear", type=float, default=None)
    ap.add_argument("--gradients", default=None, help="comma-separated |dp/dx| values in Pa/m")
    ap.add_argument("--fresh", action="store_true",
                    help="settle and consolidate again, and delete the snapshots of earlier gradient runs")
    ap.add_argument("--v-shear", type=sm._positive_speed, default=None, metavar="V",
                    help="the fast band's velocity (m/s; default: chosen quasi-static, I = 5e-4 at the ramp)")
    ap.add_argument("--dry-consolidation", action="store_true",
                    help="consolidate without the pore-pressure grid (the fluid and its buoyancy start with the shear)")
    ap.add_argument("--top-wall-mu", type=sm._friction, default=None, metavar="MU",
                    help="the top wall's Coulomb coefficient in the shear stages (default 0: frictionless)")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    c = sm.config(args.small, n=args.grains, t_shear=args.t_shear, v_sh=args.v_shear,
                  fluid_consolidation=not args.dry_consolidation, top_wall_mu=args.top_wall_mu)
    if args.gradients:
        grads = [abs(float(v)) for v in args.gradients.split(",")]
    else:
        grads = default_gradients(c, (0.0, 1.0, 4.0) if args.small else (0.0, 0.5, 1.0, 2.0))
    os.makedirs(args.workdir, exist_ok=True)
    os.chdir(args.workdir)
    ex = sm.executor(args)
    t0 = time.time()
    consolidated = sm.prepare(c, ex, args.fresh, prog="pressure_gradient")
    base = c["name"].replace("shear_margin", "pressure_gradient")
    runs, walls = {}, {}
    for i, G in enumerate(grads):
        name = f"{base}-G{i}"
        sm.earlier_shear(name, resume=False, fresh=args.fresh, prog="pressure_gradient",
                         fix="start again with --fresh (which deletes them) or use another --workdir")
        t1 = time.time()
        ex(sm.shear_input(c, consolidated, name, c["t_shear"], gradient=(-G, 0.0)))
        walls[G] = round(time.time() - t1, 1)
        runs[G] = Series(name)
    figs = os.path.join("output", "figures")
    g_c = mob.critical_gradient(next(iter(runs.values())).last())
    v_sh = sm.shear_velocity(next(iter(runs.values())).last())
    out = plots.fig3_velocity_ratio({-G: r for G, r in runs.items()}, v_sh, os.path.join(figs, base + "-fig3"), y_range=sm.fast_range(c),
                                    bins=10, g_c=g_c)
    for i, (G, series) in enumerate(runs.items()):
        out += plots.stress_strain(series, v_sh, os.path.join(figs, f"{base}-stress_strain-G{i}"),
                                   width=c["fast_width"], label=f"|dp/dx| = {G:g} Pa/m")
    rows = analyse(c, runs)
    for r in rows:
        r["wall_time_s"] = walls[r["gradient_magnitude"]]
    out += write_table(rows, os.path.join(figs, base + "-table"))
    print("pressure_gradient: wrote " + " ".join(out))
    for r in rows:
        print(f"|dp/dx| = {r['gradient_magnitude']:>9.1f} Pa/m: mobilised {r['mobilised_fraction_last']:.3f} "
              f"(max {r['mobilised_fraction_max']:.3f}), onset t = {r['onset_time_s']:.3g} s at depth "
              f"{r['onset_depth_m']:.3g} m, max v/V_sh {r['max_velocity_ratio']:.3g}, "
              f"I = {r['inertia_number']:.2g} +- {r['inertia_number_err']:.1g} (V_sh = {r['shear_velocity_m_s']:.3g} m/s)")
    print(f"pressure_gradient: {time.time() - t0:.1f} s wall")
    return out


if __name__ == "__main__":
    main()
