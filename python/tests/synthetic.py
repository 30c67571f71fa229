"""Synthetic snapshots with known answers for the analysis, plot and series tests."""
import numpy as np

import tillsim.format as tf


def lattice(n=(4, 4, 5), a=0.02, r=0.01, top_wall=True, fluid=None, t=0.0):
    """A simple-cubic lattice of n = (nx, ny, nz) grains, spacing a, radius r, in a periodic box
    of exactly n * a (porosity 1 - pi/6 when r = a/2); grain k at ((i+1/2) a, (j+1/2) a, (k+1/2) a).
    The top wall (stress mode) sits at nz * a.  fluid: (grid, extra sections) or None."""
    nx, ny, nz = n
    ii, jj, kk = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    x = (np.stack([ii, jj, kk], axis=-1).reshape(-1, 3) + 0.5) * a
    N = len(x)
    L = np.array([nx * a, ny * a, nz * a])
    s = {
        "meta/name": tf.name_array("syn"), "time/t": np.float64(t), "time/t_end": np.float64(10.0),
        "time/file_dt": np.float64(1.0), "material/E": np.float64(1e7), "material/mu": np.float64(0.5),
        "material/rho_s": np.float64(2600.0), "domain/origin": np.zeros(3), "domain/length": L,
        "domain/periodic": np.array([1, 1], dtype=np.int32), "gravity": np.array([0.0, 0.0, -9.81]),
        "walls/top/mode": np.int32(2 if top_wall else 0), "walls/top/z": np.float64(L[2]),
        "walls/top/vz": np.float64(0.0), "walls/top/force": np.float64(0.0),
        "grains/x": x, "grains/radius": np.full(N, r), "grains/velocity": np.zeros((N, 3)),
        "grains/force": np.zeros((N, 3)), "grains/flags": np.zeros(N, dtype=np.uint32),
    }
    if fluid is not None:
        grid = fluid
        gx, gy, gz = grid
        s.update({"fluid/enabled": np.int32(1), "fluid/grid": np.array(grid, dtype=np.int32),
                  "fluid/eta": np.float64(1e-3), "fluid/k_c": np.float64(1e-10),
                  "fluid/gradient": np.zeros(2), "fluid/pressure": np.zeros((gz, gy, gx)),
                  "fluid/porosity": np.full((gz, gy, gx), 0.4), "fluid/permeability": np.full((gz, gy, gx), 2e-12),
                  "fluid/grain_force": np.zeros((N, 3))})
    return s


def write_series(tmp_path, name, times, make=None):
    """Write snapshots NAME.outputNNNNN.bin (valid format files) at the given times; returns paths."""
    from tillsim.builder import Simulation
    sim = Simulation(name)
    sim.set_domain(length=(0.1, 0.1, 0.1))
    sim.add_random_grains(5, radius_mean=0.01, seed=1)
    sim.set_time(t_end=max(times) + 1.0, file_dt=1.0)
    base = sim.sections()
    paths = []
    for i, t in enumerate(times):
        s = dict(base)
        s["time/t"] = np.float64(t)
        s["time/file_index"] = np.int64(i + 1)
        if make:
            s.update(make(i, t))
        p = tmp_path / f"{name}.output{i:05d}.bin"
        tf.write(p, s)
        paths.append(str(p))
    return paths
