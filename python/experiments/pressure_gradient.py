#!/usr/bin/env python3
"""The seed's second experiment: grain stability against horizontal pore-pressure gradients (Fig. 3).

    /usr/bin/python3 python/experiments/pressure_gradient.py [--small] [--gradients G1,G2,...] [--backend ...]
        [--max-wall SECONDS] [--resume] [--stage all|run|plots]

From the consolidated packing of shear_margin.py (made here when it is missing), one shear run per
imposed gradient magnitude |dp/dx| (Pa/m), all else as in the shear-margin experiment (the shear
velocity chosen quasi-static unless --v-shear gives one; the table reports the inertia number).
The shear runs are the members of one ensemble, one `tillsim run` of every gradient's input (each
member's snapshots byte for byte those of its run alone).  --max-wall stops it with a snapshot of
every unfinished member (exit status 75); the same command with --resume carries those on from
their snapshots, the finished ones left as they are.  The study's gradients, members and shear time
are kept in WORKDIR/output/NAME-study.json, which --resume and --stage plots read.  The
gradient is imposed as dp/dx = -|G| (the background field of the pore-pressure grid), so that the
seepage force -V grad p drags the grains along +x, the shear direction (seed: "adding a drag
along x").  Default gradients: 0, 0.5, 1 and 2 G_c with G_c = mu (rho_s - rho_f) g, the gradient at
which the seepage force on the solids, (1 - phi) G per volume, equals the frictional resistance
gained per unit depth, mu (1 - phi) (rho_s - rho_f) g: beyond it no depth is stable.

Writes, in WORKDIR/output/figures/: NAME-fig3.{png,pdf} (v_grains/V_sh of the fast part over depth
and time, one panel per gradient), NAME-table.{txt,json} (per gradient: mobilised fraction of the
free grains, eq. 6, in the last snapshot and its maximum over the run; onset time and depth of
v/V_sh > 1.1 in the fast band), and NAME-stress_strain-G.{png,pdf}.  NAME is pressure_gradient (or _small).
Exit status: 0 done, 75 stopped at --max-wall (continue with --resume), 3 a member failed (its
status file says why), 2 refused (one line naming the fix).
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
from tillsim.run import EXIT_RUN_FAILED, EXIT_WALL_LIMIT, RunError, last_snapshot, read_status, run_ensemble, snapshot_paths  # noqa: E402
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


PROG = "pressure_gradient"
RESUME_FIX = "continue it with --resume, or start again with --fresh (which deletes them) or use another --workdir"


def study_path(base):
    """The study's record: its gradients, members, shear time and the shear's wall time (json)."""
    return os.path.join("output", base + "-study.json")


def write_study(base, study):
    """Write the record whole or not at all (a stopped study's --resume reads it)."""
    path = study_path(base)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path + ".tmp", "w") as f:
        json.dump(study, f, indent=1)
        f.write("\n")
    os.replace(path + ".tmp", path)


def read_study(base, why):
    """The record of the study in this work dir; SystemExit naming the fix when there is none."""
    path = study_path(base)
    if not os.path.exists(path):
        raise SystemExit(f"{PROG}: {why}: {os.path.abspath(path)} does not exist (no study was started in this "
                         f"--workdir): run the study first" + (" (without --resume)" if why == "--resume" else ""))
    with open(path) as f:
        return json.load(f)


def check_same_study(study, args, grads, base, why):
    """--resume and --stage plots take the recorded study: a --gradients, --t-shear, --grains,
    --v-shear or --top-wall-mu that differs from it is refused (SystemExit naming both) instead of mixing two studies."""
    given = dict(gradients=grads if args.gradients else None, t_shear=args.t_shear, grains=args.grains,
                 v_shear=args.v_shear, top_wall_mu=args.top_wall_mu)
    for key, value in given.items():
        if value is not None and value != study.get(key):
            opt = "--" + key.replace("_", "-")
            raise SystemExit(f"{PROG}: {why}: {opt} {value} differs from the study's {study[key]} "
                             f"({os.path.abspath(study_path(base))}): leave {opt} out to take the study's, or "
                             f"start a new study with --fresh or another --workdir")


def study_config(study):
    """The shear-margin parameters of the recorded study (what its analysis measures against)."""
    return sm.config(study["small"], n=study["grains"], t_shear=study["t_shear"], v_sh=study["v_shear"],
                     top_wall_mu=study.get("top_wall_mu"))


