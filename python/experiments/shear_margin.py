#!/usr/bin/env python3
"""The seed's first experiment: flow localisation under an imposed velocity discontinuity (Fig. 2).

    /usr/bin/python3 python/experiments/shear_margin.py [--small] [--backend auto|cpu|cuda] [--workdir DIR]
        [--gradient G] [--v-shear V] [--dry-consolidation]

1. settle: grains of mean diameter 0.02 m (uniform radii, 5 % relative standard deviation, seeded)
   placed at random in a box periodic along x and y fall onto the bottom plane under gravity (with
   a small normal damping for this stage only);
2. consolidate: a stress-controlled top wall at N until the volumetric strain rate stays below
   `stop_rate` for `stop_hold` (the engine's stop criterion: `stop/` sections), with the pore fluid
   on its grid (buoyancy and drained pore pressure from the start, carried into the shear; a dry
   consolidation with --dry-consolidation or --no-fluid);
3. shear: the grains in the top layer are DRIVEN with v_x(y) = V_sh in the band L_y/4 < y < 3 L_y/4
   and at rest outside it (one-grain-diameter ramps in the profile table): two mirror-image velocity
   discontinuities in a y-periodic box, no side walls whose friction would load the fast part.  V_sh
   is chosen quasi-static, an inertia number I = gamma_dot d sqrt(rho_s / N) of 5e-4 at the ramp
   (tillsim.inertia; the seed's 1.114e-2 m/s gives I ~ 4e-3, with --v-shear 1.114e-2 and a
   warning).  The bottom layer is FIXED, the wall keeps N and is frictionless (--top-wall-mu: its
   x-fixed plane would rub the driven grains at about mu N, adding that to the driven layer's
   friction but not to the base's), and the pore fluid (eta = 2.08e-7 Pa s)
   runs on its grid, with --gradient G a background pressure gradient dp/dx = -G (Pa/m) driving
   water along the margin (as pressure_gradient.py imposes it), until t_shear or, with
   --until-critical, until the critical state: the shear runs in chunks of `critical_check` s, and
   after each chunk the friction of the driven layer and the bulk porosity of the last
   `critical_window` s of snapshots (once the shear is `critical_after` s old) must show no drift
   beyond two standard errors of their fluctuations (analysis.steady_trend) and none beyond a
   tolerance (10 % of the friction, 5e-4 in porosity over the window): critical_state().

Writes WORKDIR/input/NAME-*.bin, WORKDIR/output/NAME-*.output*.bin and, in WORKDIR/output/figures/:
NAME-fig2.{png,pdf} (the Fig. 2 analogue over the last `--mean-fraction` of the shear stage),
NAME-stress_strain, NAME-porosity_time, NAME-profiles (depth profiles in the fast part) and
NAME-summary.json (shear-zone thickness, porosity contrast, inertia number, permeability and, with
--gradient, Darcy flux at the margin against the far field, wall time), NAME-wall_time.json and
NAME-shear_series.json (friction, normal stress and porosity of every shear snapshot ever seen).  NAME is shear_margin, or
shear_margin_small with --small (a few hundred grains, short times, softer grains: a CPU test).
"""
import argparse
import json
import math
import os
import pathlib
import sys
import time
import warnings

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "python"))

import numpy as np  # noqa: E402

import tillsim.analysis as an  # noqa: E402
from tillsim import hydraulics, inertia, shear_zone  # noqa: E402
import tillsim.format as tf  # noqa: E402
import tillsim.stages as stages  # noqa: E402
from tillsim.builder import FLAG_DRIVEN, Simulation  # noqa: E402
from tillsim.run import last_snapshot, read_status, run, snapshot_paths  # noqa: E402
from tillsim.series import Series  # noqa: E402

V_SH = 1.114e-2  # m/s, the seed's shear velocity (--v-shear; the default is chosen quasi-static)
ETA = 2.08e-7    # Pa s, the seed's scaled fluid viscosity

