"""Parameter checks shared by every model: each error names the parameter and the value.

A parameter may be a scalar or an array (a batch of robots with different
geometry); the check applies element-wise and the value comes back as a float
or a float ndarray.
"""

from __future__ import annotations

import math

import numpy as np

_FLOATS = (float, np.float64)


def _as_float(name: str, value):
    if type(value) in _FLOATS:  # one number: same checks without an array
        if not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value!r}")
        return value
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return a


def _out(a):
    return float(a) if type(a) in _FLOATS or a.ndim == 0 else a


def _any(bad) -> bool:
    return bool(bad) if type(bad) in (bool, np.bool_) else bool(np.any(bad))


def finite(name: str, value):
    """A finite real number (or array of them)."""
    return _out(_as_float(name, value))


def positive(name: str, value):
    """A finite number > 0."""
    a = _as_float(name, value)
    if _any(a <= 0):
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return _out(a)


def nonnegative(name: str, value):
    """A finite number >= 0."""
    a = _as_float(name, value)
    if _any(a < 0):
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return _out(a)


def in_range(name: str, value, lo: float, hi: float, *, lo_open=False, hi_open=False):
    """A finite number in [lo, hi] (open ends on request)."""
    a = _as_float(name, value)
    bad = (a <= lo if lo_open else a < lo) | (a >= hi if hi_open else a > hi)
    if _any(bad):
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ValueError(f"{name} must be in {lb}{lo}, {hi}{rb}, got {value!r}")
    return _out(a)


def integer(name: str, value, lo: int | None = None, hi: int | None = None) -> int:
    """A whole number, optionally bounded (inclusive)."""
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an integer, got {value!r}") from None
    if not np.isfinite(f) or f != int(f):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    i = int(f)
    if (lo is not None and i < lo) or (hi is not None and i > hi):
        rng = f"{lo if lo is not None else '-inf'}..{hi if hi is not None else 'inf'}"
        raise ValueError(f"{name} must be in {rng}, got {value!r}")
    return i


def choice(name: str, value, options):
    """One of a fixed set of strings."""
    if value not in options:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, options))}, got {value!r}")
    return value
