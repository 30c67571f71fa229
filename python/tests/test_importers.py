"""tillsim.importers: sphere's .bin files (written here byte by byte after sphere.py's writebin,
version 2.15) and LAMMPS/LIGGGHTS data files (a fixture written by LIGGGHTS' write_data:
tests/data/liggghts_packing.in makes it)."""
import os
import pathlib
import re
import struct
import subprocess
import sys
import warnings

import numpy as np
import pytest

import tillsim.format as tf
from tillsim.builder import FLAG_DRIVEN, FLAG_FIXED
from tillsim.importers import ImportFormatError, UnmappedWarning, from_lammps_data, from_sphere

DATA = pathlib.Path(__file__).resolve().parent / "data"
PY = pathlib.Path(__file__).resolve().parents[1]


def sphere_bytes(x, radius, vel, fixvel, num=(3, 3, 4), fluid=True, version=2.15, mu_s=0.5):
    """A sphere file as writebin writes it: every field in its order, f64 'd', i32 'i', u32 'I'."""
    n = len(radius)
    L = (0.1, 0.1, 0.2)
    out = [struct.pack("<d", version), struct.pack("<iI", 3, n)]
    out.append(struct.pack("<ddddI", 1e-5, 0.5, 2.0, 0.1, 5))          # time dt, current, total, file_dt, count
    out.append(struct.pack("<3d3d3I", 0, 0, 0, *L, *num))                 # origo, L, num
    out.append(struct.pack("<II", 1, 0))                                  # periodic, adaptive
    for i in range(n):
        out.append(struct.pack("<4d", *x[i], radius[i]))
    out.append(struct.pack(f"<{3 * n}d", *np.zeros(3 * n)))               # xyzsum
    for i in range(n):
        out.append(struct.pack("<4d", *vel[i], fixvel[i]))
    for k in range(4):                                                    # force, angpos, angvel, torque
        out.append(struct.pack(f"<{3 * n}d", *(np.full(3 * n, 0.25) if k == 2 else np.zeros(3 * n))))
    out.append(struct.pack(f"<{5 * n}d", *np.zeros(5 * n)))               # es_dot, es, ev_dot, ev, p
    out.append(struct.pack("<3d", 0, 0, -9.81))
    out.append(struct.pack("<4d", 1.16e9, 1.16e9, 0, 7e8))                # k_n, k_t, k_r, E
    out.append(struct.pack("<3d", 0.1, 0, 0))                             # gamma_n, gamma_t, gamma_r
    out.append(struct.pack("<3d", mu_s, 0.5, 0))                          # mu_s, mu_d, mu_r
    out.append(struct.pack("<4d", 0, 0, 0.5, 0.5))                        # gamma_wn, gamma_wt, mu_ws, mu_wd
    out.append(struct.pack("<d", 2600.0) + struct.pack("<I", 2) + struct.pack("<3d", 0, 0, 0))  # rho, model, capillary
    out.append(struct.pack("<I", 1) + struct.pack("<i", 1))               # nw, wmode (stress)
    out.append(struct.pack("<4d", 0, 0, -1, 0.15))                        # w_n, w_x
    out.append(struct.pack("<4d", 3.0, -0.01, 4.0, 2e4))                  # w_m, w_vel, w_force, w_sigma0
    out.append(struct.pack("<3d", 0, 0, 0))                               # sigma0_A, sigma0_f, tau_x
    out.append(struct.pack("<dIdd", 1.0, 0, np.inf, np.inf))              # lambda_bar, nb0, sigma_b, tau_b
    if fluid:
        nx, ny, nz = num
        out.append(struct.pack("<id", 1, 2.08e-7))                        # cfd_solver (Darcy), mu
        for z in range(nz):
            for y in range(ny):
                for xi in range(nx):
                    out.append(struct.pack("<6d", 0, 0, 0, 100.0 * z + 10.0 * y + xi, 0.4, 0.0))
        out.append(struct.pack("<4d", 1000.0, 0, 0, 0))                   # rho_f, p_mod_A, _f, _phi
        out.append(struct.pack("<4i", 1, 1, 1, 1))                        # bc_xn, xp, yn, yp (Neumann)
        out.append(struct.pack("<4i", 1, 0, 1, 1))                        # bc_bot, bc_top, free slip
        out.append(struct.pack("<2d", 0, 0))                              # bc fluxes
        out.append(struct.pack(f"<{nx * ny * nz}i", *np.zeros(nx * ny * nz, dtype=int)))
        out.append(struct.pack("<dIId", 1e-8, 5000, 10, 1.0))             # tolerance, maxiter, ndem, c_phi
        out.append(struct.pack(f"<{3 * n}d", *np.zeros(3 * n)))           # f_p
        out.append(struct.pack("<2d", 4.5e-10, 3.5e-13))                  # beta_f, k_c
    out.append(struct.pack(f"<{n}i", *range(n)))                          # color
    return b"".join(out)


