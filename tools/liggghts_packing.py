#!/usr/bin/env python3
"""The packing of `tillsim bench` as a tillsim input and as a LIGGGHTS 3.8 case, for timing both.

The packing is bench's (src/bench.cpp, bench_packing): a jittered simple-cubic lattice of spacing
0.995 d (about six contacts per grain), radii 0.01 m (1 +- 0.001), periodic x/y, a bottom plane, a
fixed top plane resting on the top layer, gravity, dt = 0.07 sqrt(m_min / k_max). The jitter comes
from numpy, so the positions are bench's in distribution, not in bits.
The contact model is tillsim's: linear springs k_n = k_t = E pi (r_i + r_j) / 2, written as LIGGGHTS'
hooke/stiffness with tangential history (the Coulomb-capped tangential spring), no damping, and the
same walls. LIGGGHTS' neighbour list uses a skin of `--skin` grain diameters, rebuilt when a grain
has moved half of it (neigh_modify delay 0 every 1 check yes), as tillsim's Verlet list does.

Writes OUT/bench.bin (run it: tillsim run OUT/bench.bin --backend cpu --output-dir DIR ...),
OUT/packing.data and OUT/in.bench (run it in OUT: liggghts -in in.bench, or mpirun -np 2 ...).

  python3 tools/liggghts_packing.py OUT [--grains 10000] [--steps 2000] [--skin 0.1]
"""
import argparse
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))
import tillsim.builder as tb  # noqa: E402


def lattice_shape(n):
    """bench's lattice_shape: nx = ny, nz about the cube root."""
    nz = max(4, round(math.cbrt(max(n, 64))))
    nx = max(4, math.ceil(math.sqrt(n / nz)))
    return nx, nz


def packing(n_target, seed):
    """Positions (m), radii (m), domain lengths (m) and the top plane's height (m)."""
    nx, nz = lattice_shape(n_target)
    ny = nx
    r = 0.01
    a = 0.995 * 2 * r
    jitter = 0.001 * 2 * r
    z_top = 0.995 * r + (nz - 1) * a + 0.995 * r
    length = (nx * a, ny * a, z_top + 2 * r)
    rng = np.random.default_rng(seed)
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    x = np.stack([(i.ravel() + 0.5) * a, (j.ravel() + 0.5) * a, 0.995 * r + k.ravel() * a], axis=1)
    x += jitter * rng.uniform(-1, 1, size=x.shape)
    radius = r * (1 + 0.001 * rng.uniform(-1, 1, size=len(x)))
    return x, radius, length, z_top


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="folder for bench.bin, packing.data and in.bench")
    ap.add_argument("--grains", type=int, default=10000, help="about this many grains (a full lattice)")
    ap.add_argument("--steps", type=int, default=2000, help="time steps of both runs")
    ap.add_argument("--skin", type=float, default=0.1, help="neighbour skin, grain diameters")
    ap.add_argument("--seed", type=int, default=12345)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    x, radius, length, z_top = packing(a.grains, a.seed)
    E, mu, rho = 7e8, 0.5, 2600.0
    r_min, r_max = radius.min(), radius.max()
    m_min = rho * 4 / 3 * math.pi * r_min**3
    k = E * math.pi * r_max  # tillsim's contact_stiffness E pi (r_i + r_j) / 2 of the largest pair
    dt = 0.07 * math.sqrt(m_min / k)

    sim = tb.Simulation("bench")
    sim.set_domain(length=length, periodic=(True, True))
    sim.add_grains(x, radius)
    sim.set_material(E=E, mu=mu, rho_s=rho)
    sim.set_bottom_wall(True)
    sim.set_top_wall(mode="fixed", z=z_top)
    sim.set_max_contacts(16)
    sim.set_time(t_end=a.steps * dt, file_dt=a.steps * dt, dt=dt)
    sim.write(os.path.join(a.out, "bench.bin"))

    with open(os.path.join(a.out, "packing.data"), "w") as f:
        f.write("tillsim bench packing (atom_style granular: id type diameter density x y z)\n\n")
        f.write(f"{len(x)} atoms\n1 atom types\n\n")
        for lo, hi, ax in zip((0, 0, 0), length, "xyz"):
            f.write(f"{lo:.17g} {hi:.17g} {ax}lo {ax}hi\n")
        f.write("\nAtoms\n\n")
        for n, (p, rr) in enumerate(zip(x, radius), start=1):
            f.write(f"{n} 1 {2 * rr:.17g} {rho:.17g} {p[0]:.17g} {p[1]:.17g} {p[2]:.17g}\n")

    # k_n: LIGGGHTS' hooke/stiffness takes one kn per type pair; tillsim's varies by 0.1 % with the
    # radii. The same wall model on the two planes.
    kn = E * math.pi * 0.01
    skin_m = a.skin * 2 * r_max
    with open(os.path.join(a.out, "in.bench"), "w") as f:
        f.write(f"""# tillsim bench packing in LIGGGHTS 3.8: linear springs with tangential history
atom_style      granular
atom_modify     map array
boundary        p p f
newton          off
communicate     single vel yes
units           si
read_data       packing.data
neighbor        {skin_m:.17g} bin
neigh_modify    delay 0 every 1 check yes
fix             m1 all property/global kn peratomtypepair 1 {kn:.17g}
fix             m2 all property/global kt peratomtypepair 1 {kn:.17g}
fix             m3 all property/global gamman peratomtypepair 1 0
fix             m4 all property/global gammat peratomtypepair 1 0
fix             m5 all property/global coefficientFriction peratomtypepair 1 {mu}
pair_style      gran model hooke/stiffness tangential history
pair_coeff      * *
timestep        {dt:.17g}
fix             gravi all gravity 9.81 vector 0.0 0.0 -1.0
fix             floor all wall/gran model hooke/stiffness tangential history primitive type 1 zplane 0.0
fix             lid all wall/gran model hooke/stiffness tangential history primitive type 1 zplane {z_top:.17g}
fix             integr all nve/sphere
thermo          1000
run             {a.steps}
""")
    print(f"{len(x)} grains, dt {dt:.6g} s, {a.steps} steps, skin {skin_m:.6g} m -> {a.out}")


if __name__ == "__main__":
    main()