# E: "two orders of magnitude below quartz" (7e8 Pa) in the full run.  The small run (a CPU test)
# uses softer grains (a 19x longer time step), coarser fluid cells and a 100x more compressible
# fluid: with water's beta_f the hydraulic diffusivity k/(beta_f phi eta) ~ 2600 m^2/s needs ~1200
# Jacobi sweeps per fluid step; at 100 beta_f the pressure still diffuses across the layer in
# ~1e-3 s, three orders faster than the grains move by a diameter (d / V_sh ~ 2 s), so the regime
# (drained, rapid diffusion) is kept.  (A 100x larger eta instead makes the explicit grain-fluid
# coupling unstable at this time step: the pressure runs away.)
CONFIGS = {
    "full": dict(name="shear_margin", n=10000, r=0.01, rel_std=0.05, Lx=0.30, Ly=0.50, E=7e8, mu=0.5,
                 rho_s=2600.0, N=20e3, t_settle=1.5, t_consolidate=3.0, stop_rate=1e-3, stop_hold=0.1,
                 t_shear=20.0, file_dt=0.05, shear_file_dt=0.25, cell=0.04, k_c=3.5e-13, n_dem=10, eta=ETA, beta_f=4.5e-10,
                 critical_after=2.0, critical_window=2.5, critical_check=1.0, critical_drift_friction=0.1,
                 critical_drift_porosity=5e-4),
    "small": dict(name="shear_margin_small", n=300, r=0.01, rel_std=0.05, Lx=0.10, Ly=0.16, E=2e6, mu=0.5,
                  rho_s=2600.0, N=10e3, t_settle=0.35, t_consolidate=0.4, stop_rate=6e-2, stop_hold=0.02,
                  t_shear=0.6, file_dt=0.05, shear_file_dt=0.05, cell=0.0225, k_c=3.5e-13, n_dem=5, eta=ETA, beta_f=4.5e-8,
                  critical_after=0.1, critical_window=0.2, critical_check=0.1, critical_drift_friction=0.1,
                  critical_drift_porosity=5e-4),
}


def config(small, **overrides):
    """The run's parameters: CONFIGS with the given overrides (None: the default).  v_sh (m/s) None:
    chosen by tillsim.stages.shear; gradient (Pa/m): |dp/dx| imposed in the shear stage;
    fluid_consolidation: consolidate with the pore-pressure grid; top_wall_mu: the top wall's
    Coulomb coefficient in the shear stage (0: frictionless)."""
    c = dict(CONFIGS["small" if small else "full"], v_sh=None, gradient=0.0, fluid_consolidation=True,
             top_wall_mu=0.0)
    c.update({k: v for k, v in overrides.items() if v is not None})
    c["d"] = 2 * c["r"]
    c["y_d"] = 0.25 * c["Ly"]  # the velocity discontinuities: y_d and L_y - y_d
    c["fast_width"] = c["Ly"] - 2 * c["y_d"]
    return c


def fast_range(c):
    """y range of the fast part away from the discontinuity (the seed's Fig. 3 window, y in [0.3, 0.5] m)."""
    return (0.375 * c["Ly"], 0.625 * c["Ly"])


def settle(c, ex):
    sim = Simulation(c["name"] + "-settle")
    solid = c["n"] * 4.0 / 3.0 * math.pi * c["r"] ** 3
    Lz = solid / 0.2 / (c["Lx"] * c["Ly"])  # random placement at a volume fraction of 0.2
    sim.set_domain(length=(c["Lx"], c["Ly"], Lz), periodic=(True, True))
    sim.add_random_grains(c["n"], radius_mean=c["r"], radius_rel_std=c["rel_std"], distribution="uniform",
                          seed=c.get("seed", 42))
    sim.set_material(E=c["E"], mu=c["mu"], rho_s=c["rho_s"])
    stages.settle(sim, t_end=c["t_settle"], file_dt=c["file_dt"], damping_ratio=0.2, reference_radius=c["r"])
    ex(sim.write(os.path.join("input", sim.name + ".bin")))
    return last_snapshot(sim.name)


def water(c, gradient=(0.0, 0.0)):
    """The pore fluid's set_fluid keywords (cell= for the grid), with the background (dp/dx, dp/dy)."""
    return dict(cell=c["cell"], eta=c["eta"], beta_f=c["beta_f"], k_c=c["k_c"], gradient=gradient,
                n_dem=c["n_dem"], p_top=0.0)


def consolidate(c, settled, ex):
    sim = stages.consolidate(settled, c["name"] + "-consolidate", sigma0=c["N"], t_end=c["t_consolidate"],
                             file_dt=c["file_dt"], stop_rate=c["stop_rate"], stop_hold=c["stop_hold"],
                             wall_gap=0.05 * c["d"], trim_margin=3 * c["d"],
                             fluid=water(c) if c["fluid_consolidation"] else None)
    ex(sim.write(os.path.join("input", sim.name + ".bin")))
    return last_snapshot(sim.name)


def near_discontinuity(c, y):
    """True within 0.6 d of a velocity discontinuity (periodic in y).  No grain there is DRIVEN:
    two driven grains at different prescribed v_x less than a diameter apart in y would be pushed
    through each other (only their z is free; the first full-size GPU run stopped on the watchdog
    after 1.07 s of shear that way).  The top-layer grains of that band stay free, so the velocity
    jumps across ~1.2 d of free grains and driven grains of different v_x never touch."""
    dist = np.full(len(y), np.inf)
    for yk in (c["y_d"], c["Ly"] - c["y_d"]):
        dy = np.abs(y - yk) % c["Ly"]
        dist = np.minimum(dist, np.minimum(dy, c["Ly"] - dy))
    return dist < 0.6 * c["d"]