def grains():
    x = np.array([[0.02, 0.02, 0.011], [0.05, 0.05, 0.05], [0.08, 0.02, 0.1], [0.05, 0.08, 0.13]])
    vel = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, -0.2], [0.01, 0.0, 0.0], [0.0, 0.0, 0.0]])
    return x, np.full(4, 0.01), vel, np.array([-1.0, 0.0, 1.0, 1.0])


def test_sphere_file_with_darcy_fluid(tmp_path):
    x, r, vel, fixvel = grains()
    p = tmp_path / "run.output00005.bin"
    p.write_bytes(sphere_bytes(x, r, vel, fixvel, mu_s=0.6))
    with pytest.warns(UnmappedWarning) as w:
        sim = from_sphere(p)
    assert len(w) == 1
    msg = str(w[0].message)
    assert "static friction mu_s = 0.6" in msg and "vertical freedom of 1 grains" in msg
    np.testing.assert_array_equal(sim.x, x)
    np.testing.assert_array_equal(sim.radius, r)
    assert list(sim.flags) == [FLAG_FIXED, 0, FLAG_DRIVEN, FLAG_FIXED]
    s = sim.sections()
    np.testing.assert_array_equal(s["grains/velocity"][1], [0.1, 0.0, -0.2])
    assert np.all(s["grains/angular_velocity"][1] == 0.25) and np.all(s["grains/angular_velocity"][0] == 0)
    assert list(s["domain/length"]) == [0.1, 0.1, 0.2] and list(s["domain/periodic"]) == [1, 1]
    assert float(s["material/E"]) == 7e8 and float(s["material/mu"]) == 0.5 and float(s["material/gamma_n"]) == 0.1
    assert int(s["walls/top/mode"]) == 2 and float(s["walls/top/z"]) == 0.15 and float(s["walls/top/sigma0"]) == 2e4
    assert float(s["walls/top/mass"]) == 3.0 and float(s["walls/top/vz"]) == -0.01
    assert float(s["time/t_end"]) == 2.0 and float(s["time/file_dt"]) == 0.1
    assert list(s["fluid/grid"]) == [3, 3, 4] and float(s["fluid/eta"]) == 2.08e-7 and int(s["fluid/n_dem"]) == 10
    assert float(s["fluid/k_c"]) == 3.5e-13 and float(s["fluid/beta_f"]) == 4.5e-10
    assert s["fluid/pressure"][2, 1, 0] == 210.0  # [z, y, x]
    tf.write(tmp_path / "in.bin", s)


def test_sphere_file_without_fluid_and_the_older_layout(tmp_path):
    x, r, vel, fixvel = grains()
    p = tmp_path / "dry.bin"
    p.write_bytes(sphere_bytes(x, r, vel, np.zeros(4), fluid=False))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # everything maps: no warning
        sim = from_sphere(p, name="dry")
    assert sim.fluid is None and sim.name == "dry" and not sim.flags.any()


