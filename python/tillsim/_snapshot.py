"""Simulation.from_snapshot: a snapshot's settings as builder fields, its restart state as carried
sections (tillsim.builder writes them back unchanged unless a setter replaced what they belong to)."""

import numpy as np

from . import format as _fmt

# Restart state per grain ([N] or [N, 3]); padded with zeros for grains added later.
GRAIN_STATE = ("grains/angular_velocity", "grains/angular_position", "grains/force", "grains/torque",
               "grains/n_contacts", "fluid/grain_force")
# Restart state of the pore-pressure grid: kept while the grid and the domain stay as they were.
FLUID_STATE = ("fluid/pressure", "fluid/porosity", "fluid/dphi_dt", "fluid/permeability", "fluid/velocity",
               "fluid/unconverged")
HISTORY = ("history/offset", "history/partner", "history/delta_t")
_MODE_NAMES = {v: k for k, v in {"none": 0, "fixed": 1, "stress": 2, "velocity": 3}.items()}


def _f(s, name, default):
    return float(s[name]) if name in s else float(default)


def _i(s, name, default):
    return int(s[name]) if name in s else int(default)


def simulation_from_snapshot(cls, path, name):
    s = _fmt.read(path, mmap=False)
    sim = cls(_fmt.get_name(s) if name is None else name)
    sim.origin = tuple(float(v) for v in s["domain/origin"])
    sim.length = tuple(float(v) for v in s["domain/length"])
    sim.periodic = tuple(bool(v) for v in s.get("domain/periodic", (1, 1)))
    n = len(s["grains/radius"])
    sim.x = np.array(s["grains/x"], dtype=float)
    sim.radius = np.array(s["grains/radius"], dtype=float)
    sim.flags = np.array(s.get("grains/flags", np.zeros(n)), dtype=np.uint32)
    sim.velocity = np.array(s.get("grains/velocity", np.zeros((n, 3))), dtype=float)
    sim.seed = int(s.get("meta/seed", 0))
    sim.E, sim.mu, sim.rho_s = (float(s["material/" + k]) for k in ("E", "mu", "rho_s"))
    sim.gamma_n = _f(s, "material/gamma_n", 0.0)
    sim.gravity = tuple(float(v) for v in s.get("gravity", (0.0, 0.0, -9.81)))
    sim.bottom_wall = bool(_i(s, "walls/bottom", 1))
    mode = _i(s, "walls/top/mode", 0)
    sim.top = dict(mode=mode, z=_f(s, "walls/top/z", 0.0) if mode else None, mass=_f(s, "walls/top/mass", 1.0),
                   sigma0=_f(s, "walls/top/sigma0", 0.0), sigma_amp=_f(s, "walls/top/sigma_amp", 0.0),
                   sigma_freq=_f(s, "walls/top/sigma_freq", 0.0), velocity=_f(s, "walls/top/velocity", 0.0),
                   mu=_f(s, "walls/top/mu", 0.0) if "walls/top/mu" in s else None)
    sim.top_state = (_f(s, "walls/top/vz", 0.0), _f(s, "walls/top/force", 0.0))
    sim.file_dt = _f(s, "time/file_dt", 0.0)  # t_end stays unset: a new stage calls set_time
    dt = _f(s, "params/dt", 0.0)
    sim.dt = dt if dt > 0 else None
    sim.dt_eps = _f(s, "time/dt_eps", 0.07)
    sim.profile_y = np.array(s.get("profile/y", np.zeros(0)), dtype=float)
    sim.profile_vx = np.array(s.get("profile/vx", np.zeros(0)), dtype=float)
    if _i(s, "stop/enabled", 0):
        sim.stop = (_f(s, "stop/rate", 0.0), _f(s, "stop/hold_time", 0.0))
    sim.max_contacts = _i(s, "params/max_contacts", 24)
    sim.carried = {k: np.array(s[k]) for k in GRAIN_STATE + HISTORY if k in s}
    if _i(s, "fluid/enabled", 0):
        sim.fluid = _fluid_settings(s)
        sim.carried.update({k: np.array(s[k]) for k in FLUID_STATE if k in s})
        sim.carried_geometry = (sim.origin, sim.length, sim.fluid["grid"])
    return sim


def _fluid_settings(s):
    """The set_fluid dictionary of a snapshot's fluid/ sections (their format defaults when absent)."""
    f = dict(grid=tuple(int(v) for v in s["fluid/grid"]))
    for k, d in (("eta", 1e-3), ("beta_f", 4.5e-10), ("k_c", 1e-12), ("rho_f", 1000.0), ("phi_min", 0.1),
                 ("phi_max", 0.9), ("p_top", 0.0), ("p_top_amp", 0.0), ("p_top_freq", 0.0), ("tolerance", 1e-8)):
        f[k] = _f(s, "fluid/" + k, d)
    f["gradient"] = tuple(float(v) for v in s.get("fluid/gradient", (0.0, 0.0)))
    for k, d in (("max_iter", 10000), ("n_dem", 1), ("max_unconverged", 10), ("solver", 0)):
        f[k] = _i(s, "fluid/" + k, d)
    f["side_bc"] = tuple(int(v) for v in s.get("fluid/side_bc", (0, 0)))
    f["p_initial"] = None
    f["porosity"] = np.array(s["fluid/porosity"]) if _i(s, "fluid/fixed_porosity", 0) else None
    return f


def _padded(a, n):
    """A per-grain array extended with zero rows to n grains."""
    if len(a) >= n:
        return a
    return np.concatenate([a, np.zeros((n - len(a),) + a.shape[1:], dtype=a.dtype)])


def carried_sections(sim, n):
    """The restart state of sim.carried that still applies to sim (n grains): per-grain state and
    history (extended for added grains), and the fluid cells while the fluid grid and domain are the
    ones they were computed on (a given p_initial or fixed porosity replaces its field)."""
    c = sim.carried
    out = {k: _padded(c[k], n) for k in GRAIN_STATE if k in c and (sim.fluid or not k.startswith("fluid/"))}
    if "history/offset" in c:
        off = c["history/offset"]
        out["history/offset"] = np.concatenate([off, np.full(n + 1 - len(off), off[-1], dtype=off.dtype)])
        out["history/partner"], out["history/delta_t"] = c["history/partner"], c["history/delta_t"]
    f = sim.fluid
    if f is not None and sim.carried_geometry == (sim.origin, sim.length, f["grid"]):
        for k in FLUID_STATE:
            if k in c and not (k == "fluid/pressure" and f["p_initial"] is not None) \
                    and not (k == "fluid/porosity" and f["porosity"] is not None):
                out[k] = c[k]
    return out
