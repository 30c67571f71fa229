"""sphere's binary files (python/sphere.py of sphere: readbin / writebin), read field by field in
the order and with the version rules of readbin; little-endian, no padding."""

import math
import os

import numpy as np

from ..builder import FLAG_DRIVEN, FLAG_FIXED, Simulation
from . import ImportFormatError, warn_unmapped

_PERIODIC = {0: (False, False), 1: (True, True), 2: (True, False)}  # sphere's `periodic`


class _Reader:
    def __init__(self, path):
        self.where = os.fspath(path)
        try:
            with open(self.where, "rb") as fh:
                self.buf = fh.read()
        except OSError as e:
            raise ImportFormatError(f"{self.where}: cannot read the file ({e.strerror or e})") from None
        self.pos = 0

    def take(self, field, dtype, count=1):
        dt = np.dtype(dtype).newbyteorder("<")
        n = dt.itemsize * int(count)
        if self.pos + n > len(self.buf):
            raise ImportFormatError(f"{self.where}: truncated in field '{field}' at byte {self.pos} (needs {n} bytes, "
                               f"{len(self.buf) - self.pos} left): not a complete sphere file")
        a = np.frombuffer(self.buf, dtype=dt, count=int(count), offset=self.pos)
        self.pos += n
        return a

    def one(self, field, dtype):
        return self.take(field, dtype)[0]

    def left(self):
        return len(self.buf) - self.pos


def read_sphere(path):
    """The fields of a sphere file as a dict of numpy arrays (readbin's names)."""
    r = _Reader(path)
    f = {}
    f["version"] = float(r.one("version", "f8"))
    f["nd"] = int(r.one("nd", "i4"))
    f["np"] = n = int(r.one("np", "u4"))
    v, nd = f["version"], f["nd"]
    if nd != 3 or not 0 < v < 100 or not math.isfinite(v):
        raise ImportFormatError(f"{r.where}: field 'nd' is {nd} (version {v!r}): not a 3-D sphere file")
    for k in ("time_dt", "time_current", "time_total", "time_file_dt"):
        f[k] = float(r.one(k, "f8"))
    f["time_step_count"] = int(r.one("time_step_count", "u4"))
    f["origo"], f["L"] = r.take("origo", "f8", 3), r.take("L", "f8", 3)
    f["num"] = r.take("num", "u4", 3)
    f["periodic"] = int(r.one("periodic", "i4"))
    f["adaptive"] = int(r.one("adaptive", "i4")) if v >= 2.14 else 0
    xr = r.take("x, radius", "f8", n * 4).reshape(n, 4)
    f["x"], f["radius"] = xr[:, :3], xr[:, 3]
    f["xyzsum"] = r.take("xyzsum", "f8", n * (3 if v >= 1.03 else 2))
    vf = r.take("vel, fixvel", "f8", n * 4).reshape(n, 4)
    f["vel"], f["fixvel"] = vf[:, :3], vf[:, 3]
    for k in ("force", "angpos", "angvel", "torque"):
        f[k] = r.take(k, "f8", n * 3).reshape(n, 3)
    for k in ("es_dot", "es", "ev_dot", "ev", "p"):
        f[k] = r.take(k, "f8", n)
    f["g"] = r.take("g", "f8", 3)
    for k in ("k_n", "k_t", "k_r") + (("E",) if v >= 2.13 else ()) + (
            "gamma_n", "gamma_t", "gamma_r", "mu_s", "mu_d", "mu_r", "gamma_wn", "gamma_wt", "mu_ws", "mu_wd", "rho"):
        f[k] = float(r.one(k, "f8"))
    f.setdefault("E", 0.0)
    f["contactmodel"] = int(r.one("contactmodel", "u4"))
    for k in ("kappa", "db", "V_b"):
        f[k] = float(r.one(k, "f8"))
    f["nw"] = nw = int(r.one("nw", "u4"))
    f["wmode"] = r.take("wmode", "i4", nw)
    wn = r.take("w_n, w_x", "f8", nw * 4).reshape(nw, 4)
    f["w_n"], f["w_x"] = wn[:, :3], wn[:, 3]
    wm = r.take("w_m, w_vel, w_force, w_sigma0", "f8", nw * 4).reshape(nw, 4)
    f["w_m"], f["w_vel"], f["w_force"], f["w_sigma0"] = wm.T
    f["w_sigma0_A"], f["w_sigma0_f"] = float(r.one("w_sigma0_A", "f8")), float(r.one("w_sigma0_f", "f8"))
    f["w_tau_x"] = float(r.one("w_tau_x", "f8")) if v >= 2.1 else 0.0
    f["lambda_bar"] = float(r.one("lambda_bar", "f8"))
    f["nb0"] = nb = int(r.one("nb0", "u4"))
    f["sigma_b"], f["tau_b"] = float(r.one("sigma_b", "f8")), float(r.one("tau_b", "f8"))
    r.take("bonds", "u4", 2 * nb)
    r.take("bonds_delta_n, _t, omega_n, _t", "f8", nb * 8)
    color = 4 * n if v >= 1.02 else 0
    f["fluid"] = r.left() != color
    if f["fluid"]:
        _read_fluid(r, f)
    if r.left() != color:
        raise ImportFormatError(f"{r.where}: {r.left()} bytes after field 'bonds' (or the fluid), expected {color} for "
                           "'color': damaged, or a layout this reader does not know")
    return f


