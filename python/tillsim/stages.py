"""The seed's protocol in three stages, each a Simulation ready to write and run:

    import tillsim.stages as st
    sim = ...                                   # a Simulation with grains and material
    st.settle(sim, t_end=0.3, file_dt=0.05)     # under gravity onto the bottom plane, damped
    sim.run()
    cons = st.consolidate(last_snapshot(sim.name), "NAME-consolidate", sigma0=10e3, t_end=1.0, file_dt=0.05,
                          stop_rate=1e-2, stop_hold=0.05)
    cons.run()
    sh = st.shear(last_snapshot(cons.name), "NAME-shear", profile=([0.0], [1.0]), t_end=1.0, file_dt=0.05,
                  driven_depth=0.03, fixed_height=0.024, fluid=dict(cell=0.04, eta=2.08e-7))
    sh.run()                                    # v_x = velocity * u: chosen quasi-static (tillsim.inertia)

consolidate and shear start from a snapshot (Simulation.from_snapshot: grains, contact history,
wall motion and fluid state carried over; time from 0).  consolidate(..., fluid=dict(cell=...))
consolidates with the pore-pressure grid, which shear then keeps.
"""

import math

import numpy as np

from . import inertia as _inertia
from .builder import FLAG_DRIVEN, FLAG_FIXED, Simulation, _positive, _non_negative


def settle(sim, t_end, file_dt, damping_ratio=0.2, reference_radius=None):
    """Settling under gravity onto the bottom plane, no top wall, with the normal damping
    gamma_n = damping_ratio * 2 sqrt(k m) (N s/m) of a contact between grains of reference_radius
    (m; default the mean radius): k = E pi r, m = 4/3 pi r^3 rho_s.  Returns sim."""
    ratio = _non_negative("damping_ratio", damping_ratio)
    if not len(sim.radius):
        raise ValueError("n: no grains yet (call add_random_grains or add_grains)")
    r = float(np.mean(sim.radius)) if reference_radius is None else _positive("reference_radius", reference_radius)
    m = 4.0 / 3.0 * math.pi * r ** 3 * sim.rho_s
    k = sim.E * math.pi * r
    sim.set_material(E=sim.E, mu=sim.mu, rho_s=sim.rho_s, gamma_n=ratio * 2.0 * math.sqrt(k * m))
    sim.set_bottom_wall(True)
    sim.set_top_wall("none")
    sim.set_time(t_end=t_end, file_dt=file_dt)
    return sim


def consolidate(snapshot, name, sigma0, t_end, file_dt, stop_rate, stop_hold, wall_gap=0.0, wall_mass=None,
                trim_margin=None, fluid=None):
    """Consolidation to rest from a settled snapshot: a stress-controlled top wall at sigma0 (Pa),
    placed wall_gap (m) above the highest grain, of mass wall_mass (kg; default the grains' mass),
    until the volumetric strain rate stays below stop_rate (1/s) for stop_hold (s), at the latest
    at t_end (s).  trim_margin (m): lower the domain top to that far above the wall.  fluid:
    set_fluid's keywords (cell=(m) for a grid of about that cell size instead of grid=, over the
    trimmed domain): consolidate with the pore-pressure grid, so that the buoyancy and the drained
    pore pressure are there from the start and a shear from this snapshot (shear) carries them on
    instead of switching them on.  Returns the Simulation (the damping of the snapshot is kept)."""
    sim = Simulation.from_snapshot(snapshot, name)
    sim.set_time(t_end=t_end, file_dt=file_dt)
    top = float(np.max(sim.x[:, 2] + sim.radius))
    gap = _non_negative("wall_gap", wall_gap)
    mass = float(np.sum(4.0 / 3.0 * math.pi * sim.radius ** 3) * sim.rho_s) if wall_mass is None else wall_mass
    sim.set_top_wall("stress", z=top + gap, mass=mass, sigma0=sigma0)
    sim.set_stop(rate=stop_rate, hold_time=stop_hold)
    if trim_margin is not None:
        sim.trim_domain_top(trim_margin)
    if fluid is not None:
        _set_fluid(sim, fluid, keep_grid=False)
    return sim


def _set_fluid(sim, fluid, keep_grid):
    """set_fluid(**fluid) with cell= (m) turned into a grid over the domain, or the grid the
    simulation has when keep_grid (its carried pressure and porosity belong to it)."""
    kw = dict(fluid)
    cell = kw.pop("cell", None)
    if "grid" not in kw:
        if keep_grid:
            kw["grid"] = sim.fluid["grid"]
        elif cell is None:
            raise ValueError("fluid: give cell= (m) or grid= (cells along x, y, z)")
        else:
            kw["grid"] = sim.fluid_grid(cell)
    sim.set_fluid(**kw)


