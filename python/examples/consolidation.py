#!/usr/bin/env python3
"""The README example: ~2000 grains settle under gravity, then are consolidated under a
stress-controlled top wall until the volumetric strain rate vanishes.

    /usr/bin/python3 python/examples/consolidation.py [--backend auto|cpu|cuda] [--tillsim PATH]

Writes input/consolidation-settle.bin, output/consolidation-settle.output*.bin, then
input/consolidation.bin (the settled packing with the wall) and output/consolidation.output*.bin.
"""
import argparse
import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "python"))

import tillsim.builder as tb  # noqa: E402
import tillsim.stages as st  # noqa: E402
from tillsim.run import find_tillsim, last_snapshot  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", default="auto")
    ap.add_argument("--tillsim", default=None)
    ap.add_argument("--grains", type=int, default=2000)
    args = ap.parse_args()
    try:
        tillsim = find_tillsim(args.tillsim)
    except FileNotFoundError as e:
        sys.exit(f"{e}: build it first (cmake --preset release && cmake --build --preset release)")
    os.chdir(ROOT)

    # 1. Random loose packing in a periodic box, settling under gravity onto the bottom plane.
    sim = tb.Simulation("consolidation-settle")
    sim.set_domain(length=(0.16, 0.16, 0.9), periodic=(True, True))
    sim.add_random_grains(args.grains, radius_mean=0.01, radius_rel_std=0.05, distribution="uniform", seed=42)
    # E two orders below quartz as in the seed paper, reduced once more to shorten the example.
    sim.set_material(E=1e8, mu=0.5, rho_s=2600.0)
    st.settle(sim, t_end=0.6, file_dt=0.1, damping_ratio=0.0)
    sim.run(backend=args.backend, tillsim=tillsim)

    # 2. Consolidate the settled packing under 20 kPa until the strain rate vanishes.
    cons = st.consolidate(last_snapshot(sim.name), "consolidation", sigma0=20e3, t_end=1.0, file_dt=0.05,
                          stop_rate=1e-3, stop_hold=0.05, wall_gap=0.002)
    cons.run(backend=args.backend, tillsim=tillsim)
    print("consolidated packing:", last_snapshot(cons.name))


if __name__ == "__main__":
    main()