def shear_input(c, consolidated, name, t_end, gradient=(0.0, 0.0), fluid=True):
    """The shear-stage input from the consolidated snapshot: DRIVEN top layer (1.5 d) with the v_x(y)
    step of c["v_sh"] (None: the quasi-static velocity stages.shear chooses), FIXED bottom layer
    (1.2 d), pore fluid (the consolidation's grid and state when it had one), no damping, no stop,
    the top wall's friction c["top_wall_mu"]."""
    w = 0.5 * c["d"]
    y2 = c["Ly"] - c["y_d"]
    profile = ([c["y_d"] - w, c["y_d"] + w, y2 - w, y2 + w], [0.0, 1.0, 1.0, 0.0])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", inertia.InertiaWarning)
        sim = stages.shear(consolidated, name, profile, t_end=t_end, file_dt=c["shear_file_dt"],
                           driven_depth=1.5 * c["d"], fixed_height=1.2 * c["d"], velocity=c["v_sh"],
                           free=lambda x: near_discontinuity(c, x[:, 1]), fluid=water(c, gradient) if fluid else None,
                           trim_margin=3 * c["d"], top_wall_mu=c["top_wall_mu"])
    for w in caught:  # a too fast --v-shear: one line on stderr (the run goes on with it)
        if issubclass(w.category, inertia.InertiaWarning):
            print(f"warning: {w.message}", file=sys.stderr, flush=True)
        else:
            warnings.warn(w.message, w.category)
    if not fluid:
        sim.remove_fluid()  # (a packing consolidated with the fluid)
    return sim.write(os.path.join("input", name + ".bin"))


def shear_velocity(s):
    """V_sh (m/s) of a shear-stage snapshot: the fast band's v_x in its profile table."""
    return float(np.max(np.abs(s["profile/vx"])))


def critical_state(c, rows):
    """The critical-state test on the shear record (rows of record_shear_series: t, friction_driven,
    bulk_porosity) over its last critical_window s.  Each quantity is steady when its least-squares
    line moves by no more than two standard errors over the window (no drift the fluctuations do
    not explain) and by no more than a tolerance: critical_drift_friction of the mean friction,
    critical_drift_porosity in porosity.  Returns a dict: the trends, whether each is steady, and
    `critical`, which stays False while the shear is younger than critical_after +
    critical_window, or the window holds fewer than 5 rows or spans less than it should."""
    rows = sorted(rows, key=lambda r: r["t"])
    out = dict(t=float(rows[-1]["t"]) if rows else 0.0, critical=False)
    if not rows:
        return out
    tol = 0.5 * c["shear_file_dt"]  # snapshots fall a step or so after their nominal times
    t_last = out["t"]
    window = [r for r in rows if r["t"] >= t_last - c["critical_window"] - tol]
    span = window[-1]["t"] - window[0]["t"]
    if len(window) < 5 or span < c["critical_window"] - 2 * tol or t_last < c["critical_after"] + c["critical_window"] - tol:
        return out
    limits = dict(friction_driven=lambda tr: abs(tr.change) <= c["critical_drift_friction"] * abs(tr.mean),
                  bulk_porosity=lambda tr: abs(tr.change) <= c["critical_drift_porosity"])
    for key, within in limits.items():
        try:
            tr = an.steady_trend([r["t"] for r in window], [r[key] for r in window])
        except ValueError as e:  # e.g. NaN friction (no driven grains in the band): not steady
            out[key] = dict(steady=False, error=str(e))
            continue
        out[key] = dict(mean=tr.mean, change_over_window=tr.change, change_err=tr.change_err, scatter=tr.scatter,
                        no_significant_drift=tr.steady, drift_within_tolerance=within(tr),
                        steady=tr.steady and within(tr))
    out["critical"] = all(out[k]["steady"] for k in limits)
    out["window_snapshots"] = len(window)
    out["window_s"] = span
    return out


def critical_state_history(c, rows):
    """The critical-state test at every row of the record, as --until-critical would give it had it
    checked after each snapshot (it checks every critical_check s): how often and when it passes.
    A test that passes only now and then, on a record whose mean stays put, says the window is
    shorter than the fluctuations' period (the 10,000-grain run: docs/results/README.md).
    Returns dict(tested=windows long enough to test, passed=how many passed, passed_at=[t, ...])."""
    rows = sorted(rows, key=lambda r: r["t"])
    verdicts = [critical_state(c, rows[:i + 1]) for i in range(len(rows))]
    tested = [v for v in verdicts if "friction_driven" in v]
    return dict(tested=len(tested), passed=sum(bool(v["critical"]) for v in tested),
                passed_at=[round(v["t"], 4) for v in tested if v["critical"]])


