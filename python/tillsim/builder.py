"""A minimal builder of tillsim input files.

    from tillsim.builder import Simulation
    sim = Simulation("settle")
    sim.set_domain(length=(0.16, 0.16, 0.5), periodic=(True, True))
    sim.add_random_grains(1000, radius_mean=0.01, radius_rel_std=0.05, seed=1)
    sim.set_material(E=1e8, mu=0.5, rho_s=2600.0)
    sim.set_bottom_wall(True)
    sim.set_time(t_end=0.5, file_dt=0.05)
    sim.write()                       # -> input/settle.bin

Every setter checks its arguments (tillsim/_checks.py: numbers are numbers, never bool or str;
integers fit the dtype of their file section; ranges) and raises ValueError naming the parameter,
the value and what is allowed.
"""

import math
import os
import re

import numpy as np

from . import _checks
from . import _snapshot
from . import packing as _packing
from . import format as _fmt

_NAME_RE = re.compile(r"^[A-Za-z0-9._-]{1,200}$")
TOP_WALL_MODES = {"none": 0, "fixed": 1, "stress": 2, "velocity": 3}
FLAG_FIXED = _fmt.FLAG_FIXED
FLAG_DRIVEN = _fmt.FLAG_DRIVEN
_ROUNDING = 1e-9  # relative: a grain placed against the domain top may reach past it by rounding


# The argument checks (tillsim/_checks.py): every setter goes through them.
_finite = _checks.real
_positive = _checks.positive
_non_negative = _checks.non_negative
_bool = _checks.flag


def _triple(name, v, check):
    return _checks.reals(name, v, 3, check)


