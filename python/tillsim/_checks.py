"""Argument checks of tillsim.builder: what each parameter may be, in one place.

Every check returns the value converted (float, int, bool, tuple or numpy array) or raises
ValueError with one line that starts with the parameter's name and gives the value and the allowed
range.  Numbers are Python or numpy numbers (0-d arrays too); bool and str are never numbers, and a
float is never an integer.  An integer that goes into a file section is also checked against the
section's dtype (tillsim.format.SCHEMA), so that it cannot wrap when written.
"""

import math
import numbers

import numpy as np

from . import format as _fmt


def _show(value):
    return repr(value.item() if isinstance(value, np.generic) else value)


def _is_bool(value):
    return isinstance(value, (bool, np.bool_)) or (isinstance(value, np.ndarray) and value.dtype.kind == "b")


def _scalar(value):
    """value as a Python int or float when it is a real number (not bool), else None."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if _is_bool(value) or not isinstance(value, (numbers.Real, np.integer, np.floating)):
        return None
    return int(value) if isinstance(value, (numbers.Integral, np.integer)) else float(value)


def _interval(lo, hi, lo_open, hi_open):
    if lo is None and hi is None:
        return "a finite number"
    if hi is None:
        return f"{'>' if lo_open else '>='} {lo}"
    if lo is None:
        return f"{'<' if hi_open else '<='} {hi}"
    return f"in {'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"


def real(name, value, lo=None, hi=None, lo_open=False, hi_open=False):
    """A finite real number in the interval given by lo/hi (open or closed ends); a float."""
    rule = _interval(lo, hi, lo_open, hi_open)
    x = _scalar(value)
    if x is None:
        raise ValueError(f"{name} must be a number ({rule}), not {_show(value)} ({type(value).__name__})")
    x = float(x)
    ok = math.isfinite(x)
    if ok and lo is not None:
        ok = x > lo if lo_open else x >= lo
    if ok and hi is not None:
        ok = x < hi if hi_open else x <= hi
    if not ok:
        raise ValueError(f"{name} must be {'finite and ' if rule != 'a finite number' else ''}{rule}, not {x!r}")
    return x


def positive(name, value):
    return real(name, value, lo=0.0, lo_open=True)


def non_negative(name, value):
    return real(name, value, lo=0.0)


def integer(name, value, lo, hi=None, section=None, note=None):
    """An integer in lo .. hi; with section, also within the range of that file section's dtype.
    note: why the range is what it is (put in the message)."""
    where = f" ({note})" if note else ""
    if section is not None:
        dt = _fmt.DTYPE_CODES[_fmt.SCHEMA[section][0]]
        info = np.iinfo(dt)
        hi = int(info.max) if hi is None else min(hi, int(info.max))
        lo = max(lo, int(info.min))
        where += f" (stored as {_fmt._DTYPE_NAME[_fmt.SCHEMA[section][0]]} in '{section}')"
    rule = f"{lo} .. {hi}" if hi is not None else f">= {lo}"
    x = _scalar(value)
    if not isinstance(x, int):
        raise ValueError(f"{name} must be an integer in {rule}{where}, not {_show(value)} ({type(value).__name__})")
    if x < lo or (hi is not None and x > hi):
        raise ValueError(f"{name} must be an integer in {rule}{where}, not {x!r}")
    return x


def flag(name, value):
    """True or False (also numpy's bool, and the integers 0 and 1)."""
    if _is_bool(value) and np.ndim(value) == 0:
        return bool(value)
    if isinstance(value, (int, np.integer)) and value in (0, 1):
        return bool(value)
    raise ValueError(f"{name} must be True or False, not {_show(value)}")


def choice(name, value, options):
    """One of options (a sequence of str)."""
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"{name} must be one of {', '.join(repr(o) for o in options)}, not {_show(value)}")
    return value


def _entries(name, value, n, what):
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or np.ndim(value) != 1:
        raise ValueError(f"{name} must be a sequence of {n} {what}, not {_show(value)}")
    t = tuple(value)
    if len(t) != n:
        raise ValueError(f"{name} must have {n} entries ({what}), not {len(t)}: {_show(value)}")
    return t


def reals(name, value, n, check=real, **kw):
    """n numbers, each checked by check(f"{name}[i]", x, **kw); a tuple of floats."""
    return tuple(check(f"{name}[{i}]", x, **kw) for i, x in enumerate(_entries(name, value, n, "numbers")))


def integers(name, value, n, lo, hi=None, section=None):
    """n integers in lo .. hi (and the dtype range of section); a tuple of ints."""
    return tuple(integer(f"{name}[{i}]", x, lo, hi, section)
                 for i, x in enumerate(_entries(name, value, n, "integers")))


def flags(name, value, n):
    return tuple(flag(f"{name}[{i}]", x) for i, x in enumerate(_entries(name, value, n, "booleans")))


def points(name, value, max_points, lo=None, hi=None, increasing=False):
    """A 1-D sequence of 1..max_points finite numbers (each in [lo, hi] when given; strictly
    increasing when asked); a float64 array."""
    if isinstance(value, (str, bytes)) or np.ndim(value) != 1:
        raise ValueError(f"{name} must be a 1-D sequence of 1 .. {max_points} numbers, not {_show(value)} "
                         f"(shape {np.shape(value) if not isinstance(value, (str, bytes)) else '()'})")
    entries = list(value)
    if not 1 <= len(entries) <= max_points:
        raise ValueError(f"{name} must have 1 .. {max_points} points, not {len(entries)}")
    a = np.array([real(f"{name}[{i}]", x, lo, hi) for i, x in enumerate(entries)], dtype=np.float64)
    if increasing:
        for i in range(1, len(a)):
            if not a[i] > a[i - 1]:
                raise ValueError(f"{name}[{i}] must be strictly increasing (> {name}[{i - 1}] = {a[i - 1]!r}), "
                                 f"not {a[i]!r}")
    return a