def at_t_shear(c, t):
    """Whether shear time t (s) has reached t_shear (a run ends within a step after its t_end)."""
    return t >= c["t_shear"] * (1 - 1e-6)


def _report(verdict):
    fr, ph = verdict.get("friction_driven"), verdict.get("bulk_porosity")
    if not fr:
        return "too early to test"
    failed = [f"{k}: {v['error']}" for k, v in (("friction", fr), ("porosity", ph)) if "error" in v]
    if failed:
        return "not testable (" + "; ".join(failed) + ")"
    return (f"friction {fr['mean']:.3f} (change {fr['change_over_window']:+.3f} +- {fr['change_err']:.3f}), "
            f"porosity change {ph['change_over_window']:+.2e} +- {ph['change_err']:.1e}: "
            + ("critical state" if verdict["critical"] else "not yet steady"))


def shear_until_critical(c, ex, start, shear_name, series_path, max_wall=None):
    """Shear from `start` (the input or a snapshot) in chunks of critical_check s until the critical
    state, t_shear or the wall-clock limit (s, over all chunks); the record at series_path grows
    after each chunk.  Returns (why it stopped, the last critical_state verdict)."""
    deadline = None if max_wall is None else time.time() + float(max_wall)
    path, t = start, float(tf.read(start)["time/t"])
    verdict = critical_state(c, record_shear_series(c, shear_name, series_path))
    while True:
        if verdict["critical"]:  # (also a resumed run that had reached it: no further chunk)
            return "critical state", verdict
        if at_t_shear(c, t):
            return "t_shear", verdict
        k = math.floor(t / c["critical_check"] + 1e-6) + 1
        t_next = min(c["t_shear"], k * c["critical_check"])
        left = None if deadline is None else deadline - time.time()
        if left is not None and left <= 0:
            return "wall limit", verdict
        ex(path, t_end=t_next, max_wall=left)
        path = last_snapshot(shear_name)
        t = float(tf.read(path)["time/t"])
        verdict = critical_state(c, record_shear_series(c, shear_name, series_path))
        print(f"shear_margin: t = {t:.4g} s: {_report(verdict)}", flush=True)
        if t < t_next and not verdict["critical"]:  # (a chunk ends within a step after t_end)
            return "wall limit", verdict  # (tillsim exits non-zero on anything else: RunError)


def base_friction(c, s):
    """tau / sigma_n' at the FIXED base under the fast band: the x-force on its FIXED grains over the
    band's own area (the base under the slow part carries the seepage drag of its own columns when a
    gradient is imposed, which is not the shear the fast band transmits)."""
    return float(an.friction(s, y_range=(c["y_d"], c["Ly"] - c["y_d"]), layer="fixed"))


def top_wall_mu(s):
    """The top wall's Coulomb coefficient in snapshot s: its own (walls/top/mu), else the grains'."""
    return float(s["walls/top/mu"] if "walls/top/mu" in s else s["material/mu"])


def record_shear_series(c, shear_name, path):
    """Per shear snapshot: t (s), shear strain V_sh t / H, friction of the driven layer and of the
    base, effective normal stress (Pa), bulk porosity, written to `path` (json) and merged with the
    rows already there, so the record survives snapshots that a chunked run leaves on another
    machine (when only the newest ones are copied back).  Rows already recorded are not
    computed again (a new shear stage deletes the record).  Returns the rows by time."""
    rows = {}
    if os.path.exists(path):
        with open(path) as f:
            rows = {round(r["t"], 9): r for r in json.load(f)}
    for p in snapshot_paths(shear_name):
        x = tf.read(p, verify=False)  # (CRCs: the analyses read the files again, verified)
        t = float(x["time/t"])
        if round(t, 9) in rows:  # known: each chunk adds its new snapshots only
            continue
        x = tf.read(p)
        rows[round(t, 9)] = dict(t=t, strain=shear_velocity(x) * t / an.layer_height(x),
                                 friction_driven=float(an.friction(x, width=c["fast_width"])),
                                 friction_base=base_friction(c, x),
                                 normal_stress=float(an.normal_stress(x)), bulk_porosity=float(an.bulk_porosity(x)))
    out = [rows[k] for k in sorted(rows)]
    with open(path, "w") as f:
        json.dump(out, f, indent=0)
    return out


def earlier_shear(shear_name, resume, fresh, prog="shear_margin",
                  fix="continue it with --resume, or start again with --fresh (which deletes them)"):
    """A new (not resumed) shear run would overwrite the snapshots of an earlier one, and leave
    those past its own end to mix with it: refuse (SystemExit naming the fix) unless fresh, which
    deletes them."""
    old = snapshot_paths(shear_name)
    if resume or not old:
        return
    if not fresh:
        raise SystemExit(f"{prog}: {os.path.abspath('output')} holds {len(old)} snapshots of an earlier shear "
                         f"stage ({shear_name}.output*.bin): {fix}")
    for p in old:
        os.remove(p)