def _finite_array(name, v, shape):
    """v as a float array of the given shape (None: any length); ValueError naming name."""
    try:
        a = np.array(v, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers, not {type(v).__name__}") from None
    want = "[" + ", ".join("n" if s is None else str(s) for s in shape) + "]"
    if a.ndim != len(shape) or any(s is not None and a.shape[d] != s for d, s in enumerate(shape)):
        raise ValueError(f"{name} must have shape {want}, not {list(a.shape)}")
    if not np.all(np.isfinite(a)):
        k = int(np.argmax(~np.isfinite(a).reshape(len(a), -1).all(axis=1)))
        raise ValueError(f"{name} must be finite (row {k} is not)")
    return a


class Simulation:
    """An input file under construction (grains, domain, material, walls, time, profile)."""

    def __init__(self, name):
        if not isinstance(name, str) or not _NAME_RE.match(name) or name in (".", ".."):
            raise ValueError(f"name must be 1..200 characters from A-Z a-z 0-9 . _ -, not {name!r}")
        self.name = name
        self.origin = None
        self.length = None
        self.periodic = (True, True)
        self.x = np.zeros((0, 3))
        self.radius = np.zeros(0)
        self.flags = np.zeros(0, dtype=np.uint32)
        self.seed = 0
        self.E, self.mu, self.rho_s, self.gamma_n = 7e8, 0.5, 2600.0, 0.0
        self.gravity = (0.0, 0.0, -9.81)
        self.bottom_wall = True
        self.top = dict(mode=0, z=None, mass=1.0, sigma0=0.0, sigma_amp=0.0, sigma_freq=0.0, velocity=0.0, mu=None)
        self.t_end = None
        self.file_dt = None
        self.dt = None
        self.dt_eps = 0.07
        self.profile_y = np.zeros(0)
        self.profile_vx = np.zeros(0)
        self.stop = None
        self.max_contacts = 24
        self.fluid = None
        self.velocity = np.zeros((0, 3))
        self.top_state = (0.0, 0.0)  # top wall (vz m/s, grain force N): restart state, zero for a new wall
        self.carried = {}  # restart state of Simulation.from_snapshot: per-grain arrays, history, fluid cells
        self.carried_geometry = None  # (origin, length, grid) the carried fluid cells belong to

    # ---- geometry -------------------------------------------------------------------------
    def set_domain(self, length, origin=(0.0, 0.0, 0.0), periodic=(True, True)):
        """Box [origin, origin + length] (m); periodic = (x, y)."""
        length = _triple("length", length, _positive)
        origin = _triple("origin", origin, _finite)
        periodic = _checks.flags("periodic", periodic, 2)
        if len(self.profile_y):
            _checks.points("y", self.profile_y, _fmt.MAX_PROFILE_POINTS, origin[1], origin[1] + length[1])
        if len(self.radius):
            raise ValueError("length: set the domain before adding grains")
        self.origin, self.length, self.periodic = origin, length, periodic
        return self

    def _need_domain(self, what):
        if self.length is None:
            raise ValueError(f"{what}: call set_domain() first")

    def add_random_grains(self, n, radius_mean, radius_rel_std=0.05, distribution="uniform", seed=None,
                          z_range=None, placement="auto", max_attempts=500):
        """Place n non-overlapping grains at random in the domain (or in the slab z_range).

        Radii: 'uniform' (mean radius_mean, relative standard deviation radius_rel_std) or
        'lognormal' (same mean and relative standard deviation).  Grains keep clear of the
        non-periodic faces (and the bottom/top of z_range) by their radius.
        placement: 'random' (random sequential addition: each grain at a uniformly random free spot,
        found by rejection on a cell grid; not much beyond a volume fraction of 0.3), 'grow' (a
        random dense packing: radius growth from random centres with overlap relaxation,
        tillsim.packing; up to a volume fraction of about 0.6, 1e4 grains in seconds), 'lattice'
        (a random subset of the sites of a face-centred cubic lattice with sites >= 2 r_max apart,
        each grain jittered at random within the spare room; up to a volume fraction of about 0.7
        (r_mean/r_max)^3, but crystalline), or 'auto' (random below a volume fraction of 0.25, else
        or when random fails grow).  Raises ValueError naming n when the grains do not fit.
        """
        self._need_domain("add_random_grains")
        n = _checks.integer("n", n, 1, _fmt.WALL_PARTNER_BASE - 1 - len(self.radius),
                            note=f"fewer than {_fmt.WALL_PARTNER_BASE} grains in all: 32-bit grain ids")
        r_mean = _positive("radius_mean", radius_mean)
        rel = _non_negative("radius_rel_std", radius_rel_std)
        _checks.choice("distribution", distribution, ("uniform", "lognormal"))
        _checks.choice("placement", placement, ("auto", "random", "grow", "lattice"))
        max_attempts = _checks.integer("max_attempts", max_attempts, 1)
        if distribution == "uniform" and rel * math.sqrt(3.0) >= 1.0:
            raise ValueError(f"radius_rel_std must be < 1/sqrt(3) = 0.577 for a uniform distribution, not {rel}")
        if seed is None:
            seed = int(np.random.SeedSequence().entropy % (1 << 63))
        seed = _checks.integer("seed", seed, 0, section="meta/seed")
        o = np.array(self.origin, dtype=float)
        L = np.array(self.length, dtype=float)
        if z_range is None:
            z_lo, z_hi = o[2], o[2] + L[2]
        else:
            z_lo, z_hi = _checks.reals("z_range", z_range, 2)
            if not (o[2] <= z_lo < z_hi <= o[2] + L[2]):
                raise ValueError(f"z_range must satisfy {o[2]} <= z_min < z_max <= {o[2] + L[2]} (the domain), "
                                 f"not {z_range!r}")
        rng = np.random.default_rng(seed)
        if distribution == "uniform":
            r = r_mean * (1.0 + rel * math.sqrt(3.0) * rng.uniform(-1.0, 1.0, n))
        else:
            s2 = math.log1p(rel * rel)
            r = rng.lognormal(math.log(r_mean) - 0.5 * s2, math.sqrt(s2), n)
        r = np.sort(r)[::-1].copy()  # largest first: they are the hardest to place
        periodic = (self.periodic[0], self.periodic[1], False)
        lo = np.array([o[0], o[1], z_lo])
        hi = np.array([o[0] + L[0], o[1] + L[1], z_hi])
        for a in range(3):
            if not periodic[a] and hi[a] - lo[a] <= 2 * r[0]:
                axis = "xyz"[a]
                raise ValueError(f"radius_mean: the largest grain (r = {r[0]:.4g} m) does not fit along {axis}")

        per = np.array(periodic)
        volume_fraction = float(np.sum(4.0 / 3.0 * math.pi * r ** 3) / np.prod(hi - lo))
        placed = None
        if placement == "random" or (placement == "auto" and volume_fraction < 0.25):
            placed, k = self._place_random(r, o, L, lo, hi, per, rng, max_attempts)
            if placed is None and placement == "random":
                raise ValueError(f"n: could only place {k} of {n} grains (radius_mean {r_mean} m) without overlap "
                                 f"after {max_attempts} attempts each; reduce n or radius_mean, enlarge the domain, "
                                 "or use placement='lattice' or placement='grow'")
        if placed is None and placement == "lattice":
            placed = self._place_lattice(r, o, L, lo, hi, per, rng)
        elif placed is None:
            placed = _packing.grow_packing(r, lo, hi, per, rng, self.x, self.radius)
        if placed is None:
            raise ValueError(f"n: {n} grains (radius_mean {r_mean} m, volume fraction {volume_fraction:.2f}) "
                             f"do not fit in the domain without overlap ({placement} placement); reduce n or "
                             "radius_mean, or enlarge the domain")
        self._append(placed, r, np.zeros(n, dtype=np.uint32), np.zeros((n, 3)))
        self.seed = seed
        return self

    def _append(self, x, r, flags, velocity):
        self.x = np.concatenate([self.x, x])
        self.radius = np.concatenate([self.radius, r])
        self.flags = np.concatenate([self.flags, flags])
        self.velocity = np.concatenate([self.velocity, velocity])

    def add_grains(self, x, radius, flags=None, velocity=None):
        """Add grains of one's own packing: centres x [n, 3] (m), radius (m; one number or [n]),
        flags [n] (0, FLAG_FIXED, FLAG_DRIVEN; default 0) and velocity [n, 3] (m/s; default 0).
        Centres must lie inside the domain (periodic axes half-open [origin, origin + L)).  Overlaps
        are left to the program's start check.  Raises ValueError naming the parameter."""
        self._need_domain("add_grains")
        xa = _finite_array("x", x, (None, 3))
        n = len(xa)
        if n < 1:
            raise ValueError("x must hold at least one grain (shape [n, 3])")
        ra = _finite_array("radius", np.broadcast_to(np.asarray(radius, dtype=float), (n,)) if np.ndim(radius) == 0
                           else radius, (n,))
        if not np.all(ra > 0):
            raise ValueError(f"radius must be > 0, not {float(ra[np.argmin(ra)])!r} (grain {int(np.argmin(ra))})")
        fa = np.zeros(n, dtype=np.uint32)
        if flags is not None:
            fl = np.asarray(flags)
            if fl.shape != (n,) or fl.dtype.kind not in "biu":
                raise ValueError(f"flags must be {n} integers (one per grain), not an array of shape {list(fl.shape)} "
                                 f"and dtype {fl.dtype}")
            bad = (fl < 0) | (fl > (FLAG_FIXED | FLAG_DRIVEN))
            if np.any(bad):
                k = int(np.argmax(bad))
                raise ValueError(f"flags[{k}] is {int(fl[k])}: use 0, FLAG_FIXED ({FLAG_FIXED}) or FLAG_DRIVEN "
                                 f"({FLAG_DRIVEN})")
            fa = fl.astype(np.uint32)
        va = np.zeros((n, 3)) if velocity is None else _finite_array("velocity", velocity, (n, 3))
        o, L = np.array(self.origin), np.array(self.length)
        per = (self.periodic[0], self.periodic[1], False)
        for a in range(3):
            v = xa[:, a]
            out = (v < o[a]) | ((v >= o[a] + L[a]) if per[a] else (v > o[a] + L[a]))
            if np.any(out):
                k = int(np.argmax(out))
                hi = ")" if per[a] else "]"
                raise ValueError(f"x: grain {k} has {'xyz'[a]} = {v[k]!r} m, outside the domain [{o[a]}, "
                                 f"{o[a] + L[a]}{hi} of set_domain (move it inside or enlarge the domain)")
        self._append(xa, ra, fa, va)
        return self

    def set_flags(self, flags):
        """Replace every grain's flags (0, FLAG_FIXED, FLAG_DRIVEN), e.g. to clear the layers of a
        snapshot before flagging new ones.  flags: [n] integers or one integer for all grains."""
        n = len(self.radius)
        fl = np.asarray(flags)
        if fl.ndim == 0:
            fl = np.full(n, fl)
        if fl.shape != (n,) or fl.dtype.kind not in "biu" or np.any((fl < 0) | (fl > (FLAG_FIXED | FLAG_DRIVEN))):
            raise ValueError(f"flags must be {n} integers (one per grain) of 0, FLAG_FIXED ({FLAG_FIXED}), "
                             f"FLAG_DRIVEN ({FLAG_DRIVEN})")
        self.flags = fl.astype(np.uint32)
        return self

    def _existing_grid(self, o, csize, nc):
        grid = {}
        for i, p in enumerate(self.x):
            c = np.minimum(np.maximum(np.floor((p - o) / csize).astype(int), 0), nc - 1)
            grid.setdefault(tuple(int(v) for v in c), []).append(i)
        return grid

    def _place_random(self, r, o, L, lo, hi, per, rng, max_attempts):
        """Random sequential addition on a cell grid; (positions, n) or (None, number placed)."""
        n = len(r)
        cell = 2.0 * float(max(r.max(), self.radius.max() if len(self.radius) else 0.0))
        nc = np.maximum(1, np.floor(L / cell).astype(int))
        csize = L / nc
        xs = [p for p in self.x]
        rs = list(self.radius)
        grid = self._existing_grid(o, csize, nc)
        offsets = [(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)]

        def neighbours(c):
            out = set()
            for d in offsets:
                q = [c[a] + d[a] for a in range(3)]
                ok = True
                for a in range(3):
                    if per[a]:
                        q[a] %= nc[a]
                    elif not 0 <= q[a] < nc[a]:
                        ok = False
                if ok:
                    out.add(tuple(int(v) for v in q))
            return out

        placed = np.zeros((n, 3))
        for k in range(n):
            rk = r[k]
            a_lo = np.where(per, lo, lo + rk)
            a_hi = np.where(per, hi, hi - rk)
            for _ in range(max_attempts):
                p = a_lo + (a_hi - a_lo) * rng.random(3)
                for a in range(2):  # periodic axes: [o, o + L)
                    if per[a] and p[a] >= hi[a]:
                        p[a] = lo[a]
                c = tuple(int(v) for v in np.minimum(np.maximum(np.floor((p - o) / csize).astype(int), 0), nc - 1))
                idx = [j for q in neighbours(c) for j in grid.get(q, ())]
                if idx:
                    d = np.asarray([xs[j] for j in idx]) - p
                    for a in range(2):
                        if per[a]:
                            d[:, a] -= L[a] * np.round(d[:, a] / L[a])
                    rr = np.asarray([rs[j] for j in idx]) + rk
                    if np.any(np.einsum("ij,ij->i", d, d) < rr * rr):
                        continue
                break
            else:
                return None, k
            grid.setdefault(c, []).append(len(xs))
            xs.append(p)
            rs.append(rk)
            placed[k] = p
        return placed, n

    def _place_lattice(self, r, o, L, lo, hi, per, rng):
        """Jittered face-centred cubic lattice; positions or None when there are too few free sites.

        Sites are the points (i, j, k) of a grid with i + j + k even (FCC), the grid spacing h >=
        r_max * sqrt(2) on each axis (stretched to fit the box), so that sites are >= 2 r_max apart;
        each grain moves at random by at most half the spare distance between sites.
        """
        n = len(r)
        r_max = float(r.max())
        d = 2.0 * r_max * (1.0 + 1e-9)
        h_min = d / math.sqrt(2.0)
        levels, h, first = [], [], []
        for a in range(3):
            if per[a]:
                m = int(math.floor(L[a] / (2.0 * h_min)))
                if m < 1:
                    return None
                levels.append(2 * m)  # even: the FCC parity survives the periodic wrap
                h.append(L[a] / (2 * m))
                first.append(lo[a] + 0.25 * L[a] / m)
            else:
                span = hi[a] - lo[a] - 2.0 * r_max
                if span < 0:
                    return None
                q = int(math.floor(span / h_min)) + 1
                levels.append(q)
                h.append(span / (q - 1) if q > 1 else math.inf)
                first.append(lo[a] + r_max + (0.0 if q > 1 else 0.5 * span))
        idx = np.stack(np.meshgrid(*[np.arange(q) for q in levels], indexing="ij"), axis=-1).reshape(-1, 3)
        idx = idx[idx.sum(axis=1) % 2 == 0]
        hh = np.array(h)
        sites = np.array(first) + idx * np.where(np.isfinite(hh), hh, 0.0)
        # Nearest-site distance of the stretched lattice; half the spare room is the jitter radius.
        cand = [2 * hh[0], 2 * hh[1], 2 * hh[2], math.hypot(hh[0], hh[1]), math.hypot(hh[0], hh[2]),
                math.hypot(hh[1], hh[2])]
        d_min = min(c for c in cand if math.isfinite(c)) if any(math.isfinite(c) for c in cand) else math.inf
        jitter = min(0.5 * (d_min - d), r_max) if math.isfinite(d_min) else r_max
        reach = r_max + jitter
        if len(self.radius):  # drop sites where a jittered grain could touch an existing one
            keep = np.ones(len(sites), dtype=bool)
            for p, rp in zip(self.x, self.radius):
                dd = sites - p
                for a in range(2):
                    if per[a]:
                        dd[:, a] -= L[a] * np.round(dd[:, a] / L[a])
                keep &= np.einsum("ij,ij->i", dd, dd) >= (rp + reach) ** 2
            sites = sites[keep]
        if len(sites) < n:
            return None
        chosen = sites[rng.choice(len(sites), size=n, replace=False)]
        placed = chosen + rng.uniform(-1.0, 1.0, (n, 3)) * (jitter / math.sqrt(3.0))
        for a in range(3):
            if per[a]:
                placed[:, a] = lo[a] + np.mod(placed[:, a] - lo[a], L[a])
                placed[:, a] = np.where(placed[:, a] >= hi[a], lo[a], placed[:, a])
            else:  # clipping moves a grain towards its site: still clear of its neighbours
                placed[:, a] = np.clip(placed[:, a], lo[a] + r, hi[a] - r)
        return placed

    # ---- material, walls, time --------------------------------------------------------------
    def set_material(self, E=7e8, mu=0.5, rho_s=2600.0, gamma_n=0.0):
        """Young's modulus E (Pa), friction coefficient mu, grain density rho_s (kg/m^3), normal damping gamma_n (N s/m)."""
        self.E = _positive("E", E)
        self.mu = _non_negative("mu", mu)
        self.rho_s = _positive("rho_s", rho_s)
        self.gamma_n = _non_negative("gamma_n", gamma_n)
        return self

    def set_gravity(self, g=(0.0, 0.0, -9.81)):
        self.gravity = _triple("g", g, _finite)
        return self

    def set_bottom_wall(self, enabled=True):
        self.bottom_wall = _bool("enabled", enabled)
        return self

    def set_top_wall(self, mode="none", z=None, mass=1.0, sigma0=0.0, sigma_amp=0.0, sigma_freq=0.0, velocity=0.0,
                     mu=None):
        """Top wall: 'none', 'fixed', 'stress' (sigma0 + sigma_amp sin(2 pi sigma_freq t), Pa, integrated
        with its mass in kg) or 'velocity' (m/s).  z defaults to just above the highest grain when written.
        mu: the wall's own Coulomb coefficient of the grain-wall contact (>= 0, 0: frictionless;
        walls/top/mu); None: the grains' (set_material's mu, the section is not written)."""
        _checks.choice("mode", mode, tuple(TOP_WALL_MODES))
        zz = None if z is None else _finite("z", z)
        if zz is not None and self.origin is not None and not zz > self.origin[2]:
            raise ValueError(f"z must be above the domain bottom {self.origin[2]}, not {zz}")
        m = _finite("mass", mass)
        if mode == "stress" and not m > 0:
            raise ValueError(f"mass must be > 0 for a stress-controlled wall, not {m}")
        self.top = dict(mode=TOP_WALL_MODES[mode], z=zz, mass=m, sigma0=_finite("sigma0", sigma0),
                        sigma_amp=_finite("sigma_amp", sigma_amp), sigma_freq=_non_negative("sigma_freq", sigma_freq),
                        velocity=_finite("velocity", velocity),
                        mu=None if mu is None else _non_negative("mu", mu))
        self.top_state = (0.0, 0.0)  # a new wall starts at rest
        return self

    def set_top_wall_friction(self, mu):
        """The top wall's own Coulomb coefficient (>= 0, 0: frictionless), keeping the wall's mode,
        place and motion; None: the grains' (set_material's mu)."""
        self.top = dict(self.top, mu=None if mu is None else _non_negative("mu", mu))
        return self

    def set_time(self, t_end, file_dt, dt=None, dt_eps=0.07):
        """End time and snapshot interval (s); dt None chooses dt_eps*sqrt(m_min/k_max) when written."""
        self.t_end = _positive("t_end", t_end)
        self.file_dt = _positive("file_dt", file_dt)
        self.dt = None if dt is None else _positive("dt", dt)
        self.dt_eps = _checks.real("dt_eps", dt_eps, 0.0, 1.0, lo_open=True)  # about 0.07 is usual
        return self

    def set_profile(self, y, vx):
        """Piecewise-linear v_x(y) (m, m/s) imposed on DRIVEN grains; y strictly increasing."""
        self._need_domain("y")
        y_lo, y_hi = self.origin[1], self.origin[1] + self.length[1]
        ya = _checks.points("y", y, _fmt.MAX_PROFILE_POINTS, y_lo, y_hi, increasing=True)
        va = _checks.points("vx", vx, _fmt.MAX_PROFILE_POINTS)
        if len(va) != len(ya):
            raise ValueError(f"vx must have {len(ya)} points (as many as y), not {len(va)}")
        self.profile_y, self.profile_vx = ya, va
        return self

    def fix_grains_below(self, z):
        """Flag grains with centre z < z FIXED (a rough bottom layer). Returns the number flagged."""
        z = _finite("z", z)
        sel = self.x[:, 2] < z
        if not np.any(sel):
            raise ValueError(f"z: no grain has its centre below z = {z}")
        self.flags[sel] |= FLAG_FIXED
        return int(sel.sum())

    def drive_grains_above(self, z):
        """Flag grains with centre z > z DRIVEN (v_x follows the profile). Returns the number flagged."""
        z = _finite("z", z)
        sel = self.x[:, 2] > z
        if not np.any(sel):
            raise ValueError(f"z: no grain has its centre above z = {z}")
        self.flags[sel] |= FLAG_DRIVEN
        return int(sel.sum())

    def set_stop(self, rate, hold_time):
        """Stop once |volumetric strain rate| < rate (1/s) for hold_time (s)."""
        self.stop = (_positive("rate", rate), _non_negative("hold_time", hold_time))
        return self

    def remove_stop(self):
        """No stop criterion (the run goes to t_end)."""
        self.stop = None
        return self

    def set_max_contacts(self, n):
        """History slots per grain (1..256): each step a grain's contacts of the step before and its
        new ones must fit together, else the run stops with the contact overflow error."""
        self.max_contacts = _checks.integer("n", n, 1, 256, section="params/max_contacts")
        return self

    # ---- pore-pressure grid ---------------------------------------------------------------------
    def set_fluid(self, grid, eta=1e-3, beta_f=4.5e-10, k_c=1e-12, rho_f=1000.0, phi_min=0.1, phi_max=0.9,
                  p_top=0.0, p_top_amp=0.0, p_top_freq=0.0, gradient=(0.0, 0.0), tolerance=1e-8, max_iter=10000,
                  n_dem=1, side_bc=("no-flow", "no-flow"), max_unconverged=10, p_initial=None, porosity=None,
                  solver="chebyshev"):
        """Enable the Darcy pore-pressure grid (seed eq. 5; docs/format.md "Pore-pressure grid").

        grid = (nx, ny, nz) cells over the domain, each >= 3 and each cell at least one grain
        diameter wide (checked when writing). eta (Pa s), beta_f (1/Pa), k_c (m^2) > 0; rho_f
        (kg/m^3) >= 0; 0 < phi_min < phi_max < 1. Top Dirichlet p_top + p_top_amp sin(2 pi
        p_top_freq t) (Pa); gradient = imposed (dp/dx, dp/dy) in Pa/m; side_bc per non-periodic
        axis: "no-flow" or "fixed-pressure". p_initial: initial excess pressure (a number or a
        [nz, ny, nx] array; default p_top). porosity: a number or [nz, ny, nx] array held fixed
        (a rigid porous frame); None (default) takes the porosity from the grains. solver:
        "chebyshev" (default: Chebyshev-accelerated Jacobi, far fewer sweeps on stiff grids: 140
        against 1104 on 12 layers at D dt/h^2 = 20) or "jacobi" (plain Jacobi sweeps, the reference;
        faster only on very thin grids at extreme stiffness, e.g. 412 against 652 sweeps on 4
        layers at D dt/h^2 = 450, where the Dirichlet top makes most of the spectral gap and
        Chebyshev's row-sum bound of it is loose; `tillsim info` prints both estimates).
        """
        solvers = {"jacobi": 0, "chebyshev": 1}
        _checks.choice("solver", solver, tuple(solvers))
        f = dict(grid=_checks.integers("grid", grid, 3, 3, section="fluid/grid"),  # cells along x, y, z
                 eta=_positive("eta", eta), beta_f=_positive("beta_f", beta_f),
                 k_c=_positive("k_c", k_c), rho_f=_non_negative("rho_f", rho_f),
                 phi_min=_checks.real("phi_min", phi_min, 0.0, 1.0, True, True),
                 phi_max=_checks.real("phi_max", phi_max, 0.0, 1.0, True, True),
                 p_top=_finite("p_top", p_top), p_top_amp=_finite("p_top_amp", p_top_amp),
                 p_top_freq=_finite("p_top_freq", p_top_freq), tolerance=_positive("tolerance", tolerance))
        if not f["phi_min"] < f["phi_max"]:
            raise ValueError(f"phi_max must satisfy phi_min < phi_max < 1, not phi_min = {phi_min}, phi_max = {phi_max}")
        f["gradient"] = _checks.reals("gradient", gradient, 2)  # (dp/dx, dp/dy), Pa/m
        for name, v in (("max_iter", max_iter), ("n_dem", n_dem), ("max_unconverged", max_unconverged)):
            f[name] = _checks.integer(name, v, 1, section="fluid/" + name)
        codes = {"no-flow": 0, "fixed-pressure": 1}
        if isinstance(side_bc, str) or np.ndim(side_bc) != 1 or len(side_bc) != 2:
            raise ValueError(f"side_bc must be a pair of 'no-flow'/'fixed-pressure', not {side_bc!r}")
        f["side_bc"] = tuple(codes[_checks.choice(f"side_bc[{i}]", b, tuple(codes))] for i, b in enumerate(side_bc))
        f["solver"] = solvers[solver]
        shape = (f["grid"][2], f["grid"][1], f["grid"][0])

        def field(name, v, lo=None, hi=None):
            if v is None:
                return None
            a = np.array(v, dtype=np.float64)
            if a.ndim == 0:
                a = np.full(shape, float(a))
            if a.shape != shape:
                raise ValueError(f"{name} must be a number or an array of shape [nz, ny, nx] = {list(shape)}, "
                                 f"not {list(a.shape)}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be finite")
            if lo is not None and not (np.all(a >= lo) and np.all(a <= hi)):
                raise ValueError(f"{name} must lie in [phi_min, phi_max] = [{lo}, {hi}]")
            return a
        f["p_initial"] = field("p_initial", p_initial)
        f["porosity"] = field("porosity", porosity, f["phi_min"], f["phi_max"])
        self.fluid = f
        return self

    def _fluid_sections(self):
        f = self.fluid
        f64, i32 = np.float64, np.int32
        r_max = float(self.radius.max())
        for a, (n, L) in enumerate(zip(f["grid"], self.length)):
            if L / n < 2 * r_max:
                raise ValueError(f"grid: {n} cells along {'xyz'[a]} are {L / n} m wide, smaller than the largest "
                                 f"grain diameter {2 * r_max} m (use at most {int(L // (2 * r_max))})")
        shape = (f["grid"][2], f["grid"][1], f["grid"][0])
        p0 = f["p_initial"] if f["p_initial"] is not None else np.full(shape, f["p_top"])
        s = {
            "fluid/enabled": i32(1), "fluid/grid": np.array(f["grid"], dtype=i32),
            "fluid/eta": f64(f["eta"]), "fluid/beta_f": f64(f["beta_f"]), "fluid/k_c": f64(f["k_c"]),
            "fluid/rho_f": f64(f["rho_f"]), "fluid/phi_min": f64(f["phi_min"]), "fluid/phi_max": f64(f["phi_max"]),
            "fluid/p_top": f64(f["p_top"]), "fluid/p_top_amp": f64(f["p_top_amp"]),
            "fluid/p_top_freq": f64(f["p_top_freq"]), "fluid/gradient": np.array(f["gradient"], dtype=f64),
            "fluid/tolerance": f64(f["tolerance"]), "fluid/max_iter": i32(f["max_iter"]),
            "fluid/n_dem": i32(f["n_dem"]), "fluid/side_bc": np.array(f["side_bc"], dtype=i32),
            "fluid/max_unconverged": i32(f["max_unconverged"]),
            "fluid/fixed_porosity": i32(0 if f["porosity"] is None else 1), "fluid/unconverged": i32(0),
            "fluid/solver": i32(f["solver"]),
            "fluid/pressure": np.array(p0, dtype=f64),
        }
        if f["porosity"] is not None:
            s["fluid/porosity"] = np.array(f["porosity"], dtype=f64)
        return s

    def remove_fluid(self):
        """No pore-pressure grid (e.g. a dry stage from a snapshot that had one)."""
        self.fluid = None
        return self

    def fluid_grid(self, cell):
        """Cells (nx, ny, nz) of about `cell` m over the domain: floor(L / cell) per axis, at least 3."""
        self._need_domain("fluid_grid")
        cell = _positive("cell", cell)
        return tuple(max(3, int(L // cell)) for L in self.length)

    # ---- a later stage of a run -------------------------------------------------------------------
    @classmethod
    def from_snapshot(cls, path, name=None):
        """A new stage from a snapshot (or input file): its grains (positions, radii, flags, velocities,
        rotation), contact history, top wall (with its motion), fluid grid and state, material,
        domain, profile and stop rule.  Time starts again at t = 0: call set_time; any setter
        changes the rest (set_top_wall, set_fluid, set_profile, set_flags, set_material, ...).  The
        name defaults to the snapshot's.  Continuing the same run is `tillsim run SNAPSHOT`
        (tillsim.run.continue_run) instead."""
        return _snapshot.simulation_from_snapshot(cls, path, name)

    def trim_domain_top(self, margin):
        """Lower the domain top to `margin` (m) above the highest grain or the top wall, whichever is
        higher (fewer empty fluid cells above the layer); never raises it.  Returns the new height."""
        self._need_domain("trim_domain_top")
        margin = _non_negative("margin", margin)
        if not len(self.radius):
            raise ValueError("n: no grains yet (call add_random_grains or add_grains)")
        top = max(float(np.max(self.x[:, 2] + self.radius)), self.top_wall_z() if self.top["mode"] else 0.0)
        length = list(self.length)
        length[2] = min(length[2], top - self.origin[2] + margin)
        self.length = tuple(length)
        return length[2]

    def top_wall_z(self):
        """Where the top wall is written (m): the z of set_top_wall, else just above the highest grain
        (1e-3 mean radii, at most at the domain top), or the domain top when there is no wall."""
        self._need_domain("top_wall_z")
        domain_top = self.origin[2] + self.length[2]
        if self.top["z"] is not None:
            return self.top["z"]
        if not self.top["mode"]:
            return domain_top
        if not len(self.radius):
            raise ValueError("n: no grains yet (call add_random_grains or add_grains)")
        top_z = float(np.max(self.x[:, 2] + self.radius))
        if top_z > domain_top + _ROUNDING * self.length[2]:
            return top_z + 1e-3 * float(self.radius.mean())  # (sections() refuses it, naming set_domain)
        return min(top_z + 1e-3 * float(self.radius.mean()), domain_top)

    # ---- derived numbers and output -----------------------------------------------------------
    def critical_dt(self):
        """sqrt(m_min / k_max) with k_max = E pi r_max (docs/physics.md, 'Equations of motion')."""
        if not len(self.radius):
            raise ValueError("n: no grains yet (call add_random_grains)")
        m_min = 4.0 / 3.0 * math.pi * float(self.radius.min()) ** 3 * self.rho_s
        k_max = self.E * math.pi * float(self.radius.max())
        return math.sqrt(m_min / k_max)

    def sections(self):
        """The file's sections as {name: numpy array}."""
        self._need_domain("write")
        if not len(self.radius):
            raise ValueError("n: no grains yet (call add_random_grains)")
        if self.t_end is None:
            raise ValueError("t_end: call set_time(t_end, file_dt) first")
        n = len(self.radius)
        tz = self.top_wall_z()
        top_z = float(np.max(self.x[:, 2] + self.radius))
        if self.top["mode"] and self.top["z"] is None and top_z > self.origin[2] + (1 + _ROUNDING) * self.length[2]:
            raise ValueError(f"length: a grain reaches z = {top_z!r} m, above the domain top "
                             f"{self.origin[2] + self.length[2]!r} of set_domain, so the top wall cannot go above "
                             "the packing: enlarge length[2]")
        if self.top["mode"] and self.top["z"] is not None:
            if tz < float(np.max(self.x[:, 2])):
                raise ValueError(f"z: set_top_wall(z={tz!r}) is below the centre of the highest grain "
                                 f"({float(np.max(self.x[:, 2]))!r} m): raise it, or leave z out to place the wall on "
                                 "the packing")
            if tz > self.origin[2] + self.length[2]:
                raise ValueError(f"z: set_top_wall(z={tz!r}) is above the domain top "
                                 f"{self.origin[2] + self.length[2]!r} of set_domain: lower z or enlarge length[2]")
        dt = self.dt if self.dt is not None else self.dt_eps * self.critical_dt()
        f64, i32 = np.float64, np.int32
        s = {
            "meta/name": _fmt.name_array(self.name),
            "meta/seed": np.uint64(self.seed),
            "time/t": f64(0.0), "time/t_end": f64(self.t_end), "time/file_dt": f64(self.file_dt),
            "time/step": np.int64(0), "time/file_index": np.int64(0), "time/dt_eps": f64(self.dt_eps),
            "params/dt": f64(dt), "params/max_contacts": i32(self.max_contacts),
            "material/E": f64(self.E), "material/mu": f64(self.mu), "material/rho_s": f64(self.rho_s),
            "material/gamma_n": f64(self.gamma_n),
            "domain/origin": np.array(self.origin, dtype=f64), "domain/length": np.array(self.length, dtype=f64),
            "domain/periodic": np.array([int(p) for p in self.periodic], dtype=i32),
            "gravity": np.array(self.gravity, dtype=f64),
            "walls/bottom": i32(int(self.bottom_wall)),
            "walls/top/mode": i32(self.top["mode"]), "walls/top/z": f64(tz), "walls/top/vz": f64(0.0),
            "walls/top/mass": f64(self.top["mass"]), "walls/top/force": f64(0.0),
            "walls/top/sigma0": f64(self.top["sigma0"]), "walls/top/sigma_amp": f64(self.top["sigma_amp"]),
            "walls/top/sigma_freq": f64(self.top["sigma_freq"]), "walls/top/velocity": f64(self.top["velocity"]),
            **({} if self.top.get("mu") is None else {"walls/top/mu": f64(self.top["mu"])}),
            "profile/y": np.array(self.profile_y, dtype=f64), "profile/vx": np.array(self.profile_vx, dtype=f64),
            "stop/enabled": i32(1 if self.stop else 0),
            "stop/rate": f64(self.stop[0] if self.stop else 0.0),
            "stop/hold_time": f64(self.stop[1] if self.stop else 0.0),
            "stop/below_since": f64(-1.0),
            "grains/x": np.array(self.x, dtype=f64), "grains/radius": np.array(self.radius, dtype=f64),
            "grains/velocity": np.array(self.velocity, dtype=f64), "grains/angular_velocity": np.zeros((n, 3)),
            "grains/angular_position": np.zeros((n, 3)), "grains/force": np.zeros((n, 3)),
            "grains/torque": np.zeros((n, 3)),
            "grains/flags": np.array(self.flags, dtype=np.uint32), "grains/n_contacts": np.zeros(n, dtype=np.uint32),
            "history/offset": np.zeros(n + 1, dtype=np.uint64), "history/partner": np.zeros(0, dtype=np.uint32),
            "history/delta_t": np.zeros((0, 3)),
        }
        if self.fluid is not None:
            s.update(self._fluid_sections())
        s["walls/top/vz"], s["walls/top/force"] = f64(self.top_state[0]), f64(self.top_state[1])
        s.update(_snapshot.carried_sections(self, n))
        fixed = (s["grains/flags"] & FLAG_FIXED) != 0  # FIXED grains do not move (docs/physics.md)
        for name in ("grains/velocity", "grains/angular_velocity"):
            s[name] = np.where(fixed[:, None], 0.0, s[name])
        return s

    def write(self, path=None):
        """Write input/NAME.bin (or path); creates the folder. Returns the path written."""
        s = self.sections()
        if path is None:
            path = os.path.join("input", self.name + ".bin")
        d = os.path.dirname(os.fspath(path))
        if d:
            os.makedirs(d, exist_ok=True)
        return _fmt.write(path, s)

    def run(self, backend="auto", path=None, **kw):
        """Write the input (input/NAME.bin, or path) and run it with the tillsim program, streaming
        its progress (tillsim.run.run: tillsim=, output_dir=, t_end=, quiet=, threads=).  Returns the
        snapshot paths; raises tillsim.run.RunError with the program's message when it fails."""
        from .run import run_simulation
        return run_simulation(self, backend=backend, path=path, **kw)
