"""What a sweep is: :class:`SweepSpec`, each field checked (and normalised) by the one function
declared with it; distributions of Monte Carlo parameters; the limits of a sweep.

Errors are :class:`SweepError` worded with the field names of ``SweepSpec`` (``runs``,
``grid``, ...); ``field``/``mentions`` say which names the message uses, so that the command
line can put its flags in their place.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Callable

EXECUTORS = ("processes", "serial", "dask")
MAX_RUNS = 100_000        # runs per sweep unless ``max_runs`` says otherwise
MAX_STEPS = 10_000_000    # communication steps per run (each is a row of recorded signals)


class SweepError(ValueError):
    """A sweep cannot be set up as asked (names the parameter, signal, file or field).

    field: the SweepSpec field the message starts with; mentions: other field names it uses.
    """

    def __init__(self, message: str, field: str | None = None, mentions: tuple = ()):
        super().__init__(message)
        self.field, self.mentions = field, tuple(mentions)


# -- distributions ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Normal:
    mu: float
    sigma: float

    def __post_init__(self):
        if not (math.isfinite(self.mu) and math.isfinite(self.sigma) and self.sigma >= 0):
            raise ValueError(f"normal(mu, sigma) needs finite mu and sigma >= 0, got ({self.mu}, {self.sigma})")

    def draw(self, rng):
        return float(rng.normal(self.mu, self.sigma))


@dataclass(frozen=True)
class Uniform:
    low: float
    high: float

    def __post_init__(self):
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.high >= self.low):
            raise ValueError(f"uniform(low, high) needs finite low <= high, got ({self.low}, {self.high})")

    def draw(self, rng):
        return float(rng.uniform(self.low, self.high))


@dataclass(frozen=True)
class LogNormal:
    mu: float
    sigma: float

    def __post_init__(self):
        if not (math.isfinite(self.mu) and math.isfinite(self.sigma) and self.sigma >= 0):
            raise ValueError(f"lognormal(mu, sigma) needs finite mu and sigma >= 0, got ({self.mu}, {self.sigma})")

    def draw(self, rng):
        return float(rng.lognormal(self.mu, self.sigma))


DISTRIBUTIONS = {"normal": Normal, "uniform": Uniform, "lognormal": LogNormal}


# -- one check per field ---------------------------------------------------------------------------
def _int(name, v, low=1, optional=True):
    if v is None and optional:
        return None
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or int(v) != v \
            or v < low:
        raise SweepError(f"{name} must be an integer >= {low}, got {v!r}", name)
    return int(v)


def _positive_int(name, v, spec=None):
    return _int(name, v)


FIRST = ("runs", "max_runs")   # checked before the others, which may use them


def _seed(name, v, spec=None):
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or int(v) != v:
        raise SweepError(f"{name} must be an integer, got {v!r}", name)
    return int(v)


def _number(v) -> bool:
    return isinstance(v, numbers.Real)


def _values(name, ref, vals):
    if isinstance(vals, (str, bytes)) or not hasattr(vals, "__iter__"):
        vals = [vals]
    out = list(vals)
    if not out:
        raise SweepError(f"{name} {ref!r}: no values", name)
    for x in out:
        if not _number(x) or not isinstance(x, numbers.Integral) and not math.isfinite(x):
            raise SweepError(f"{name} {ref!r}: value {x!r} is not a finite number", name)
    return out


def _ref(name, ref):
    if not isinstance(ref, str) or not ref.strip():
        raise SweepError(f"{name}: parameter names must be non-empty strings, got {ref!r}", name)
    return ref


def _grid(name, v, spec=None):
    out = {}
    for ref, vals in dict(v or {}).items():
        n = len(vals) if hasattr(vals, "__len__") and not isinstance(vals, (str, bytes)) else 1
        if spec is not None and n > spec.max_runs:   # before the values are copied
            raise SweepError(f"{name} {_ref(name, ref)!r}: {n} values, more than max_runs = {spec.max_runs} "
                             f"runs; raise it to run them", name, ("max_runs",))
        out[_ref(name, ref)] = _values(name, ref, vals)
    return out


def _constants(name, v, spec=None):
    return {_ref(name, ref): _values(name, ref, [x])[0] for ref, x in dict(v or {}).items()}


def _samples(name, v, spec=None):
    out = {}
    for ref, dist in dict(v or {}).items():
        if not callable(getattr(dist, "draw", None)):
            raise SweepError(f"{name} {_ref(name, ref)!r}: expected a distribution (Normal, Uniform, "
                             f"LogNormal), got {dist!r}", name)
        out[ref] = dist
    return out


def _target(name, v, spec=None):
    if not isinstance(v, (str, Path)) or not str(v):
        raise SweepError(f"{name}: expected the path of an .ssp or .fmu, got {v!r}", name)
    return Path(v)


def _out(name, v, spec=None):
    if not isinstance(v, (str, Path)) or not str(v):
        raise SweepError(f"{name}: expected a folder path, got {v!r}", name)
    return Path(v)


def _time(name, v, spec=None):
    if v is None:
        return None
    if not _number(v) or isinstance(v, bool) or not math.isfinite(v):
        raise SweepError(f"{name} must be a finite number of seconds, got {v!r}", name)
    return float(v)


def _executor(name, v, spec=None):
    if v not in EXECUTORS:
        raise SweepError(f"{name} must be one of {', '.join(EXECUTORS)}, got {v!r}", name)
    return v


def _opt_str(name, v, spec=None):
    if v is not None and (not isinstance(v, str) or not v):
        raise SweepError(f"{name} must be a non-empty string, got {v!r}", name)
    return v


def _record(name, v, spec=None):
    if v is None:
        return None
    if isinstance(v, str):
        v = [v]
    out = list(v)
    for s in out:
        _opt_str(name, s)
    return out or None


def _metrics(name, v, spec=None):
    from .metrics import Metric
    if isinstance(v, (str, Metric)):
        v = [v]
    out = []
    for m in v or ():
        try:
            out.append(m if isinstance(m, Metric) else Metric.parse(m))
        except ValueError as e:
            raise SweepError(str(e), None) from None
    names = [m.name for m in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise SweepError(f"metric name(s) {', '.join(dup)} used twice", name)
    return out


def _flag(name, v, spec=None):
    return bool(v)


SIGNALS_FORMATS = ("csv", "npy")


def _signals_format(name, v, spec=None):
    if v not in SIGNALS_FORMATS:
        raise SweepError(f"{name} must be one of {', '.join(SIGNALS_FORMATS)}, got {v!r}", name)
    return v


def _any(name, v, spec=None):
    return v


def _spec(check: Callable, default: Any = None, factory: Callable | None = None):
    if factory is not None:
        return field(default_factory=factory, metadata={"check": check})
    return field(default=default, metadata={"check": check})


@dataclass
class SweepSpec:
    """A grid sweep and/or seeded Monte Carlo of an SSP system or a single FMU.

    grid: {ref: values}; samples: {ref: Normal|Uniform|LogNormal}; constants: {ref: value} for
    every run (refs: 'instance.variable' for a system, the variable name for an FMU); runs:
    Monte Carlo samples per grid point; metrics: 'NAME=func(signals..., numbers...)' or
    :class:`Metric` (default: the final value of every recorded signal); stop/step/start [s]
    (default: the target's experiment); max_runs: the largest sweep accepted; chunk: runs per
    task sent to a worker (default automatic); mp_context: start method of the worker
    processes (default forkserver where available); signals_format: 'csv' (default) or 'npy'
    (one numpy array per run, the same values, written ~100x faster; ``store.read_signals`` reads both).
    """

    target: Path = _spec(_target)
    grid: dict = _spec(_grid, factory=dict)
    samples: dict = _spec(_samples, factory=dict)
    runs: int | None = _spec(_positive_int)
    seed: int = _spec(_seed, 0)
    constants: dict = _spec(_constants, factory=dict)
    metrics: list = _spec(_metrics, factory=list)
    out: Path = _spec(_out, Path("sweep"))
    executor: str = _spec(_executor, "processes")
    workers: int | None = _spec(_positive_int)
    scheduler: str | None = _spec(_opt_str)
    stop: float | None = _spec(_time)
    step: float | None = _spec(_time)
    start: float | None = _spec(_time)
    algorithm: str | None = _spec(_opt_str)
    record: list | None = _spec(_record)
    seed_param: str | None = _spec(_opt_str)
    signals: bool = _spec(_flag, True)
    signals_format: str = _spec(_signals_format, "csv")
    plots: bool = _spec(_flag, True)
    retry_failed: bool = _spec(_flag, False)
    progress: bool = _spec(_flag, True)
    mp_context: Any = _spec(_any)
    chunk: int | None = _spec(_positive_int)
    max_runs: int = _spec(_positive_int, MAX_RUNS)

    def __post_init__(self):
        for f in sorted(fields(self), key=lambda f: f.name not in FIRST):
            setattr(self, f.name, f.metadata["check"](f.name, getattr(self, f.name), self))
        if self.scheduler and self.executor != "dask":
            raise SweepError("scheduler needs executor 'dask'", "scheduler")
        given = [(ref, "grid") for ref in self.grid] + [(ref, "samples") for ref in self.samples] + \
            [(ref, "constants") for ref in self.constants]
        seen: dict[str, str] = {}
        for ref, where in given:
            if ref in seen:
                raise SweepError(f"parameter {ref!r} is given more than once ({seen[ref]} and {where})")
            seen[ref] = where
        if (self.samples or self.seed_param) and self.runs is None:
            raise SweepError("runs is needed with samples or seed_param (the number of Monte Carlo samples)",
                             "runs", ("samples", "seed_param"))
        clash = sorted({m.name for m in self.metrics} & set(seen))
        if clash:
            raise SweepError(f"metric name(s) {', '.join(clash)} are also parameters", "metrics")
        n = self.n_runs
        if n > self.max_runs:
            raise SweepError(f"the sweep has {n} runs (grid "
                             f"{' x '.join(str(len(v)) for v in self.grid.values()) or '1'}"
                             f"{f' x {self.runs} runs' if self.runs else ''}), more than max_runs = "
                             f"{self.max_runs}; raise it to run them", "max_runs")

    @property
    def n_runs(self) -> int:
        """Runs of the sweep: the product of the grid sizes times ``runs`` (without planning them)."""
        return math.prod(len(v) for v in self.grid.values()) * (self.runs or 1)


def check_experiment(start: float | None, stop: float | None, step: float | None, whole_steps: bool,
                     where: str) -> tuple[float, float, float]:
    """start, stop, step [s] of every run, refused unless every run can take them."""
    if stop is None or step is None:
        raise SweepError(f"stop and step are needed ({where} does not define them)", "stop", ("step",))
    start = 0.0 if start is None else start
    for name, v in (("start", start), ("stop", stop), ("step", step)):
        if not math.isfinite(v):
            raise SweepError(f"{name} must be a finite number of seconds, got {v!r} (from {where})", name)
    if not step > 0:
        raise SweepError(f"step must be > 0, got {step!r}", "step")
    if not stop > start:
        raise SweepError(f"stop must be > start, got start={start!r}, stop={stop!r}", "stop", ("start",))
    n = (stop - start) / step
    if n > MAX_STEPS or start + step == start:
        raise SweepError(f"step {step!r} s makes {n:.3g} steps from start={start!r} to stop={stop!r} s, "
                         f"more than {MAX_STEPS} per run", "step", ("start", "stop"))
    if whole_steps and abs(round(n) * step - (stop - start)) > 1e-9 * max(1.0, abs(stop)):
        raise SweepError(f"step {step!r} s does not divide stop - start = {stop - start!r} s into whole steps",
                         "step")
    return start, stop, step
