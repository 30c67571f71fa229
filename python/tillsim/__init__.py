"""tillsim: DEM simulation of water-saturated glacial till (Python side).

Submodules:
    tillsim.format   reader/writer of the binary format (version 2, reads 1; docs/format.md), on numpy
    tillsim.builder  a minimal builder of input files (Simulation)
    tillsim.run      running the tillsim program (run, continue_run, RunError)
    tillsim.series   a run's snapshots as a lazy, memory-mapped series (Series); its run log (read_log)
    tillsim.analysis profiles, bulk quantities, stresses, fluid fields, eq. 6 stability
    tillsim.plots    the seed's Fig. 2 / Fig. 3 analogues and the usual curves (matplotlib, Agg)
    tillsim.sweep    one input per parameter combination, local runs or a SLURM job array
(run, series, analysis, plots and sweep are imported on demand: plots needs matplotlib.)
"""

from . import format  # noqa: F401  (tillsim.format.read / write / FormatError)
from .format import FormatError, read, write  # noqa: F401

__version__ = "0.1.0"
