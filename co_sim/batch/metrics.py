"""Metrics of a run: a number per run from its recorded signals (:class:`Metric`), and the
recorded signals themselves (:class:`RunData`).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np


class RunData:
    """Recorded signals of one run: ``data["robot.x"]``, ``data.time``; also what metrics see."""

    def __init__(self, time, names, units, types, values):
        self.time = np.asarray(time, dtype=float)
        self.names, self.units, self.types = list(names), list(units), list(types)
        self.values = np.asarray(values, dtype=float).reshape(len(self.time), len(self.names))

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        try:
            return self.values[:, self.names.index(name)]
        except ValueError:
            import difflib
            m = difflib.get_close_matches(name, self.names, n=3)
            raise KeyError(f"no recorded signal {name!r}" + (f" (closest: {', '.join(m)})" if m else "")) from None

    def to_result(self):
        from ..results import Result
        r = Result(self.time.copy(), self.names, self.units, self.types, self.values.copy())
        r.n_rows = len(self.time)
        return r


# -- metrics -----------------------------------------------------------------------------------
def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def _trapz(y, t):
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t))) if len(t) > 1 else 0.0


# name -> (number of signal arguments, number of numeric arguments, function)
METRIC_FUNCS: dict[str, tuple[int, int, Callable]] = {
    "final": (1, 0, lambda d, s: float(d[s[0]][-1])),
    "initial": (1, 0, lambda d, s: float(d[s[0]][0])),
    "min": (1, 0, lambda d, s: float(np.min(d[s[0]]))),
    "max": (1, 0, lambda d, s: float(np.max(d[s[0]]))),
    "absmax": (1, 0, lambda d, s: float(np.max(np.abs(d[s[0]])))),
    "mean": (1, 0, lambda d, s: float(np.mean(d[s[0]]))),
    "rms": (1, 0, lambda d, s: float(np.sqrt(np.mean(d[s[0]] ** 2)))),
    "integral": (1, 0, lambda d, s: _trapz(d[s[0]], d.time)),
    "path_length": (2, 0, lambda d, s: float(np.sum(np.hypot(np.diff(d[s[0]]), np.diff(d[s[1]]))))),
    "distance": (2, 2, lambda d, s, x, y: float(math.hypot(d[s[0]][-1] - x, d[s[1]][-1] - y))),
    "angle_error": (1, 1, lambda d, s, a: float(abs(_wrap(d[s[0]][-1] - a)))),
    "pose_error": (4, 0, lambda d, s: float(math.hypot(d[s[0]][-1] - d[s[2]][-1], d[s[1]][-1] - d[s[3]][-1]))),
}
METRIC_HELP = {
    "final": "final(SIG): value at the stop time",
    "initial": "initial(SIG): value at the start time",
    "min": "min(SIG)", "max": "max(SIG)", "absmax": "absmax(SIG): peak |value| (e.g. peak current)",
    "mean": "mean(SIG): mean over the samples", "rms": "rms(SIG)",
    "integral": "integral(SIG): trapezoidal integral over time",
    "path_length": "path_length(X,Y): length of the sampled x-y path [m]",
    "distance": "distance(X,Y,x_goal,y_goal): final distance to a point [m] (final position error)",
    "angle_error": "angle_error(PHI,phi_goal): |final heading - goal| wrapped to [0, pi] [rad]",
    "pose_error": "pose_error(X,Y,X_REF,Y_REF): final distance between two positions, e.g. odometry "
                  "and truth [m]",
}


class Metric:
    """A number per run: a built-in ``func(signal, ..., number, ...)`` or a callable(data, params).

    A callable must be importable by the workers (a module-level function).
    """

    def __init__(self, name: str, func: str | Callable, signals=(), numbers=()):
        if not name or not isinstance(name, str):
            raise ValueError(f"metric name must be a non-empty string, got {name!r}")
        self.name, self.signals, self.numbers = name, tuple(signals), tuple(float(x) for x in numbers)
        if callable(func):
            self.func, self.spec = func, f"{getattr(func, '__module__', '?')}.{getattr(func, '__qualname__', func)}"
            return
        if func not in METRIC_FUNCS:
            raise ValueError(f"metric {name!r}: unknown function {func!r}; choose from {', '.join(METRIC_FUNCS)}")
        n_sig, n_num, _ = METRIC_FUNCS[func]
        if len(self.signals) != n_sig or len(self.numbers) != n_num:
            raise ValueError(f"metric {name!r}: {METRIC_HELP[func]} takes {n_sig} signal(s) and {n_num} "
                             f"number(s), got {len(self.signals)} and {len(self.numbers)}")
        self.func = func
        self.spec = f"{func}({','.join(list(self.signals) + [repr(x) for x in self.numbers])})"

    @classmethod
    def parse(cls, text: str) -> "Metric":
        """``NAME=func(arg, ...)`` or ``func(arg, ...)`` (the name is then the text itself)."""
        s = text.strip()
        name, _, expr = s.partition("=") if "=" in s.split("(", 1)[0] else ("", "", s)
        expr = expr.strip()
        if "(" not in expr or not expr.endswith(")"):
            raise ValueError(f"metric {text!r}: expected NAME=FUNC(ARG,...), e.g. "
                             f"err=distance(robot.x,robot.y,1.0,0.5); functions: {', '.join(METRIC_FUNCS)}")
        func, args = expr[:-1].split("(", 1)
        func = func.strip()
        sig, num = [], []
        for a in (x.strip() for x in args.split(",")):
            if not a:
                raise ValueError(f"metric {text!r}: empty argument")
            try:
                num.append(float(a))
            except ValueError:
                if num:
                    raise ValueError(f"metric {text!r}: signal {a!r} after a number; signals come first") from None
                sig.append(a)
        return cls(name.strip() or expr.replace(" ", ""), func, sig, num)

    def __call__(self, data: RunData, params: dict) -> float:
        if callable(self.func):
            return float(self.func(data, params))
        return METRIC_FUNCS[self.func][2](data, self.signals, *self.numbers)

    def unit(self, units: dict) -> str | None:
        """The metric's unit from its signals' units ({ref: unit}); None for a callable or an
        unknown signal."""
        if callable(self.func) or not self.signals or self.signals[0] not in units:
            return None
        u = units[self.signals[0]] or "1"
        return f"{u}.s" if self.func == "integral" and u != "1" else "s" if self.func == "integral" else u

    def __repr__(self):
        return f"Metric({self.name!r}, {self.spec})"
