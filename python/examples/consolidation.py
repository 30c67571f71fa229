#!/usr/bin/env python3
"""The README example: ~2000 grains settle under gravity, then are consolidated under a
stress-controlled top wall until the packing is at rest (the engine's stop criterion).

    /usr/bin/python3 python/examples/consolidation.py [--backend auto|cpu|cuda] [--tillsim PATH]
        [--grains N] [--threads N] [--workdir DIR]

Writes, in the work dir (default: the repository), input/consolidation-settle.bin,
output/consolidation-settle.output*.bin, then input/consolidation.bin (the settled packing with
the wall) and output/consolidation.output*.bin.

Three choices make the consolidation end on the engine's rest criterion (docs/physics.md) instead
of at t_end:
- the grains start as a random packing grown in place at a volume fraction of 0.53, so settling is
  a short compaction rather than a fall of tens of centimetres;
- the contacts carry a normal viscous damping of ratio 0.2 (tillsim.stages.settle: gamma_n =
  0.2 * 2 sqrt(k m), a coefficient of restitution of about 0.5) in both stages: this dry packing
  stands for a water-saturated till, whose grains' collisions the pore water damps;
- the stress-controlled wall is as heavy as one layer of grains (its mass only integrates the
  stress boundary).  A wall as heavy as the whole packing (the stages' default) bounces on it with
  a period of ~20 ms that the contact damping hardly touches (a slow collective mode: its damping
  ratio is ~0.02), and the consolidation ran to t_end = 1 s with the wall still ringing;
and the rest test allows the grains GRAIN_FACTOR times the rate (see GRAIN_FACTOR below).  The
consolidation then stops on the criterion at t = 0.45 s (129,800 steps; settling and consolidation
~4 min on one CPU core); before, it ran to t_end = 1 s (290,000 steps, ~6 min on two cores).
"""
import argparse
import math
import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "python"))

import tillsim.builder as tb  # noqa: E402
import tillsim.stages as st  # noqa: E402
from tillsim.run import find_tillsim, last_snapshot, read_status  # noqa: E402

DAMPING_RATIO = 0.2  # of the contacts' normal vibration: restitution exp(-pi 0.2 / sqrt(1 - 0.04)) = 0.53
# The rest test's grain speed may be GRAIN_FACTOR times stop_rate * h: a grain held by two contacts
# can spin about the axis through them for ever (its contact points do not move, so nothing slides
# and nothing damps it); one such grain of 2000 carries ~4e-5 J, an rms speed of 2e-3 m/s over the
# packing's mass, after the rest of the packing has stopped.
GRAIN_FACTOR = 5


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", default="auto")
    ap.add_argument("--tillsim", default=None)
    ap.add_argument("--grains", type=int, default=2000)
    ap.add_argument("--threads", type=int, default=None, help="OpenMP threads of the CPU backend")
    ap.add_argument("--workdir", default=str(ROOT), help="where input/ and output/ go (default: the repository)")
    args = ap.parse_args(argv)
    try:
        tillsim = find_tillsim(args.tillsim)
    except FileNotFoundError as e:
        sys.exit(f"{e}: build it first (cmake --preset release && cmake --build --preset release)")
    os.makedirs(args.workdir, exist_ok=True)
    os.chdir(args.workdir)
    run = dict(backend=args.backend, tillsim=tillsim, threads=args.threads)

    # 1. A random packing at a volume fraction of 0.53 (grown in place: no long fall) in a periodic
    #    box, settling under gravity onto the bottom plane, damped.
    sim = tb.Simulation("consolidation-settle")
    height = args.grains * 4.0 / 3.0 * math.pi * 0.01 ** 3 / (0.53 * 0.16 * 0.16)
    sim.set_domain(length=(0.16, 0.16, height), periodic=(True, True))
    sim.add_random_grains(args.grains, radius_mean=0.01, radius_rel_std=0.05, distribution="uniform", seed=42,
                          placement="grow")
    # E two orders below quartz as in the seed paper, reduced once more to shorten the example.
    sim.set_material(E=1e8, mu=0.5, rho_s=2600.0)
    st.settle(sim, t_end=0.2, file_dt=0.1, damping_ratio=DAMPING_RATIO)
    sim.run(**run)

    # 2. Consolidate the settled packing under 20 kPa until it is at rest (the damping is kept).
    # The wall is as heavy as one layer of grains (its mass only integrates the stress boundary): a
    # wall as heavy as the whole packing bounces on it for the better part of a second.
    layer = 0.16 * 0.16 * 2 * 0.01 * (1 - 0.42) * 2600.0  # kg: one grain diameter of the packing
    cons = st.consolidate(last_snapshot(sim.name), "consolidation", sigma0=20e3, t_end=1.0, file_dt=0.05,
                          stop_rate=1e-3, stop_hold=0.05, wall_gap=0.002, wall_mass=layer)
    cons.run(**run, extra_args=("--stop-grain-factor", str(GRAIN_FACTOR)))
    status = read_status(cons.name) or {}
    print(f"consolidated packing: {last_snapshot(cons.name)} ({status.get('state', '?')} at t = "
          f"{float(status.get('time', 'nan')):.3g} s)")
    return status


if __name__ == "__main__":
    main()
