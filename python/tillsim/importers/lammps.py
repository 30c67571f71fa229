"""LAMMPS / LIGGGHTS data files (read_data, write_data) with atom_style sphere or granular:
Atoms lines `id type diameter density x y z [ix iy iz]`, Velocities lines `id vx vy vz wx wy wz`."""

import os
import re

import numpy as np

from ..builder import Simulation
from . import ImportFormatError, warn_unmapped

_HEADER = {"atoms": re.compile(r"^(\d+)\s+atoms$"), "types": re.compile(r"^(\d+)\s+atom types$"),
           "x": re.compile(r"^(\S+)\s+(\S+)\s+xlo\s+xhi$"), "y": re.compile(r"^(\S+)\s+(\S+)\s+ylo\s+yhi$"),
           "z": re.compile(r"^(\S+)\s+(\S+)\s+zlo\s+zhi$"), "tilt": re.compile(r"^(\S+)\s+(\S+)\s+(\S+)\s+xy\s+xz\s+yz$")}
_SECTIONS = ("Atoms", "Velocities", "Masses", "Ellipsoids", "Lines", "Triangles", "Bodies", "Bonds", "Angles",
             "Dihedrals", "Impropers", "Pair Coeffs", "PairIJ Coeffs", "Bond Coeffs", "Angle Coeffs")


def _numbers(where, line_no, text, n_min, n_max):
    words = text.split()
    if not n_min <= len(words) <= n_max:
        raise ImportFormatError(f"{where}: line {line_no}: {len(words)} columns, expected "
                           + (f"{n_min}" if n_min == n_max else f"{n_min} to {n_max}"))
    try:
        return [float(w) for w in words]
    except ValueError:
        raise ImportFormatError(f"{where}: line {line_no}: not a number in '{text.strip()}'") from None


def read_data(path):
    """{'header': {...}, 'Atoms': [(line, numbers)], 'Velocities': [...], 'style': str, 'other': [names]}."""
    where = os.fspath(path)
    try:
        with open(where) as fh:
            lines = fh.read().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise ImportFormatError(f"{where}: cannot read the file ({e})") from None
    out = dict(header={}, Atoms=[], Velocities=[], style=None, other=[])
    section = None
    for k, raw in enumerate(lines[1:], start=2):  # the first line is a title
        text = raw.split("#", 1)[0].strip()
        head = raw.strip()
        names = [s for s in _SECTIONS if head == s or head.startswith(s + " ") or head.startswith(s + "#")]
        if names:
            section = names[0]
            if section == "Atoms" and "#" in raw:
                out["style"] = raw.split("#", 1)[1].strip()
            elif section not in ("Atoms", "Velocities"):
                out["other"].append(section)
            continue
        if not text:
            continue
        if section is None:
            for key, rx in _HEADER.items():
                m = rx.match(text)
                if m:
                    out["header"][key] = m.groups()
                    break
        elif section in ("Atoms", "Velocities"):
            out[section].append((k, text))
    return out


def from_lammps_data(path, name=None, periodic=None):
    where = os.fspath(path)
    d = read_data(where)
    h = d["header"]
    for key, what in (("atoms", "'N atoms'"), ("x", "'xlo xhi'"), ("y", "'ylo yhi'"), ("z", "'zlo zhi'")):
        if key not in h:
            raise ImportFormatError(f"{where}: the header has no {what} line")
    if "tilt" in h and any(float(v) != 0 for v in h["tilt"]):
        raise ImportFormatError(f"{where}: 'xy xz yz': a triclinic box cannot be mapped (tillsim boxes are orthogonal)")
    if d["style"] not in (None, "sphere", "granular"):
        raise ImportFormatError(f"{where}: section 'Atoms # {d['style']}': atom_style {d['style']} has no diameter "
                           "column; write the file with atom_style sphere or granular")
    n = int(h["atoms"][0])
    if len(d["Atoms"]) != n:
        raise ImportFormatError(f"{where}: section 'Atoms' has {len(d['Atoms'])} lines, the header says {n} atoms")
    atoms = np.array([_numbers(where, k, t, 7, 10)[:7] for k, t in d["Atoms"]] if n else np.zeros((0, 7)))
    order = np.argsort(atoms[:, 0], kind="stable")
    atoms = atoms[order]
    ids = atoms[:, 0].astype(np.int64)
    lo = np.array([float(h[a][0]) for a in "xyz"])
    hi = np.array([float(h[a][1]) for a in "xyz"])
    diameter, density, x = atoms[:, 2], atoms[:, 3], atoms[:, 4:7]
    if n and not np.all(diameter > 0):
        k = int(np.argmin(diameter))
        raise ImportFormatError(f"{where}: section 'Atoms': atom {ids[k]} has diameter {diameter[k]} (point particles "
                           "cannot be mapped)")
    unmapped = []
    if periodic is None:
        periodic = (True, True)
        unmapped.append("periodicity (a data file does not store it: assumed periodic along x and y; pass periodic=)")
    sim = Simulation(name or os.path.splitext(os.path.basename(where))[0])
    sim.set_domain(length=tuple(hi - lo), origin=tuple(lo), periodic=periodic)
    for a in range(2):  # periodic axes hold [lo, hi): LAMMPS may write a coordinate equal to hi
        if sim.periodic[a]:
            x[:, a] = lo[a] + np.mod(x[:, a] - lo[a], hi[a] - lo[a])
    velocity = np.zeros((n, 3))
    spin = np.zeros((n, 3))
    if d["Velocities"]:
        v = np.array([_numbers(where, k, t, 7, 7) for k, t in d["Velocities"]])
        pos = {int(i): j for j, i in enumerate(ids)}
        missing = [int(i) for i in v[:, 0] if int(i) not in pos]
        if missing:
            raise ImportFormatError(f"{where}: section 'Velocities': atom {missing[0]} is not in section 'Atoms'")
        rows = np.array([pos[int(i)] for i in v[:, 0]], dtype=np.int64)
        velocity[rows] = v[:, 1:4]
        spin[rows] = v[:, 4:7]
    sim.add_grains(x, diameter / 2.0, velocity=velocity)
    sim.carried["grains/angular_velocity"] = spin
    rho = float(density[0]) if n else 2600.0
    if n and np.ptp(density) > 0:
        rho = float(np.sum(density * diameter ** 3) / np.sum(diameter ** 3))  # the mass-weighted density
        unmapped.append(f"per-atom density ({density.min():g} .. {density.max():g} kg/m^3: one rho_s = {rho:g}, "
                        "the mean by volume)")
    sim.set_material(E=sim.E, mu=sim.mu, rho_s=rho)
    if "types" in h and int(h["types"][0]) > 1:
        unmapped.append(f"atom types ({int(h['types'][0])}: tillsim has one material)")
    unmapped.append(f"material and walls (E, mu, damping, fix wall/gran are in the input script, not the data file: "
                    f"E = {sim.E:g} Pa, mu = {sim.mu:g}, a bottom wall at zlo; set_material, set_bottom_wall, "
                    "set_top_wall)")
    for s in sorted(set(d["other"])):
        unmapped.append(f"section '{s}'")
    warn_unmapped(where, unmapped)
    return sim