def executor(args):
    def ex(path, **kw):
        print(f"+ tillsim run {path} --backend {args.backend}", flush=True)
        return run(path, backend=args.backend, tillsim=args.tillsim, quiet=args.quiet, threads=args.threads, **kw)
    return ex


def prepare(c, ex, fresh=False, check=True, prog="shear_margin"):
    """Settled and consolidated packing (reused when its snapshots exist, unless fresh; made again,
    it replaces the snapshots of an earlier settling and consolidation).  A reused packing
    consolidated with the fluid when c asks for a dry one, or the other way round, is refused
    (SystemExit naming --fresh) when check (a new shear stage starts from it)."""
    name = c["name"] + "-consolidate"
    if not fresh and snapshot_paths(name):
        path = last_snapshot(name)
        wet = an.has_fluid(tf.read(path, verify=False))
        if check and wet != c["fluid_consolidation"]:
            raise SystemExit(f"{prog}: {os.path.abspath(path)} was consolidated {'with' if wet else 'without'} the "
                             f"pore fluid, this run asks for a {'dry' if wet else 'wet'} consolidation: add --fresh to "
                             f"consolidate again (or {'--dry-consolidation' if wet else 'leave out --dry-consolidation'})")
        return path
    def again(path, **kw):
        return ex(path, overwrite=True, **kw)
    return consolidate(c, settle(c, again), again)


def summarise(c, shear, mean_fraction):
    """Shear-zone thickness (depth where v_x/V_sh falls below 0.1 in the fast part), porosity across y."""
    n = max(1, int(round(len(shear) * mean_fraction)))
    crit = list(shear[len(shear) - n:])
    v_sh = shear_velocity(crit[-1])
    t, depth, ratio = an.velocity_ratio_map(crit, v_sh, y_range=fast_range(c), bins=12, exclude_flagged=False)
    prof = an.mean_snapshot_quantity(list(ratio.T), lambda r: r)
    thick = an.shear_zone_thickness(depth, prof, 0.1)
    phi_y = an.mean_snapshot_quantity(crit, lambda s: an.porosity_profile(s, "y", bins=8).value)
    fit = shear_zone.fit_profile(depth, prof, "exponential")
    w_mean, w_err, _ = shear_zone.thickness_over_snapshots(depth, ratio, "exponential")
    out = dict(shear_zone_decay_length_m=fit.width, shear_zone_decay_length_err_m=fit.width_err,
               shear_zone_decay_length_over_snapshots_m=[w_mean, w_err],
               shear_zone_cutoff_thickness_m={f"{k:g}": v for k, v in shear_zone.cutoff_thickness(depth, prof).items()})
    if an.has_fluid(crit[-1]):
        _, yc, _ = an.fluid_cell_centres(crit[-1])
        disc, half = (c["y_d"], c["Ly"] - c["y_d"]), float(yc[1] - yc[0])
        for key, fn in (("permeability", lambda s: np.mean(hydraulics.permeability_yz(s)[an._cell_mask_in_layer(s)], axis=0)),
                        ("transmissivity", hydraulics.transmissivity_y)):
            e = hydraulics.margin_enhancement(yc, [fn(s) for s in crit], disc, half, far_distance=0.5 * c["y_d"],
                                              start=fn(shear[0]))
            out[key + "_enhancement"] = dict(over_far_field=[e.far, e.far_err], over_start=[e.start, e.start_err])
        if np.any(crit[-1]["fluid/gradient"]):
            out["darcy_flux_margin"] = margin_flux_summary(c, shear, crit)
    out["inertia"] = inertia_summary(c, crit)
    return dict(**out, shear_zone_thickness_m=thick, shear_zone_thickness_diameters=thick / c["d"],
                porosity_across_y=[round(float(v), 4) for v in phi_y],
                porosity_contrast=float(np.max(phi_y) - np.min(phi_y)),
                velocity_ratio_by_depth=[round(float(v), 3) for v in prof],
                depth_m=[round(float(v), 4) for v in depth], mean_over_snapshots=len(crit))