def member_inputs(names):
    """What each member of a resumed study runs from: its input (tillsim --continue carries its
    series on from the newest snapshot), else its newest snapshot (a work dir restored from
    output/ alone); SystemExit when a member has neither."""
    out = []
    for name in names:
        path = os.path.join("input", name + ".bin")
        if os.path.exists(path):
            out.append(path)
        elif snapshot_paths(name):
            out.append(last_snapshot(name))
        else:
            raise SystemExit(f"{PROG}: --resume: member {name} has neither {os.path.abspath(path)} nor snapshots in "
                             f"{os.path.abspath('output')}: start the study again with --fresh")
    return out


def new_study(c, args, base, grads):
    """Refuse (or with --fresh delete) earlier gradient runs, prepare the packing, write every
    member's shear input and the study's record.  Returns the inputs."""
    names = [f"{base}-G{i}" for i in range(len(grads))]
    for name in names:
        sm.earlier_shear(name, resume=False, fresh=args.fresh, prog=PROG, fix=RESUME_FIX)
    consolidated = sm.prepare(c, sm.executor(args), args.fresh, prog=PROG)
    inputs = [sm.shear_input(c, consolidated, name, c["t_shear"], gradient=(-G, 0.0)) for name, G in zip(names, grads)]
    write_study(base, dict(gradients=grads, members=names, t_shear=c["t_shear"], grains=c["n"], v_shear=args.v_shear,
                           top_wall_mu=args.top_wall_mu, small=args.small, wall_time_shear_s=0.0,
                           wall_time_shear_s_by_backend={}, ensemble_runs=0))
    return inputs


def run_study(c, args, base, grads):
    """The shear stage: every gradient a member of one `tillsim run` (continued with --resume).
    Returns the study's record; SystemExit(75) when members stopped at --max-wall, SystemExit(3)
    when one failed (both after the record is written)."""
    if args.resume:
        study = read_study(base, "--resume")
        check_same_study(study, args, grads, base, "--resume")
        inputs = member_inputs(study["members"])
    else:
        inputs = new_study(c, args, base, grads)
        study = read_study(base, "the study's record")
    print(f"+ tillsim run {' '.join(inputs)} --backend {args.backend}" + (" --continue" if args.resume else ""), flush=True)
    t1 = time.time()
    try:
        rc = run_ensemble(inputs, backend=args.backend, tillsim=args.tillsim, quiet=args.quiet, threads=args.threads,
                          max_wall=args.max_wall, resume=args.resume)
    except RunError as e:  # refused before any member ran (a bad input, a lock held): one line
        if e.returncode != 2:
            raise
        raise SystemExit(f"{PROG}: {e}") from None
    wall = time.time() - t1
    states = {name: read_status(name) or {} for name in study["members"]}
    used = next((st["backend"] for st in states.values() if "backend" in st), args.backend)
    by = study["wall_time_shear_s_by_backend"]
    by[used] = round(by.get(used, 0.0) + wall, 1)
    study.update(wall_time_shear_s=round(study["wall_time_shear_s"] + wall, 1), ensemble_runs=study["ensemble_runs"] + 1,
                 states={name: st.get("state", "not started") for name, st in states.items()})
    write_study(base, study)
    if rc == EXIT_RUN_FAILED:
        failed = [f"{n} ({s})" for n, s in study["states"].items() if s.startswith("failed")]
        print(f"{PROG}: the shear of {', '.join(failed)} failed (the others ran on): see its status file in "
              f"{os.path.abspath('output')}", file=sys.stderr)
        raise SystemExit(EXIT_RUN_FAILED)
    if rc == EXIT_WALL_LIMIT:
        left = [n for n, s in study["states"].items() if not s.startswith("finished")]
        print(f"{PROG}: {len(left)} of {len(inputs)} gradient runs stopped at --max-wall {args.max_wall:g} s "
              f"({', '.join(left)}): carry them on with the same command and --resume", file=sys.stderr)
        raise SystemExit(EXIT_WALL_LIMIT)
    return study


