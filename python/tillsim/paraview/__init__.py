"""ParaView starting points for tillsim runs (scripts for pvpython/pvbatch; see view_run.py)."""