def margin_flux_summary(c, shear, crit):
    """The Darcy flux along x through the shear margin against the far field under the imposed
    gradient: the discharge per unit width Q(y) (m^2/s) next to the discontinuities (the fluid cells
    within one cell of them) and far from them (at least y_d / 2 away), mean and standard error over
    the snapshots crit; their ratio over the far field and over the start of shearing.  'imposed':
    T(y) |G| (hydraulics.margin_flux: the packing's transmissivity under G alone); 'solved': the
    pressure solution's flux (hydraulics.solved_discharge_y: G and the excess pressure's gradient; a
    cell-centred estimate, whose mean over x runs above the series flow where k varies along x, so
    compare its near and far values with that in mind).  Also the mean Darcy flux over the layer,
    q = Q / H (m/s)."""
    _, yc, _ = an.fluid_cell_centres(crit[-1])
    disc, half = (c["y_d"], c["Ly"] - c["y_d"]), float(yc[1] - yc[0])
    H = float(np.mean([an.layer_height(s) for s in crit]))
    out = dict(gradient_Pa_per_m=float(np.hypot(*crit[-1]["fluid/gradient"][:2])), layer_height_m=H,
               near_cells_y_m=[round(float(y), 4) for y in yc if min(abs(y - v) for v in disc) <= half],
               far_cells_y_m=[round(float(y), 4) for y in yc if min(abs(y - v) for v in disc) >= 0.5 * c["y_d"]])
    for key, fn in (("imposed", lambda s: hydraulics.margin_flux(s)[1]), ("solved", hydraulics.solved_discharge_y)):
        e = hydraulics.margin_enhancement(yc, [fn(s) for s in crit], disc, half, far_distance=0.5 * c["y_d"],
                                          start=fn(shear[0]))
        out[key] = dict(discharge_margin_m2_s=[e.near, e.near_err], discharge_far_m2_s=[e.far_field, e.far_field_err],
                        darcy_flux_margin_m_s=[e.near / H, e.near_err / H],
                        darcy_flux_far_m_s=[e.far_field / H, e.far_field_err / H],
                        margin_over_far_field=[e.far, e.far_err], margin_over_start=[e.start, e.start_err],
                        snapshots=e.n)
    return out


def inertia_summary(c, crit):
    """The inertia number I = gamma_dot d sqrt(rho_s / N) of the shear: the estimate the velocity was
    chosen by (V_sh over the profile's ramp) and the measured one (tillsim.inertia.inertia_report:
    the largest binned |dv_x/dy| in the driven layer and |dv_x/dz| in the fast band, bins of d)."""
    s = crit[-1]
    v = shear_velocity(s)
    ramp = inertia.profile_gradient(s["profile/y"], np.asarray(s["profile/vx"]) / v)
    d = 2.0 * float(np.mean(s["grains/radius"]))
    rep = inertia.inertia_report(crit, top_depth=1.5 * c["d"], y_range=fast_range(c), bin_width=c["d"], p=c["N"])
    return dict(shear_velocity_m_s=v, ramp_gradient_1_m=ramp,
                inertia_number_estimate=inertia.inertia_number(v * ramp, d, c["rho_s"], c["N"]), **rep)


def _positive(text):
    v = float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"{text}: must be a positive number of seconds")
    return v


def _positive_speed(text):
    v = float(text)
    if not v > 0 or not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text}: must be a positive speed in m/s")
    return v


def _non_negative(text):
    v = float(text)
    if not v >= 0 or not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text}: must be a gradient magnitude >= 0 in Pa/m")
    return v