def _read_fluid(r, f):
    v, n = f["version"], f["np"]
    if v < 2.0:
        raise ImportFormatError(f"{r.where}: fluid fields of a version {v} file (before 2.0) are not supported")
    f["cfd_solver"] = int(r.one("cfd_solver", "i4"))
    f["mu"] = float(r.one("mu", "f8"))
    nx, ny, nz = (int(c) for c in f["num"])
    cells = r.take("v_f, p_f, phi, dphi", "f8", nx * ny * nz * 6).reshape(nz, ny, nx, 6)  # z outermost
    f["v_f"], f["p_f"], f["phi"] = cells[..., :3], cells[..., 3], cells[..., 4]
    for k in ("rho_f", "p_mod_A", "p_mod_f", "p_mod_phi"):
        f[k] = float(r.one(k, "f8"))
    if v >= 2.12 and f["cfd_solver"] == 1:
        for k in ("bc_xn", "bc_xp", "bc_yn", "bc_yp"):
            f[k] = int(r.one(k, "i4"))
    for k in ("bc_bot", "bc_top", "free_slip_bot", "free_slip_top"):
        f[k] = int(r.one(k, "i4"))
    if v >= 2.11:
        f["bc_bot_flux"], f["bc_top_flux"] = float(r.one("bc_bot_flux", "f8")), float(r.one("bc_top_flux", "f8"))
    if v >= 2.15:
        f["p_f_constant"] = r.take("p_f_constant", "i4", nx * ny * nz).reshape(nz, ny, nx)
    if f["cfd_solver"] == 0:
        for k in ("gamma", "theta", "beta", "tolerance"):
            f[k] = float(r.one(k, "f8"))
        f["maxiter"], f["ndem"] = int(r.one("maxiter", "u4")), int(r.one("ndem", "u4"))
        for k in ("c_phi", "c_v", "dt_dem_fac"):
            f[k] = float(r.one(k, "f8"))
        r.take("f_d, f_p, f_v, f_sum", "f8", n * 12)
    elif f["cfd_solver"] == 1:
        f["tolerance"] = float(r.one("tolerance", "f8"))
        f["maxiter"], f["ndem"] = int(r.one("maxiter", "u4")), int(r.one("ndem", "u4"))
        f["c_phi"] = float(r.one("c_phi", "f8"))
        r.take("f_p", "f8", n * 3)
        f["beta_f"], f["k_c"] = float(r.one("beta_f", "f8")), float(r.one("k_c", "f8"))
    else:
        raise ImportFormatError(f"{r.where}: field 'cfd_solver' is {f['cfd_solver']} (sphere knows 0 and 1)")


