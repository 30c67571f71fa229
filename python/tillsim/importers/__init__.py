"""Importers: a tillsim Simulation from another code's files.

    from tillsim.importers import from_sphere, from_lammps_data
    sim = from_sphere("sphere-run.output00042.bin")       # sphere's own binary files
    sim = from_lammps_data("packing.data")                 # LAMMPS / LIGGGHTS read_data files
    sim.set_time(t_end=1.0, file_dt=0.05); sim.write()

Each returns a tillsim.builder.Simulation (change anything with its setters before writing) and
names everything the file holds that has no counterpart in tillsim in one UnmappedWarning.
Command line: python -m tillsim.importers {sphere,lammps} FILE -o input/NAME.bin.
"""

import warnings

__all__ = ["ImportFormatError", "UnmappedWarning", "from_sphere", "from_lammps_data"]


class ImportFormatError(ValueError):
    """A file that cannot be read as the format it claims (one line naming the file and the field)."""


class UnmappedWarning(UserWarning):
    """What an imported file holds that tillsim does not model (all of it in one warning)."""


def warn_unmapped(path, items):
    if items:
        warnings.warn(f"{path}: not imported (no counterpart in tillsim): " + "; ".join(items), UnmappedWarning,
                      stacklevel=3)


def from_sphere(path, name=None):
    """A Simulation from a binary file of sphere (Anders Damsgaard's DEM code; its python/sphere.py
    readbin/writebin layout, versions 1.0 to 2.15, with or without the Darcy fluid)."""
    from .sphere import from_sphere as f
    return f(path, name)


def from_lammps_data(path, name=None, periodic=None):
    """A Simulation from a LAMMPS/LIGGGHTS read_data file (atom_style sphere or granular);
    periodic = (x, y): the file does not say (the input script's boundary command does)."""
    from .lammps import from_lammps_data as f
    return f(path, name, periodic)
