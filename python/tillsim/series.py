"""A run's snapshots as a lazy series.

    from tillsim.series import Series
    s = Series("shear")                  # output/shear.output*.bin, nothing read yet
    len(s), s.times                      # s.times reads only the time/t section of each file
    snap = s[3]; s[-1]; s.last()         # {section name: read-only numpy view}, memory-mapped
    s.at_time(2.5)                       # the snapshot nearest to t = 2.5 s
    for snap in s[::10]: ...             # slices give a Series again

    from tillsim.series import read_log
    log = read_log("output/shear.log.tsv")   # the run log: {column: numpy array}
    log["t"], log["ke_trans"], log.units["wall_stress"]  # -> arrays, "Pa"

Files are read with ``tillsim.format.read`` (memory-mapped); the most recently read snapshots
are kept (``cache`` of them, default 4).
"""

import bisect
import os

import numpy as np

from . import format as _fmt
from .run import snapshot_paths

__all__ = ["Series", "RunLog", "read_log", "log_path"]


def log_path(name, output_dir="output"):
    """output_dir/NAME.log.tsv, the run log ``tillsim run`` writes."""
    return os.path.join(os.fspath(output_dir), f"{name}.log.tsv")


class RunLog(dict):
    """The columns of a run log, {name: 1-d numpy array} (``step`` and ``fluid_sweeps`` as int64,
    the others float64; NaN where the program had no value), in file order; ``units`` maps each
    name to its unit ("s", "J", "-", ...), ``path`` is the file read."""

    def __init__(self, columns, units, path):
        super().__init__(columns)
        self.units = dict(units)
        self.path = path

    @property
    def rows(self):
        """The number of rows (``len(log)`` counts the columns, as for any dict)."""
        return len(next(iter(self.values()))) if self else 0

    def __repr__(self):
        return f"RunLog({self.path!r}, {self.rows} rows: {', '.join(self.keys())})"


_INT_COLUMNS = ("step", "fluid_sweeps")


def read_log(path):
    """The run log ``output/NAME.log.tsv`` (a path, or a simulation name looked up in output/) as a
    RunLog.  Its header line names the columns with their units in brackets (``t[s]``); rows are
    tab-separated numbers (docs/outputs.md lists the columns).  A last line without its newline (cut
    short by a crash) is ignored.  ValueError naming the file and line on anything else."""
    path = os.fspath(path)
    if not os.path.exists(path) and os.sep not in path and not path.endswith(".tsv"):
        path = log_path(path)
    with open(path, encoding="ascii") as f:
        lines = f.read().split("\n")
    # The program writes whole lines; a last one without its newline was cut short by a crash.
    lines = lines[:-1]
    if not lines:
        raise ValueError(f"{path}: empty: not a tillsim run log")
    header = lines[0].split("\t")
    rows = [line.split("\t") for line in lines[1:] if line.strip()]
    names, units = [], {}
    for h in header:
        name, bracket, unit = h.partition("[")
        if not bracket or not unit.endswith("]") or not name:
            raise ValueError(f"{path}: header column {h!r} is not NAME[UNIT]: not a tillsim run log")
        names.append(name)
        units[name] = unit[:-1]
    for i, r in enumerate(rows):
        if len(r) != len(names):
            raise ValueError(f"{path}: line {i + 2} has {len(r)} fields, the header {len(names)}")
    try:
        table = np.array(rows, dtype=np.float64).reshape(len(rows), len(names))
    except ValueError as e:
        raise ValueError(f"{path}: a field is not a number ({e})") from None
    cols = {n: (table[:, k].astype(np.int64) if n in _INT_COLUMNS else table[:, k]) for k, n in enumerate(names)}
    return RunLog(cols, units, path)


class Series:
    """Snapshots output/NAME.outputNNNNN.bin (or an explicit list of paths), oldest first."""

    def __init__(self, name=None, output_dir="output", paths=None, cache=4, verify=False):
        if paths is None:
            if name is None:
                raise ValueError("name: give a simulation name or a list of paths")
            paths = snapshot_paths(name, output_dir)
            if not paths:
                raise FileNotFoundError(f"name: no snapshots {name}.output*.bin in {output_dir}")
        self.paths = [os.fspath(p) for p in paths]
        self.name = name
        self._cache = {}
        self._cache_n = int(cache)
        self._verify = verify
        self._times = None

    def __len__(self):
        return len(self.paths)

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    def read(self, i):
        """Snapshot i as {section: array} (memory-mapped; cached)."""
        p = self.paths[i]
        if p not in self._cache:
            if len(self._cache) >= self._cache_n > 0:
                self._cache.pop(next(iter(self._cache)))
            s = _fmt.read(p, verify=self._verify)
            if self._cache_n <= 0:
                return s
            self._cache[p] = s
        return self._cache[p]

    def __getitem__(self, i):
        if isinstance(i, slice):
            return Series(self.name, paths=self.paths[i], cache=self._cache_n, verify=self._verify)
        if isinstance(i, (int, np.integer)):
            n = len(self)
            if not -n <= i < n:
                raise IndexError(f"snapshot index {i} out of range (the series has {n})")
            return self.read(int(i) % n)
        raise TypeError(f"index a Series with an integer or a slice, not {type(i).__name__}")

    def last(self):
        return self[-1]

    def first(self):
        return self[0]

    @property
    def times(self):
        """Simulated time of each snapshot (s), read once from the files' time/t sections."""
        if self._times is None:
            self._times = np.array([float(_fmt.read(p, verify=False, check=False)["time/t"]) for p in self.paths])
        return self._times

    def index_at(self, t, mode="nearest"):
        """Index of the snapshot nearest to t ('nearest'), the last at or before t ('before'), or the
        first at or after t ('after'); ValueError when t lies outside for 'before'/'after'."""
        ts = self.times
        if mode == "nearest":
            return int(np.argmin(np.abs(ts - t)))
        if mode == "before":
            k = bisect.bisect_right(list(ts), t) - 1
            if k < 0:
                raise ValueError(f"t: no snapshot at or before t = {t} s (the first is at {ts[0]} s)")
            return k
        if mode == "after":
            k = bisect.bisect_left(list(ts), t)
            if k >= len(ts):
                raise ValueError(f"t: no snapshot at or after t = {t} s (the last is at {ts[-1]} s)")
            return k
        raise ValueError(f"mode must be 'nearest', 'before' or 'after', not {mode!r}")

    def at_time(self, t, mode="nearest"):
        return self[self.index_at(t, mode)]

    def between(self, t0, t1):
        """The snapshots with t0 <= t <= t1, as a Series."""
        ts = self.times
        sel = [p for p, t in zip(self.paths, ts) if t0 <= t <= t1]
        return Series(self.name, paths=sel, cache=self._cache_n, verify=self._verify)

    def __repr__(self):
        return f"Series({self.name!r}, {len(self)} snapshots)"