def test_sphere_damaged_files_name_the_field(tmp_path):
    x, r, vel, fixvel = grains()
    good = sphere_bytes(x, r, vel, fixvel)
    (tmp_path / "cut.bin").write_bytes(good[:200])
    with pytest.raises(ImportFormatError, match=r"cut\.bin: truncated in field 'x, radius' at byte 120"):
        from_sphere(tmp_path / "cut.bin")
    (tmp_path / "long.bin").write_bytes(good + b"\0" * 4)
    with pytest.raises(ImportFormatError, match=r"long\.bin: .*bytes after field"):
        from_sphere(tmp_path / "long.bin")


def test_liggghts_data_file():
    path = DATA / "liggghts_packing.data"
    with pytest.warns(UnmappedWarning, match=r"periodicity .*atom types \(2.*material and walls"):
        sim = from_lammps_data(path)
    assert len(sim.radius) == 64 and np.all(sim.radius == 0.01) and sim.rho_s == 2600.0
    assert sim.length == (0.1, 0.1, 0.2) and sim.periodic == (True, True)
    first = [float(v) for v in open(path).read().split("Atoms")[1].split()[4:7]]
    np.testing.assert_array_equal(sim.x[0], first)  # atom 1
    np.testing.assert_allclose(sim.velocity[0], [1e-3, 0.0, -0.2062], rtol=1e-12)
    sim.set_time(t_end=0.1, file_dt=0.05)
    with pytest.warns(UnmappedWarning) as w:
        assert "periodicity" not in str(from_lammps_data(path, periodic=(True, False)) and w[0].message)
    tf.check_schema(sim.sections())


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("64 atoms", "65 atoms"), r"section 'Atoms' has 64 lines, the header says 65 atoms"),
    (lambda t: t.replace("ylo yhi\n", "ylo yhi\n0 0 0 xy xz yz\n").replace("0 0 0 xy", "0.1 0 0 xy"),
     r"triclinic"),
    (lambda t: t.replace("\nAtoms\n", "\nAtoms # atomic\n"), r"atom_style atomic has no diameter"),
    (lambda t: re.sub(r"\n1 2 [^\n]*", "\n1 2 0.02 2600 0.01 0.01", t, count=1),
     r"bad\.data: line 12: 6 columns, expected 7 to 10"),
    (lambda t: t.replace("zlo zhi", "zz"), r"no 'zlo zhi' line"),
])
def test_bad_data_files_name_the_line(tmp_path, edit, message):
    p = tmp_path / "bad.data"
    p.write_text(edit((DATA / "liggghts_packing.data").read_text()))
    with pytest.raises(ImportFormatError, match=message):
        from_lammps_data(p)


def test_command_line(tmp_path):
    x, r, vel, fixvel = grains()
    (tmp_path / "s.bin").write_bytes(sphere_bytes(x, r, vel, fixvel))
    env = dict(os.environ, PYTHONPATH=str(PY))
    run = [sys.executable, "-m", "tillsim.importers"]
    p = subprocess.run(run + ["sphere", str(tmp_path / "s.bin"), "-o", str(tmp_path / "input" / "mig.bin")],
                       capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stderr
    assert tf.get_name(tf.read(tmp_path / "input" / "mig.bin")) == "mig" and "warning: " in p.stderr
    p = subprocess.run(run + ["lammps", str(DATA / "liggghts_packing.data"), "-o", str(tmp_path / "l.bin")],
                       capture_output=True, text=True, env=env)
    assert p.returncode == 2 and p.stderr.strip().splitlines()[-1].startswith("error: t_end: give --t-end")
    p = subprocess.run(run + ["sphere", str(DATA / "liggghts_packing.data"), "-o", str(tmp_path / "x.bin")],
                       capture_output=True, text=True, env=env)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "liggghts_packing.data" in p.stderr