def _friction(text):
    v = float(text)
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"{text}: must be a Coulomb coefficient >= 0 (0: frictionless)")
    return v


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--small", action="store_true", help="a few hundred grains, short times (CPU test)")
    ap.add_argument("--backend", default="auto", choices=("auto", "cpu", "cuda"))
    ap.add_argument("--tillsim", default=None, help="the program (default: TILLSIM_BIN or the build folders)")
    ap.add_argument("--workdir", default=str(ROOT), help="where input/ and output/ go (default: the repo)")
    ap.add_argument("--threads", type=int, default=None, help="OpenMP threads of the CPU backend")
    ap.add_argument("--grains", type=int, default=None)
    ap.add_argument("--t-shear", type=float, default=None, help="length of the shear stage (s)")
    ap.add_argument("--t-settle", type=float, default=None, help="length of the settling stage (s)")
    ap.add_argument("--t-consolidate", type=float, default=None,
                    help="longest consolidation (s; it stops earlier when the strain rate vanishes)")
    ap.add_argument("--fresh", action="store_true",
                    help="settle and consolidate again even if done (and delete an earlier shear stage's snapshots)")
    ap.add_argument("--no-fluid", action="store_true",
                    help="consolidate and shear without the pore-pressure grid")
    ap.add_argument("--dry-consolidation", action="store_true",
                    help="consolidate without the pore-pressure grid (the fluid and its buoyancy start with the shear)")
    ap.add_argument("--gradient", type=_non_negative, default=None, metavar="G",
                    help="impose dp/dx = -G (Pa/m) in the shear stage (water flows along +x, the margin); the "
                         "summary reports the Darcy flux at the margin against the far field")
    ap.add_argument("--v-shear", type=_positive_speed, default=None, metavar="V",
                    help="the fast band's velocity (m/s; default: chosen quasi-static, I = 5e-4 at the ramp; the "
                         "seed's 1.114e-2 gives I ~ 4e-3 and a warning)")
    ap.add_argument("--top-wall-mu", type=_friction, default=None, metavar="MU",
                    help="the top wall's Coulomb coefficient in the shear stage (default 0: frictionless; the "
                         "grains' 0.5 makes the x-fixed wall rub the driven layer, adding ~0.5 to its friction)")
    ap.add_argument("--mean-fraction", type=float, default=0.5, help="last fraction of the shear stage averaged")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--shear-max-wall", type=float, default=None,
                    help="stop the shear stage after this many wall-clock seconds (its snapshots so far are kept)")
    ap.add_argument("--resume", action="store_true",
                    help="continue the shear stage from its newest snapshot when there is one (a run in chunks, "
                         "e.g. with --shear-max-wall); the wall times add up")
    ap.add_argument("--until-critical", action="store_true",
                    help="end the shear stage at the critical state (friction and porosity steady over the last "
                         "critical_window s, tested every critical_check s), at the latest at t_shear")
    ap.add_argument("--critical-window", type=_positive, default=None, metavar="S",
                    help="length of the critical-state test's window in s of shear (full: 2.5, --small: 0.2); the "
                         "full run's porosity swings with a period of ~10 s, so a window of 10 s or more tests the "
                         "trend rather than the phase of a swing (docs/results/README.md)")
    ap.add_argument("--stage", default="all", choices=("all", "run", "plots"),
                    help="run: the simulations only (no matplotlib needed, e.g. on a GPU machine); "
                         "plots: figures and summary from the snapshots already in WORKDIR/output")
    args = ap.parse_args(argv)
    c = config(args.small, n=args.grains, t_shear=args.t_shear, t_settle=args.t_settle,
               t_consolidate=args.t_consolidate, critical_window=args.critical_window, v_sh=args.v_shear,
               gradient=args.gradient, fluid_consolidation=not (args.no_fluid or args.dry_consolidation),
               top_wall_mu=args.top_wall_mu)
    if args.no_fluid and c["gradient"]:
        ap.error("--gradient needs the pore fluid: leave out --no-fluid")
    os.makedirs(args.workdir, exist_ok=True)
    os.chdir(args.workdir)
    figs = os.path.join("output", "figures")
    os.makedirs(figs, exist_ok=True)
    os.makedirs("input", exist_ok=True)  # (a work dir restored from snapshots alone has none)
    shear_name = c["name"] + "-shear"
    times_path = os.path.join(figs, c["name"] + "-wall_time.json")
    series_path = os.path.join(figs, c["name"] + "-shear_series.json")
    if args.stage != "plots":
        earlier_shear(shear_name, args.resume, args.fresh)
        ex = executor(args)
        t0 = time.time()
        resuming = args.resume and bool(snapshot_paths(shear_name))
        consolidated = prepare(c, ex, args.fresh, check=not resuming)
        t1 = time.time()
        earlier = {}
        if resuming:
            start = last_snapshot(shear_name)
            if os.path.exists(times_path):
                with open(times_path) as f:
                    earlier = json.load(f)
        else:
            start = shear_input(c, consolidated, shear_name, c["t_shear"], gradient=(-c["gradient"], 0.0),
                                fluid=not args.no_fluid)
            if os.path.exists(series_path):  # a new shear: the record of an earlier one goes
                os.remove(series_path)
        stop = {}
        if args.until_critical:
            why, verdict = shear_until_critical(c, ex, start, shear_name, series_path, args.shear_max_wall)
            stop = dict(shear_stop=why, critical_state_test=verdict)
            print(f"shear_margin: the shear stage ended on: {why}")
        elif at_t_shear(c, float(tf.read(start)["time/t"])):
            print(f"shear_margin: the shear stage is already at t_shear = {c['t_shear']} s")
        else:
            ex(start, t_end=c["t_shear"], max_wall=args.shear_max_wall)
        t2 = time.time()
        # A shear continued on another machine adds its wall time to the total; the split by backend
        # keeps the GPU's seconds apart from the CPU's (a json without it was one backend's).
        by = dict(earlier.get("wall_time_shear_s_by_backend", {}))
        if earlier and not by:
            by[earlier.get("backend", args.backend)] = earlier.get("wall_time_shear_s", 0.0)
        st = read_status(shear_name) or {}  # the backend that ran (--backend auto names no card)
        used = st.get("backend", args.backend)
        by[used] = round(by.get(used, 0.0) + t2 - t1, 1)
        with open(times_path, "w") as f:
            json.dump(dict(wall_time_prepare_s=round(earlier.get("wall_time_prepare_s", 0.0) + t1 - t0, 1),
                           wall_time_shear_s=round(earlier.get("wall_time_shear_s", 0.0) + t2 - t1, 1),
                           wall_time_shear_s_by_backend=by,
                           shear_chunks=int(earlier.get("shear_chunks", 0)) + 1, backend=used, **stop), f)
        record_shear_series(c, shear_name, series_path)
        if args.stage == "run":
            print("shear_margin: simulations done; figures with --stage plots")
            return []
    with open(times_path) as f:
        times = json.load(f)
    consolidated = last_snapshot(c["name"] + "-consolidate")
    rows = record_shear_series(c, shear_name, series_path)
    return figures(c, shear_name, consolidated, times, args.mean_fraction, figs, rows)