def from_sphere(path, name=None):
    where = os.fspath(path)
    f = read_sphere(where)
    if f["periodic"] not in _PERIODIC:
        raise ImportFormatError(f"{where}: field 'periodic' is {f['periodic']} (sphere knows 0, 1, 2)")
    unmapped = []
    sim = Simulation(name or os.path.splitext(os.path.basename(where))[0].replace(".output", "-"))
    sim.set_domain(length=tuple(f["L"]), origin=tuple(f["origo"]), periodic=_PERIODIC[f["periodic"]])
    flags, vel = _flags(f, unmapped)
    sim.add_grains(f["x"], f["radius"], flags=flags, velocity=vel)
    sim.carried["grains/angular_velocity"] = np.array(f["angvel"])
    sim.carried["grains/angular_position"] = np.array(f["angpos"])
    sim.set_gravity(tuple(f["g"]))
    _material(sim, f, unmapped)
    _walls(sim, f, unmapped)
    if f["time_total"] > 0 and f["time_file_dt"] > 0:
        sim.set_time(t_end=f["time_total"], file_dt=f["time_file_dt"])
    if f["adaptive"]:
        unmapped.append("adaptive (the grid resized to the packing)")
    if f["nb0"]:
        unmapped.append(f"{f['nb0']} bonds")
    if f["fluid"]:
        _fluid(sim, f, unmapped)
    warn_unmapped(where, unmapped)
    return sim


def _flags(f, unmapped):
    """sphere's fixvel: 0 free, > 0 horizontal velocity held (vertical free), < 0 all held."""
    fixvel, vel = f["fixvel"], np.array(f["vel"])
    flags = np.zeros(f["np"], dtype=np.uint32)
    flags[fixvel < 0] = FLAG_FIXED
    held = fixvel > 0
    at_rest = held & (vel[:, 0] == 0) & (vel[:, 1] == 0)
    flags[at_rest] = FLAG_FIXED
    if at_rest.any():
        unmapped.append(f"vertical freedom of {int(at_rest.sum())} grains held horizontally at rest (fixvel > 0): "
                        "they are FIXED")
    moving = held & ~at_rest
    flags[moving] = FLAG_DRIVEN
    if moving.any():
        vx = vel[moving, 0]
        if np.ptp(vx) > 0 or np.any(vel[moving, 1] != 0):
            unmapped.append("different horizontal velocities of the held grains (DRIVEN at their mean v_x, v_y = 0)")
        f["driven_vx"] = float(np.mean(vx))
    return flags, vel


def _material(sim, f, unmapped):
    r_mean = float(np.mean(f["radius"]))
    E = f["E"]
    if not E > 0:
        E = f["k_n"] / (math.pi * r_mean)
        unmapped.append(f"the constant stiffness k_n = {f['k_n']:g} N/m (as E = k_n / (pi r_mean) = {E:g} Pa: "
                        "tillsim's stiffness grows with the radius)")
    mu = f["mu_d"]
    if f["mu_s"] != f["mu_d"]:
        unmapped.append(f"static friction mu_s = {f['mu_s']:g} (one friction coefficient: mu_d = {mu:g})")
    sim.set_material(E=E, mu=mu, rho_s=f["rho"], gamma_n=f["gamma_n"])
    for k in ("gamma_t", "gamma_r", "mu_r", "k_r", "gamma_wn", "gamma_wt", "kappa", "V_b"):
        if f[k] != 0:
            unmapped.append(f"{k} = {f[k]:g}")
    if (f["mu_ws"], f["mu_wd"]) != (mu, mu):
        unmapped.append(f"wall friction mu_ws, mu_wd = {f['mu_ws']:g}, {f['mu_wd']:g} (walls use mu)")
    if f["contactmodel"] != 2:
        unmapped.append(f"contactmodel {f['contactmodel']} (tillsim's law is sphere's model 2, elastic tangential)")


