"""Exactness of integer values in co_sim's float64 exchange vector z (the same rules as kernel.c).

Every connected value travels as a float64. An integer read from an FMU is exact there only
below 2^53 in magnitude, and a float64 written to an integer input is exact only when it is a
whole number inside the input type's range. A value outside those bounds stops the run with
ExchangeError instead of being rounded, wrapped or cast with undefined behaviour.
"""

from __future__ import annotations

import numpy as np

from .component import StepFailed

EXACT = 2 ** 53
"""|integer| below this is exact in float64; Int64/UInt64 outputs at or beyond it are refused."""

# numpy dtype of an integer input buffer -> (lowest, highest, highest is exclusive) as float64
_IN = {np.dtype(np.int8): (-2.0 ** 7, 2.0 ** 7 - 1, False), np.dtype(np.uint8): (0.0, 2.0 ** 8 - 1, False),
       np.dtype(np.int16): (-2.0 ** 15, 2.0 ** 15 - 1, False), np.dtype(np.uint16): (0.0, 2.0 ** 16 - 1, False),
       np.dtype(np.int32): (-2.0 ** 31, 2.0 ** 31 - 1, False), np.dtype(np.uint32): (0.0, 2.0 ** 32 - 1, False),
       np.dtype(np.int64): (-2.0 ** 63, 2.0 ** 63, True), np.dtype(np.uint64): (0.0, 2.0 ** 64, True)}
WIDE = (np.dtype(np.int64), np.dtype(np.uint64))


class ExchangeError(StepFailed):
    """A value that the float64 exchange cannot carry exactly (one line: instance, variable,
    connection, time)."""

    def __init__(self, instance: str, time: float, variable: str, direction: str, ftype: str, detail: str,
                 connection: str = ""):
        self.variable, self.direction, self.ftype, self.detail = variable, direction, ftype, detail
        self.connection, self.instance, self.time = connection, instance, time
        self.phase = ""   # "in initialisation mode, " when raised by the initialisation exchange
        StepFailed.__init__(self, instance, time, self._what())

    def _what(self) -> str:
        conn = f" (connection {self.connection})" if self.connection else ""
        return f"{self.phase}{self.direction} {self.instance}.{self.variable} ({self.ftype}){conn}: {self.detail}"

    def locate(self, time: float | None = None, connections=()) -> "ExchangeError":
        """Fill in the time [s] (when not known yet) and the connection(s) of the variable, in place."""
        if time is not None and not self.time == self.time:
            self.time = time
        if not self.connection:
            ref = f"{self.instance}.{self.variable}"
            hits = [f"{s} -> {d}" for s, d in connections if (d if self.direction == "input" else s) == ref]
            self.connection = ", ".join(hits)
        StepFailed.__init__(self, self.instance, self.time, self._what())
        return self


def bad_input(values: np.ndarray, dtype) -> int:
    """Index of the first value not exactly representable in integer dtype (-1: all exact).
    Plain Python over the few values of a port: a fraction of the cost of numpy's ufuncs."""
    lo, hi, excl = _IN.get(dtype) or _IN[np.dtype(dtype)]
    if excl:
        for j, x in enumerate(values.tolist()):
            if not (lo <= x < hi and x.is_integer()):
                return j
    else:
        for j, x in enumerate(values.tolist()):
            if not (lo <= x <= hi and x.is_integer()):
                return j
    return -1


def bad_output(buf: np.ndarray) -> int:
    """Index of the first Int64/UInt64 value of magnitude >= 2^53 (-1: all exact in float64)."""
    for j, x in enumerate(buf.tolist()):
        if not -EXACT < x < EXACT:
            return j
    return -1


def input_detail(v: float, dtype) -> str:
    lo, hi, excl = _IN[np.dtype(dtype)]
    if v != v:
        why = "not a number"
    elif v < 0 and lo == 0:
        why = "a negative value into an unsigned input"
    elif not (v >= lo and (v < hi if excl else v <= hi)):
        why = f"outside the type's range [{int(lo)}, {int(hi) - 1 if excl else int(hi)}]"
    else:
        why = "not a whole number (after factor/offset)"
    return f"the value {v!r} cannot be set exactly: {why}; the run stops instead of passing a wrong value"


def output_detail(v: int) -> str:
    return (f"the value {int(v)} has magnitude >= 2^53 and is not exact in co_sim's float64 exchange; "
            f"the run stops instead of passing a rounded value")


def refuse_input(instance: str, names, pos, values, dtype, ftype, j: int) -> ExchangeError:
    return ExchangeError(instance, float("nan"), names[pos[j]], "input", ftype, input_detail(float(values[j]), dtype))


def refuse_output(instance: str, names, pos, buf, ftype, j: int) -> ExchangeError:
    return ExchangeError(instance, float("nan"), names[pos[j]], "output", ftype, output_detail(buf[j]))
