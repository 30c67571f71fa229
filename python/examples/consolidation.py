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
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "python"))

import numpy as np  # noqa: E402

import tillsim.builder as tb  # noqa: E402
import tillsim.format as tf  # noqa: E402


def find_tillsim(given):
    for cand in [given, os.environ.get("TILLSIM_BIN"), ROOT / "build" / "bin" / "tillsim",
                 ROOT / "build-ci" / "bin" / "tillsim"]:
        if cand and pathlib.Path(cand).exists():
            return str(cand)
    sys.exit("tillsim program not found: build it first (cmake --preset release && cmake --build --preset release)")


def run(tillsim, path, backend):
    cmd = [tillsim, "run", str(path), "--backend", backend]
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, cwd=ROOT)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", default="auto")
    ap.add_argument("--tillsim", default=None)
    ap.add_argument("--grains", type=int, default=2000)
    args = ap.parse_args()
    tillsim = find_tillsim(args.tillsim)
    os.chdir(ROOT)

    # 1. Random loose packing in a periodic box, settling under gravity onto the bottom plane.
    sim = tb.Simulation("consolidation-settle")
    sim.set_domain(length=(0.16, 0.16, 0.9), periodic=(True, True))
    sim.add_random_grains(args.grains, radius_mean=0.01, radius_rel_std=0.05, distribution="uniform", seed=42)
    # E two orders below quartz as in the seed paper, reduced once more to shorten the example.
    sim.set_material(E=1e8, mu=0.5, rho_s=2600.0)
    sim.set_bottom_wall(True)
    sim.set_time(t_end=0.6, file_dt=0.1)
    settle = sim.write()
    run(tillsim, settle, args.backend)

    # 2. Consolidate the settled packing under 20 kPa until the strain rate vanishes.
    last = sorted(pathlib.Path("output").glob("consolidation-settle.output*.bin"))[-1]
    s = tf.read(last)
    top = float(np.max(s["grains/x"][:, 2] + s["grains/radius"]))
    s = dict(s)
    mass = float(np.sum(4.0 / 3.0 * np.pi * s["grains/radius"] ** 3) * 2600.0)
    updates = {
        "meta/name": np.frombuffer(b"consolidation", dtype=np.uint8),
        "time/t": np.float64(0.0), "time/step": np.int64(0), "time/file_index": np.int64(0),
        "time/t_end": np.float64(1.0), "time/file_dt": np.float64(0.05),
        "walls/top/mode": np.int32(2), "walls/top/z": np.float64(top + 0.002), "walls/top/vz": np.float64(0.0),
        "walls/top/mass": np.float64(mass), "walls/top/force": np.float64(0.0),
        "walls/top/sigma0": np.float64(20e3),
        "stop/enabled": np.int32(1), "stop/rate": np.float64(1e-3), "stop/hold_time": np.float64(0.05),
        "stop/below_since": np.float64(-1.0),
    }
    s.update(updates)
    tf.write("input/consolidation.bin", s)
    run(tillsim, "input/consolidation.bin", args.backend)
    subprocess.run([tillsim, "info", str(sorted(pathlib.Path("output").glob("consolidation.output*.bin"))[-1])],
                   check=True)


if __name__ == "__main__":
    main()