def _walls(sim, f, unmapped):
    sim.set_bottom_wall(True)  # sphere's lower boundary is a fixed wall
    if f["nw"] == 0:
        return
    if tuple(f["w_n"][0]) != (0.0, 0.0, -1.0):
        unmapped.append(f"wall 0 with normal {tuple(f['w_n'][0])} (tillsim's top wall faces -z)")
        return
    mode, z = int(f["wmode"][0]), float(f["w_x"][0])
    if mode == 0:
        sim.set_top_wall("fixed", z=z, mass=max(float(f["w_m"][0]), 1.0))
    elif mode in (1, 3):
        sim.set_top_wall("stress", z=z, mass=float(f["w_m"][0]), sigma0=float(f["w_sigma0"][0]),
                         sigma_amp=f["w_sigma0_A"], sigma_freq=f["w_sigma0_f"])
        if mode == 3:
            unmapped.append(f"the shear stress w_tau_x = {f['w_tau_x']:g} Pa of wall mode 3")
    elif mode == 2:
        sim.set_top_wall("velocity", z=z, mass=max(float(f["w_m"][0]), 1.0), velocity=float(f["w_vel"][0]))
    else:
        unmapped.append(f"wall mode {mode}")
        return
    sim.top_state = (float(f["w_vel"][0]), float(f["w_force"][0]))
    if f["nw"] > 1:
        unmapped.append(f"{f['nw'] - 1} lateral dynamic walls (tillsim's side walls are fixed planes)")


def _fluid(sim, f, unmapped):
    if f["cfd_solver"] != 1:
        unmapped.append("the Navier-Stokes fluid (cfd_solver 0; tillsim solves Darcy flow): no fluid grid")
        return
    grid = tuple(int(c) for c in f["num"])
    if min(grid) < 3:
        unmapped.append(f"the fluid grid {grid} (tillsim needs at least 3 cells per axis)")
        return
    top = f["p_f"][-1]
    side = []
    for a, (lo, hi) in enumerate(((f.get("bc_xn", 1), f.get("bc_xp", 1)), (f.get("bc_yn", 1), f.get("bc_yp", 1)))):
        if sim.periodic[a]:
            side.append("no-flow")
            continue
        if lo != hi or lo not in (0, 1):
            unmapped.append(f"side boundary conditions {'xy'[a]} ({lo}, {hi})")
        side.append("fixed-pressure" if lo == 0 else "no-flow")
    sim.set_fluid(grid=grid, eta=f["mu"], beta_f=f["beta_f"], k_c=f["k_c"], rho_f=f["rho_f"],
                  p_top=float(np.mean(top)), p_top_amp=f["p_mod_A"], p_top_freq=f["p_mod_f"],
                  tolerance=f["tolerance"], max_iter=max(1, f["maxiter"]), n_dem=max(1, f["ndem"]),
                  side_bc=tuple(side), p_initial=np.array(f["p_f"]))
    if np.ptp(top) > 0:
        unmapped.append(f"a non-uniform top pressure (p_top = its mean, {float(np.mean(top)):g} Pa)")
    if f["p_mod_phi"] != 0:
        unmapped.append(f"the phase p_mod_phi = {f['p_mod_phi']:g} of the top pressure")
    if f["bc_bot"] != 1:
        unmapped.append(f"bottom boundary condition bc_bot = {f['bc_bot']} (tillsim: no flow)")
    if f["bc_top"] != 0:
        unmapped.append(f"top boundary condition bc_top = {f['bc_top']} (tillsim: fixed pressure)")
    if np.any(f.get("p_f_constant", 0)):
        unmapped.append("cells of constant pressure (p_f_constant)")
    if f["c_phi"] != 1:
        unmapped.append(f"the porosity scaling c_phi = {f['c_phi']:g}")
