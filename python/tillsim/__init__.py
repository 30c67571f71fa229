"""tillsim: DEM simulation of water-saturated glacial till (Python side).

Submodules:
    tillsim.format   reader/writer of the binary format v1 (docs/format.md), on numpy
    tillsim.builder  a minimal builder of input files (Simulation)
"""

from . import format  # noqa: F401  (tillsim.format.read / write / FormatError)
from .format import FormatError, read, write  # noqa: F401

__version__ = "0.1.0"
