"""The seed's protocol in three stages, each a Simulation ready to write and run:

    import tillsim.stages as st
    sim = ...                                   # a Simulation with grains and material
    st.settle(sim, t_end=0.3, file_dt=0.05)     # under gravity onto the bottom plane, damped
    sim.run()
    cons = st.consolidate(last_snapshot(sim.name), "NAME-consolidate", sigma0=10e3, t_end=1.0, file_dt=0.05,
                          stop_rate=1e-2, stop_hold=0.05)
    cons.run()
    sh = st.shear(last_snapshot(cons.name), "NAME-shear", profile=([0.0], [0.01]), t_end=1.0, file_dt=0.05,
                  driven_depth=0.03, fixed_height=0.024, fluid=dict(cell=0.04, eta=2.08e-7))
    sh.run()

consolidate and shear start from a snapshot (Simulation.from_snapshot: grains, contact history,
wall motion and fluid state carried over; time from 0).
"""

import math

import numpy as np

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
                trim_margin=None):
    """Consolidation to rest from a settled snapshot: a stress-controlled top wall at sigma0 (Pa),
    placed wall_gap (m) above the highest grain, of mass wall_mass (kg; default the grains' mass),
    until the volumetric strain rate stays below stop_rate (1/s) for stop_hold (s), at the latest
    at t_end (s).  trim_margin (m): lower the domain top to that far above the wall.  Returns the
    Simulation (the damping of the snapshot is kept)."""
    sim = Simulation.from_snapshot(snapshot, name)
    sim.set_time(t_end=t_end, file_dt=file_dt)
    top = float(np.max(sim.x[:, 2] + sim.radius))
    gap = _non_negative("wall_gap", wall_gap)
    mass = float(np.sum(4.0 / 3.0 * math.pi * sim.radius ** 3) * sim.rho_s) if wall_mass is None else wall_mass
    sim.set_top_wall("stress", z=top + gap, mass=mass, sigma0=sigma0)
    sim.set_stop(rate=stop_rate, hold_time=stop_hold)
    if trim_margin is not None:
        sim.trim_domain_top(trim_margin)
    return sim


def shear(snapshot, name, profile, t_end, file_dt, driven_depth, fixed_height, free=None, fluid=None,
          trim_margin=None):
    """Shear from a consolidated snapshot: grains within driven_depth (m) below the top wall are
    DRIVEN with v_x(y) of profile = (y, vx) (m, m/s), those within fixed_height (m) of the bottom
    FIXED (FIXED wins where both apply; earlier flags are cleared), no damping, no stop criterion;
    the wall is kept.  free: a function of the grain positions [n, 3] giving the grains of the
    driven layer that stay free (e.g. near a velocity discontinuity).  fluid: set_fluid's keywords,
    with cell=(m) for a grid of about that cell size instead of grid=; None keeps the snapshot's
    fluid (none if it had none).  trim_margin (m): lower the domain top to that far above the wall
    first.  Returns the Simulation."""
    sim = Simulation.from_snapshot(snapshot, name)
    sim.set_time(t_end=t_end, file_dt=file_dt)
    x = sim.x
    z_top = sim.top_wall_z()
    flags = np.zeros(len(x), dtype=np.uint32)
    driven = x[:, 2] > z_top - _positive("driven_depth", driven_depth)
    if free is not None:
        driven &= ~np.asarray(free(x), dtype=bool)
    flags[driven] = FLAG_DRIVEN
    flags[x[:, 2] < sim.origin[2] + _positive("fixed_height", fixed_height)] = FLAG_FIXED
    sim.set_flags(flags)
    y, vx = profile
    sim.set_profile(y, vx)
    sim.set_material(E=sim.E, mu=sim.mu, rho_s=sim.rho_s, gamma_n=0.0)
    sim.remove_stop()
    if trim_margin is not None:
        sim.trim_domain_top(trim_margin)
    if fluid is not None:
        kw = dict(fluid)
        if "cell" in kw:
            kw["grid"] = sim.fluid_grid(kw.pop("cell"))
        sim.set_fluid(**kw)
    return sim