def figures(c, shear_name, consolidated, times, mean_fraction, figs, rows):
    """The plots and the summary table of a finished run (matplotlib from here on)."""
    from tillsim import plots
    shear = Series(shear_name)
    out = []
    H = an.layer_height(shear.last())
    bins = (max(4, int(c["Ly"] / c["d"])), max(4, int(H / c["d"])))  # ~5 grains per bin and snapshot
    summ = summarise(c, shear, mean_fraction)
    crit_snaps = list(shear[len(shear) - summ["mean_over_snapshots"]:])  # Fig. 2 averages the summary's
    v_sh = shear_velocity(shear.last())
    out += plots.fig2_shear_margin(crit_snaps, v_sh, os.path.join(figs, c["name"] + "-fig2"),
                                   bins=bins, y_discontinuity=[c["y_d"], c["Ly"] - c["y_d"]])
    out += plots.stress_strain(shear, v_sh, os.path.join(figs, c["name"] + "-stress_strain"),
                               width=c["fast_width"], label="driven layer, over the fast band", t0=0.0)
    out += plots.porosity_time({"consolidation": Series(c["name"] + "-consolidate"), "shear": shear},
                               os.path.join(figs, c["name"] + "-porosity_time"))
    out += plots.profiles_with_depth(shear.last(), os.path.join(figs, c["name"] + "-profiles"), v_sh=v_sh,
                                     bins=12, y_range=fast_range(c))
    summ.update(grains=c["n"], fluid=an.has_fluid(shear.last()), **times, t_shear_s=float(shear.last()["time/t"]),
                shear_velocity_m_s=v_sh, shear_displacement_m=v_sh * float(shear.last()["time/t"]),
                shear_strain=v_sh * float(shear.last()["time/t"]) / an.layer_height(shear.last()),
                consolidated_with_fluid=an.has_fluid(tf.read(consolidated)),
                friction_driven_mean=float(np.nanmean([an.friction(x, width=c["fast_width"]) for x in crit_snaps])),
                friction_base_mean=float(np.nanmean([base_friction(c, x) for x in crit_snaps])),
                top_wall_mu=top_wall_mu(shear.last()),
                bulk_porosity_consolidated=an.bulk_porosity(tf.read(consolidated)),
                bulk_porosity_sheared=float(np.mean([an.bulk_porosity(x) for x in crit_snaps])))
    # critical state: the --until-critical test over the last critical_window s of the record
    summ["critical_state_test"] = critical_state(c, rows)
    summ["critical_state"] = summ["critical_state_test"]["critical"]
    summ["critical_state_windows"] = critical_state_history(c, rows)
    table = os.path.join(figs, c["name"] + "-summary.json")
    with open(table, "w") as f:
        json.dump(summ, f, indent=1)
        f.write("\n")
    out.append(table)
    print("shear_margin: wrote " + " ".join(out))
    brief = {k: summ[k] for k in ("shear_zone_thickness_m", "porosity_contrast", "wall_time_shear_s",
                                  "friction_driven_mean", "friction_base_mean", "top_wall_mu")}
    brief.update(shear_velocity_m_s=v_sh, inertia_number=summ["inertia"]["inertia_number"],
                 inertia_number_err=summ["inertia"]["inertia_number_err"])
    if "darcy_flux_margin" in summ:
        brief["darcy_flux_margin_over_far_field"] = summ["darcy_flux_margin"]["solved"]["margin_over_far_field"]
    print(json.dumps(brief))
    return out


def as_program(run_main, argv=None):
    """run_main(argv) as a program (this script's and pressure_gradient.py's): a refusal (SystemExit
    with a message) is one line on stderr and exit status 2; argparse's usage errors (2) and the
    other exit statuses (75, 3) pass through."""
    try:
        run_main(argv)
    except SystemExit as e:
        if isinstance(e.code, str):
            print(e.code, file=sys.stderr)
            return 2
        raise
    return 0


def cli(argv=None):
    return as_program(main, argv)


if __name__ == "__main__":
    sys.exit(cli())