def shear(snapshot, name, profile, t_end, file_dt, driven_depth, fixed_height, velocity=None, free=None, fluid=None,
          trim_margin=None, top_wall_mu=0.0):
    """Shear from a consolidated snapshot: grains within driven_depth (m) below the top wall are
    DRIVEN with v_x(y) = velocity * u(y), profile = (y, u) (m, and a shape with max |u| = 1), those
    within fixed_height (m) of the bottom FIXED (FIXED wins where both apply; earlier flags are
    cleared), no damping, no stop criterion; the wall is kept, frictionless by default.

    top_wall_mu: the top wall's Coulomb coefficient (walls/top/mu; None: the grains' mu).  0 by
    default: the wall only loads the layer normally, the DRIVEN layer shears it.  The wall does not
    move along x, so with friction it would rub the driven grains at about mu sigma_n: a force the
    imposed motion pays (it adds that much to the driven layer's friction, not to the base's) and a
    brake on the free grains of the top layer, neither of which belongs to the sheared till.

    velocity (m/s): None chooses the quasi-static one, inertia number I = gamma_dot d sqrt(rho_s / p)
    = inertia.INERTIA_TARGET (5e-4) with gamma_dot = velocity * max(steepest |du/dy|, 1 / free
    height) (tillsim.inertia), d the mean diameter and p the wall's sigma0 (or its load); a given
    velocity is used as given, with an InertiaWarning when its I >= 1e-3.  free: a function of the
    grain positions [n, 3] giving the grains of the driven layer that stay free (e.g. near a
    velocity discontinuity).  fluid: set_fluid's keywords, with cell=(m) for a grid of about that
    cell size instead of grid=; None keeps the snapshot's fluid (none if it had none).  A snapshot
    that has a pore-pressure grid (consolidated with the fluid) keeps it: its grid and domain, so
    that its pressure and porosity carry on (cell= and trim_margin are then not applied; grid=
    replaces it).  trim_margin (m): lower the domain top to that far above the wall first.  Returns
    the Simulation."""
    sim = Simulation.from_snapshot(snapshot, name)
    sim.set_time(t_end=t_end, file_dt=file_dt)
    x = sim.x
    z_top = sim.top_wall_z()
    depth, height = _positive("driven_depth", driven_depth), _positive("fixed_height", fixed_height)
    flags = np.zeros(len(x), dtype=np.uint32)
    driven = x[:, 2] > z_top - depth
    if free is not None:
        driven &= ~np.asarray(free(x), dtype=bool)
    flags[driven] = FLAG_DRIVEN
    flags[x[:, 2] < sim.origin[2] + height] = FLAG_FIXED
    sim.set_flags(flags)
    y, u = (np.asarray(a, dtype=float) for a in profile)
    if not len(u) or not np.max(np.abs(u)) == 1.0:
        raise ValueError(f"profile: the shape u of v_x = velocity * u must have max |u| = 1, not "
                         f"{float(np.max(np.abs(u))) if len(u) else 'no points'} (give the speed as velocity=, m/s)")
    gradient = _inertia.profile_gradient(y, u)
    free_height = max(z_top - depth - (sim.origin[2] + height), 2.0 * float(np.mean(sim.radius)))
    d, p = 2.0 * float(np.mean(sim.radius)), _confining_stress(sim)
    if velocity is None:
        if p is None:
            raise ValueError("velocity: the snapshot has no confining stress (a stress wall's sigma0 or a load on "
                             "the top wall) to choose a quasi-static velocity from: give velocity= (m/s)")
        velocity = _inertia.quasi_static_velocity(gradient, free_height, d, sim.rho_s, p)
    elif p is not None:  # (without a load on the layer there is no quasi-static bound to check)
        _inertia.check_velocity(_positive("velocity", velocity), gradient, free_height, d, sim.rho_s, p,
                                who=f"shear({name!r})")
    else:
        _positive("velocity", velocity)
    sim.set_profile(y, velocity * u)
    sim.set_material(E=sim.E, mu=sim.mu, rho_s=sim.rho_s, gamma_n=0.0)
    sim.set_top_wall_friction(top_wall_mu)
    sim.remove_stop()
    carried = sim.fluid is not None
    if trim_margin is not None and not carried:
        sim.trim_domain_top(trim_margin)
    if fluid is not None:
        _set_fluid(sim, fluid, keep_grid=carried)
    return sim


def _confining_stress(sim):
    """The wall's sigma0 (stress mode), else the grains' load on it over the area (Pa); None without
    either."""
    if sim.top["mode"] == 2 and sim.top["sigma0"] > 0:
        return sim.top["sigma0"]
    force = abs(sim.top_state[1]) if sim.top["mode"] else 0.0
    return force / (sim.length[0] * sim.length[1]) if force > 0 else None