def figures(c, base, study, figs):
    """Figures and table from the members' snapshots (matplotlib from here on); c: study_config.  A member that has
    not reached t_shear (a stopped study) is analysed as far as it ran, with a note on stderr."""
    from tillsim import plots
    runs, ends = {}, {}
    for name, G in zip(study["members"], study["gradients"]):
        if not snapshot_paths(name):
            raise SystemExit(f"{PROG}: --stage plots: no snapshots of {name} in {os.path.abspath('output')}: run the "
                             f"study (--resume continues it)")
        runs[G] = Series(name)
        ends[G] = float(runs[G].last()["time/t"])
    short = [f"{n} (t = {ends[G]:.4g} s)" for n, G in zip(study["members"], study["gradients"])
             if not sm.at_t_shear(c, ends[G])]
    if short:
        print(f"{PROG}: note: {', '.join(short)} not at t_shear = {study['t_shear']:g} s: the table covers the shear so "
              f"far (continue with --resume)", file=sys.stderr)
    os.makedirs(figs, exist_ok=True)
    first = next(iter(runs.values())).last()
    g_c = mob.critical_gradient(first)
    v_sh = sm.shear_velocity(first)
    out = plots.fig3_velocity_ratio({-G: r for G, r in runs.items()}, v_sh, os.path.join(figs, base + "-fig3"),
                                    y_range=sm.fast_range(c), bins=10, g_c=g_c)
    for i, (G, series) in enumerate(runs.items()):
        out += plots.stress_strain(series, v_sh, os.path.join(figs, f"{base}-stress_strain-G{i}"),
                                   width=c["fast_width"], label=f"|dp/dx| = {G:g} Pa/m")
    rows = analyse(c, runs)
    for r, name in zip(rows, study["members"]):
        r.update(member=name, t_last_s=ends[r["gradient_magnitude"]],
                 state=study.get("states", {}).get(name, "unknown"),
                 ensemble_wall_time_shear_s=study["wall_time_shear_s"])
    out += write_table(rows, os.path.join(figs, base + "-table"))
    print(f"{PROG}: wrote " + " ".join(out))
    for r in rows:
        print(f"|dp/dx| = {r['gradient_magnitude']:>9.1f} Pa/m: mobilised {r['mobilised_fraction_last']:.3f} "
              f"(max {r['mobilised_fraction_max']:.3f}), onset t = {r['onset_time_s']:.3g} s at depth "
              f"{r['onset_depth_m']:.3g} m, max v/V_sh {r['max_velocity_ratio']:.3g}, "
              f"I = {r['inertia_number']:.2g} +- {r['inertia_number_err']:.1g} (V_sh = {r['shear_velocity_m_s']:.3g} m/s)")
    return out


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
    ap.add_argument("--max-wall", type=sm._positive, default=None, metavar="SECONDS",
                    help="stop the shear ensemble after this many wall-clock seconds with a snapshot of every "
                         "unfinished gradient run (exit status 75): continue with the same command and --resume")
    ap.add_argument("--resume", action="store_true",
                    help="continue the study in --workdir: its unfinished gradient runs carry on from their newest "
                         "snapshots in one ensemble, the finished ones are left as they are (the gradients and "
                         "shear time are the study's: output/NAME-study.json)")
    ap.add_argument("--stage", default="all", choices=("all", "run", "plots"),
                    help="run: the simulations only (no matplotlib needed, e.g. on a GPU machine); plots: the table "
                         "and figures from the snapshots already in WORKDIR/output, running nothing")
    ap.add_argument("--top-wall-mu", type=sm._friction, default=None, metavar="MU",
                    help="the top wall's Coulomb coefficient in the shear stages (default 0: frictionless)")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    if args.resume and args.fresh:
        ap.error("--resume and --fresh exclude each other: continue the study, or start it again")
    c = sm.config(args.small, n=args.grains, t_shear=args.t_shear, v_sh=args.v_shear,
                  fluid_consolidation=not args.dry_consolidation, top_wall_mu=args.top_wall_mu)
    if args.gradients:
        try:
            grads = [abs(float(v)) for v in args.gradients.split(",")]
        except ValueError:
            ap.error(f"--gradients {args.gradients}: give comma-separated |dp/dx| values in Pa/m, e.g. 0,3924")
        if len(set(grads)) != len(grads):
            ap.error(f"--gradients {args.gradients}: each gradient once (the table has one row per gradient)")
    else:
        grads = default_gradients(c, (0.0, 1.0, 4.0) if args.small else (0.0, 0.5, 1.0, 2.0))
    os.makedirs(args.workdir, exist_ok=True)
    os.chdir(args.workdir)
    t0 = time.time()
    base = c["name"].replace("shear_margin", PROG)
    if args.stage == "plots":
        study = read_study(base, "--stage plots")
        check_same_study(study, args, grads, base, "--stage plots")
    else:
        study = run_study(c, args, base, grads)
        if args.stage == "run":
            print(f"{PROG}: simulations done ({time.time() - t0:.1f} s wall); the table and figures with --stage plots")
            return []
    out = figures(study_config(study), base, study, os.path.join("output", "figures"))
    print(f"{PROG}: {time.time() - t0:.1f} s wall")
    return out


def cli(argv=None):
    """main() as a program: a refusal is one line on stderr and exit status 2; 75 and 3 pass through."""
    return sm.as_program(main, argv)


if __name__ == "__main__":
    sys.exit(cli())
