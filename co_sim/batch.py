"""Batch co-simulation: grid sweeps and seeded Monte Carlo over the parameters of an SSP system or
of a single FMU, on local processes (default), serially, or on Dask.

>>> res = sweep("system.ssp", grid={"robot.r": np.linspace(0.04, 0.06, 5)},
...             metrics=["err=distance(robot.x,robot.y,1.0,0.0)", "absmax(motor_L.tau)"], out="out/sweep")
>>> res = sweep("system.ssp", samples={"robot.m": Normal(8.0, 0.5)}, runs=100, seed=1,
...             executor="dask", scheduler="tcp://10.0.0.5:8786", out="out/mc")

Runs: the product of the grid values, times ``runs`` Monte Carlo samples. Sample k is drawn
from ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(k,)))`` in the order the sampled
parameters are given, so it depends only on (seed, k): the same on every executor and worker
count, and the same for every grid point. A run is identified by a hash of its parameters,
seed and sample index (``run_id``).

Output folder:

- ``runs.csv`` (and ``runs.parquet`` with pyarrow): one row per run — run, run_id, status
  (ok|failed), error, the parameters, sample, the metrics, wall_time_s, cpu_time_s, worker;
- ``signals/<run_id>.csv``: the recorded signals of each run (as ``co-sim run``; a run that
  failed in a step keeps the rows up to the failure);
- ``plots/<metric>.png``: each metric over the varied parameters;
- ``runs.jsonl``: the journal, one line per finished run, written as runs finish; a sweep
  started again on the same folder skips the runs it already holds (``retry_failed`` reruns
  the failed ones); ``sweep.json``: what the folder is a sweep of (refused if it differs).

Executors: ``serial``; ``processes`` (``ProcessPoolExecutor``, ``workers`` processes, default
all cores; each worker loads the target once in its initializer); ``dask`` (a scheduler
address, the archive scattered to its workers; or a ``LocalCluster`` of ``workers``
one-thread processes started for the sweep, reading the archive where it is). Runs go to the
workers in chunks (``chunk``; by default as many as take about ``TASK_SECONDS``, one for runs
longer than that). Workers on this machine write each run's signal file themselves and send
back only the row (metrics, status, times); workers of a scheduler given by address send the
signals back. Worker processes started for a sweep make their temporary folders in a folder
of the sweep, removed at the end even if a worker was killed.

A run that fails (FMU error status, an exception, a metric error) is recorded with its error;
a worker process that dies is found out and its run recorded as failed (processes: the runs
in flight when the pool broke, whole chunks, are rerun one at a time in a fresh process;
Dask: ``KilledWorker``, the runs of a chunk are run again one per task and a run once more
alone); the other runs finish.
"""

from __future__ import annotations

import argparse
import csv
import difflib
import hashlib
import itertools
import json
import logging
import math
import os
import re
import shutil
import sys
import tempfile
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .batch_worker import METRIC_FUNCS, METRIC_HELP, Job, Metric, RunData, Task, run_task
from .fmu import FmuError

EXECUTORS = ("processes", "serial", "dask")


class SweepError(ValueError):
    """A sweep cannot be set up as asked (names the parameter, signal, file or option)."""


# -- distributions and parameter specs ------------------------------------------------------------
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


def _split_ref(text: str, option: str) -> tuple[str, str]:
    ref, eq, spec = text.partition("=")
    if not eq or not ref.strip() or not spec.strip():
        raise SweepError(f"{option} {text!r}: expected NAME=SPEC")
    return ref.strip(), spec.strip()


def parse_grid(text: str) -> tuple[str, list[float]]:
    """``instance.name=start:stop:count`` (inclusive, evenly spaced), ``=a,b,c`` or ``=value``."""
    ref, spec = _split_ref(text, "--param")
    try:
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) != 3:
                raise ValueError
            a, b, n = float(parts[0]), float(parts[1]), parts[2]
            if not n.strip().isdigit() or int(n) < 1:
                raise SweepError(f"--param {text!r}: count {n!r} must be an integer >= 1")
            vals = np.linspace(a, b, int(n)).tolist()
        else:
            vals = [float(x) for x in spec.split(",")]
    except SweepError:
        raise
    except ValueError:
        raise SweepError(f"--param {text!r}: expected {ref}=START:STOP:COUNT, {ref}=V1,V2,... or "
                         f"{ref}=VALUE with numbers") from None
    if not all(math.isfinite(v) for v in vals):
        raise SweepError(f"--param {text!r}: values must be finite")
    return ref, vals


def parse_sample(text: str):
    """``instance.name=normal(mu,sigma)`` | ``uniform(low,high)`` | ``lognormal(mu,sigma)``."""
    ref, spec = _split_ref(text, "--sample")
    m = re.fullmatch(r"(\w+)\s*\(([^()]*)\)", spec)
    if not m or m.group(1) not in DISTRIBUTIONS:
        raise SweepError(f"--sample {text!r}: expected {ref}=DIST(A,B) with DIST one of "
                         f"{', '.join(DISTRIBUTIONS)}")
    try:
        args = [float(x) for x in m.group(2).split(",")]
        if len(args) != 2:
            raise ValueError(f"takes 2 numbers, got {len(args)}")
        return ref, DISTRIBUTIONS[m.group(1)](*args)
    except (ValueError, TypeError) as e:
        raise SweepError(f"--sample {text!r}: {e}") from None


def _canon(v):
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return str(v)


def run_id(params: Mapping[str, Any], seed: int | None = None, sample: int | None = None) -> str:
    """Stable id of a run: SHA-256 (16 hex digits) of its parameters, seed and sample index."""
    key = {"params": {k: _canon(params[k]) for k in sorted(params)}, "seed": seed, "sample": sample}
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def sample_params(samples: Mapping[str, Any], seed: int, k: int) -> dict:
    """Monte Carlo sample k: depends only on (seed, k) and the order of ``samples``."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(k,)))
    return {ref: dist.draw(rng) for ref, dist in samples.items()}


def fmu_seed(seed: int, k: int) -> int:
    """An integer seed for an FMU's own random source in sample k (independent of the samples)."""
    return int(np.random.SeedSequence(seed, spawn_key=(k, 0)).generate_state(1)[0] & 0x7FFFFFFF)


# -- the target ------------------------------------------------------------------------------------
@dataclass
class Target:
    kind: str                 # "ssp" | "fmu"
    path: Path
    sha256: str
    variables: dict           # ref -> (causality, type, unit)
    outputs: list             # default recorded signals
    start: float
    stop: float | None
    step: float | None
    algorithm: str | None


def _sha256(path: Path) -> str:
    """SHA-256 of the archive's entries (names and contents), not of the zip container."""
    import zipfile
    h = hashlib.sha256()
    with zipfile.ZipFile(path) as zf:
        for info in sorted(zf.infolist(), key=lambda i: i.filename):
            h.update(info.filename.encode() + b"\0")
            with zf.open(info) as f:
                for chunk in iter(lambda: f.read(1 << 20), b""):
                    h.update(chunk)
    return h.hexdigest()


def load_target(path: str | Path) -> Target:
    """Read an .ssp or .fmu once in this process: its variables and default experiment."""
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"target {path} does not exist (an .ssp system or an .fmu)")
    suffix = path.suffix.lower()
    if suffix == ".ssp":
        from .ssp import import_ssp
        with import_ssp(path) as ssp:
            sysm = ssp.system
            variables = {f"{n}.{v}": (var.causality, var.type, var.unit)
                         for n, inst in sysm.instances.items() for v, var in inst.component.variables.items()}
            outputs = sysm.recorded or [r for r, (c, t, _) in variables.items()
                                        if c == "output" and t in ("Real", "Integer", "Boolean")]
            return Target("ssp", path, _sha256(path), variables, list(outputs), ssp.start or 0.0,
                          ssp.stop, ssp.step, ssp.algorithm)
    if suffix == ".fmu":
        from fmpy import read_model_description
        from .archive import check_entries
        check_entries(path)
        md = read_model_description(str(path), validate=False)
        if md.coSimulation is None:
            raise SweepError(f"target {path}: the FMU does not support co-simulation")
        variables = {v.name: (v.causality, "Real" if v.type in ("Real", "Float64", "Float32") else v.type,
                              v.unit) for v in md.modelVariables}
        outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        de = md.defaultExperiment
        f = lambda x: None if x is None else float(x)
        return Target("fmu", path, _sha256(path), variables, outputs,
                      f(de.startTime) or 0.0 if de else 0.0, f(de.stopTime) if de else None,
                      f(de.stepSize) if de else None, None)
    raise SweepError(f"target {path}: expected an .ssp system or an .fmu, got {suffix or 'no suffix'!r}")


def _check_param(target: Target, ref: str, values: Iterable, option: str) -> list:
    v = target.variables.get(ref)
    if v is None:
        close = difflib.get_close_matches(ref, list(target.variables), n=3, cutoff=0.5)
        form = "instance.variable" if target.kind == "ssp" else "an FMU variable name"
        raise SweepError(f"{option} {ref!r}: {target.path.name} has no variable {ref!r} ({form})"
                         + (f"; closest: {', '.join(close)}" if close else ""))
    causality, typ, _ = v
    if causality not in ("parameter", "input", "structuralParameter"):
        raise SweepError(f"{option} {ref!r}: {ref} is a {causality}; only parameters and inputs take a value")
    out = []
    for x in values:
        if typ in ("Integer", "Enumeration", "Int32", "Int64", "UInt32", "Int8", "Int16", "UInt8", "UInt16",
                   "UInt64", "Boolean"):
            if float(x) != round(float(x)):
                raise SweepError(f"{option} {ref!r}: {ref} is {typ}, value {x!r} is not a whole number")
            out.append(int(round(float(x))))
        elif typ == "String":
            raise SweepError(f"{option} {ref!r}: String variables cannot be swept")
        else:
            out.append(float(x))
    return out


def _check_signal(target: Target, sig: str, recorded: Sequence[str], what: str) -> None:
    if sig not in recorded:
        close = difflib.get_close_matches(sig, list(recorded), n=3, cutoff=0.5)
        raise SweepError(f"{what}: signal {sig!r} is not recorded (recorded: "
                         f"{', '.join(close) if close else ', '.join(list(recorded)[:8])}"
                         f"{'' if close or len(recorded) <= 8 else ', ...'}; add it with --record)")


# -- planning --------------------------------------------------------------------------------------
def plan(grid: Mapping[str, Sequence] | None = None, samples: Mapping[str, Any] | None = None,
         runs: int | None = None, seed: int = 0, constants: Mapping[str, Any] | None = None,
         seed_param: str | None = None) -> list[Task]:
    """The runs of a sweep, in order: grid points (last parameter fastest) x samples 0..runs-1.

    With ``runs`` every grid point is run for samples k = 0..runs-1 (seeded, even without
    sampled parameters: replicates differ by their FMU seed, ``seed_param``).
    """
    grid, samples, constants = dict(grid or {}), dict(samples or {}), dict(constants or {})
    if runs is not None and (int(runs) != runs or runs < 1):
        raise SweepError(f"--runs must be an integer >= 1, got {runs!r}")
    mc = bool(samples) or seed_param is not None or runs is not None
    n = int(runs) if runs is not None else (1 if not mc else None)
    if n is None:
        raise SweepError("--runs N is needed with --sample/--seed-param (the number of Monte Carlo samples)")
    tasks = []
    keys = list(grid)
    for point in itertools.product(*(grid[k] for k in keys)):
        for k in range(n):
            params = {**constants, **dict(zip(keys, point))}
            sample = k if mc else None
            if samples:
                params.update(sample_params(samples, seed, k))
            fs = {seed_param: fmu_seed(seed, k)} if seed_param else {}
            rid = run_id({**params, **fs}, seed if mc else None, sample)
            tasks.append(Task(len(tasks), rid, params, sample, fs))
    return tasks


# -- output folder ------------------------------------------------------------------------------------
class Store:
    """The output folder of a sweep: manifest, journal, signals, table, plots."""

    def __init__(self, out: str | Path, manifest: dict):
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.signals = self.out / "signals"
        self.journal = self.out / "runs.jsonl"
        mf = self.out / "sweep.json"
        if mf.is_file():
            old = json.loads(mf.read_text())
            diff = [k for k in sorted(set(old) | set(manifest)) if old.get(k) != manifest.get(k)]
            if diff:
                k = diff[0]
                raise SweepError(f"output folder {self.out} holds a different sweep ({k}: "
                                 f"{old.get(k)!r} there, {manifest.get(k)!r} now); use another --out")
        else:
            mf.write_text(json.dumps(manifest, indent=1) + "\n")

    def done(self) -> dict[str, dict]:
        """Records already in the folder, by run_id (the last one wins)."""
        out = {}
        if self.journal.is_file():
            with open(self.journal) as f:
                for line in f:
                    line = line.strip()
                    if not line:
                        continue
                    try:
                        rec = json.loads(line)
                    except json.JSONDecodeError:  # a line cut short by a crash
                        continue
                    out[rec["run_id"]] = rec
        return out

    def signal_path(self, rid: str) -> Path:
        return self.signals / f"{rid}.csv"

    def add(self, rec: dict) -> dict:
        """Journal a finished run; write its signals file unless the worker wrote it."""
        sig = rec.pop("signals", None)
        if sig is not None:
            self.signals.mkdir(exist_ok=True)
            RunData(sig["time"], sig["names"], sig["units"], sig["types"], sig["values"]).to_result() \
                .to_csv(self.signal_path(rec["run_id"]))
            rec["signals_file"] = str(self.signal_path(rec["run_id"]))
        if rec.get("signals_file"):
            rec["signals_file"] = os.path.relpath(rec["signals_file"], self.out)
        with open(self.journal, "a") as f:
            f.write(json.dumps(rec, default=_json_default) + "\n")
        return rec

    def write_table(self, rows: list[dict], param_cols: list[str], metric_cols: list[str]) -> list[Path]:
        cols = ["run", "run_id", "status", "error", *param_cols, "sample", *metric_cols, "wall_time_s",
                "cpu_time_s", "worker"]
        table = {c: [] for c in cols}
        for r in rows:
            for c in cols:
                if c in param_cols:
                    table[c].append(r["params"].get(c))
                elif c in metric_cols:
                    table[c].append(r["metrics"].get(c))
                else:
                    table[c].append(r.get(c))
        written = []
        p = self.out / "runs.csv"
        with open(p, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            for i in range(len(rows)):
                w.writerow(["" if table[c][i] is None else repr(table[c][i]) if isinstance(table[c][i], float)
                            else table[c][i] for c in cols])
        written.append(p)
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            return written
        arrays = {}
        for c in cols:
            vals = table[c]
            if c in param_cols or c in metric_cols or c in ("wall_time_s", "cpu_time_s"):
                arrays[c] = pa.array([None if v is None else float(v) for v in vals], pa.float64())
            elif c in ("run", "sample"):
                arrays[c] = pa.array(vals, pa.int64())
            else:
                arrays[c] = pa.array(["" if v is None else str(v) for v in vals], pa.string())
        p = self.out / "runs.parquet"
        pq.write_table(pa.table(arrays), p)
        written.append(p)
        return written

    def plot(self, rows: list[dict], param_cols: list[str], metric_cols: list[str]) -> list[Path]:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        folder = self.out / "plots"
        written = []
        varied = [c for c in param_cols if len({_canon(r["params"].get(c)) for r in rows}) > 1]
        if not varied or not rows:
            return written
        folder.mkdir(exist_ok=True)
        ok = [r for r in rows if r["status"] == "ok"]
        bad = [r for r in rows if r["status"] != "ok"]
        for m in metric_cols:
            y = np.array([r["metrics"].get(m, np.nan) for r in ok], dtype=float)
            grid2 = None
            if len(varied) == 2 and all(r.get("sample") in (None, 0) for r in rows):
                xs = sorted({r["params"][varied[0]] for r in rows})
                ys = sorted({r["params"][varied[1]] for r in rows})
                if len(xs) * len(ys) == len(rows):
                    grid2 = (xs, ys)
            if grid2:
                xs, ys = grid2
                z = np.full((len(ys), len(xs)), np.nan)
                for r, val in zip(ok, y):
                    z[ys.index(r["params"][varied[1]]), xs.index(r["params"][varied[0]])] = val
                fig, ax = plt.subplots(figsize=(6.5, 5))
                pc = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(z), shading="flat")
                fig.colorbar(pc, ax=ax, label=m)
                for r in bad:
                    ax.text(r["params"][varied[0]], r["params"][varied[1]], "failed", ha="center",
                            va="center", color="red", fontsize=8)
                ax.set_xlabel(varied[0]); ax.set_ylabel(varied[1])
            else:
                fig, axes = plt.subplots(1, len(varied), figsize=(5 * len(varied), 4), squeeze=False)
                for ax, c in zip(axes[0], varied):
                    x = np.array([r["params"][c] for r in ok], dtype=float)
                    if len(varied) == 1 and all(r.get("sample") in (None, 0) for r in rows):
                        o = np.argsort(x)
                        ax.plot(x[o], y[o], "o-")
                    else:
                        ax.plot(x, y, "o", ms=4, alpha=0.7)
                    if bad:
                        xb = [r["params"][c] for r in bad]
                        ax.plot(xb, [np.nanmin(y) if np.isfinite(y).any() else 0.0] * len(xb), "rx",
                                label="failed")
                        ax.legend(fontsize=8)
                    ax.set_xlabel(c); ax.set_ylabel(m); ax.grid(True)
            fig.suptitle(f"{m} ({len(ok)} ok, {len(bad)} failed)", fontsize=10)
            fig.tight_layout()
            p = folder / f"{re.sub(r'[^A-Za-z0-9_.-]+', '_', m)}.png"
            fig.savefig(p, dpi=100)
            plt.close(fig)
            written.append(p)
        return written


def _edges(v):
    v = np.asarray(v, dtype=float)
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def _json_default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


# -- executors -------------------------------------------------------------------------------------------
def cores() -> int:
    """CPU cores this process may run on (the default number of workers)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _failed(task: Task, error: str) -> dict:
    return {"run": task.index, "run_id": task.run_id, "status": "failed", "error": error,
            "params": dict(task.params), "sample": task.sample, "metrics": {}, "signals": None,
            "wall_time_s": None, "cpu_time_s": None, "worker": None}


TASK_SECONDS = 0.1   # automatic chunking: about this much work per round trip to a worker [s]
MAX_CHUNK = 64


class _Chunker:
    """How many runs go to a worker in one task: ``chunk`` if given, else (automatic) enough
    runs for about TASK_SECONDS from the mean wall time of the runs finished so far (one run
    until a run has finished), and never more than a quarter of what is left per worker, so
    that the workers finish together."""

    def __init__(self, chunk: int | None, workers: int):
        self.fixed, self.workers = chunk, max(1, int(workers))
        self.total, self.n = 0.0, 0

    def seen(self, rec: dict) -> None:
        if rec.get("wall_time_s"):
            self.total += rec["wall_time_s"]
            self.n += 1

    def size(self, left: int) -> int:
        if self.fixed:
            return max(1, min(self.fixed, left))
        if not self.n:
            return 1
        k = int(TASK_SECONDS / max(self.total / self.n, 1e-6))
        return max(1, min(k, MAX_CHUNK, left // (4 * self.workers)))


def _serial(job, tasks, on_record, **_):
    from .batch_worker import release
    try:
        for t in tasks:
            on_record(run_task(job, t))
    finally:
        release(job)  # this process is no worker: the sweep does not leave its extractions behind


def _died(procs) -> str:
    codes = [p.exitcode for p in procs if p.exitcode not in (None, 0)]
    if not codes:
        return "worker process died while running this run"
    c = codes[0]
    if c == 255:  # multiprocessing's forkserver also reports 255 when it could not read the status
        return "worker process died while running this run (exit code 255, or a status the forkserver lost)"
    return f"worker process died while running this run ({f'killed by signal {-c}' if c < 0 else f'exit code {c}'})"


def _pool(job, queue, n, ctx, on_record, suspects, chunker, scratch=None) -> None:
    """Run tasks from queue on an n-process pool until it is empty or the pool breaks.

    Runs go in chunks (``chunker``). When a worker dies every chunk in flight fails with
    BrokenProcessPool; their runs go to suspects (the runs of a chunk that had finished
    before are lost with it and run again). With n == 1 and one run in flight (isolation)
    the run in flight is the one that killed it.
    """
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    from .batch_worker import init_worker, run_chunk
    isolate = n == 1 and queue is suspects
    limit = 1 if isolate else n + 1
    ex = ProcessPoolExecutor(n, mp_context=ctx, initializer=init_worker, initargs=(job, None, scratch))
    procs = []
    try:
        inflight = {}
        while queue or inflight:
            while queue and len(inflight) < limit:
                k = 1 if isolate else chunker.size(len(queue))
                batch = [queue.popleft() for _ in range(k)]
                inflight[ex.submit(run_chunk, job, batch)] = batch
                procs = list(getattr(ex, "_processes", {}).values()) or procs
            done, _ = wait(inflight, return_when=FIRST_COMPLETED)
            broken = []
            for f in done:
                batch = inflight.pop(f)
                try:
                    recs = f.result()
                except BrokenProcessPool:
                    broken.extend(batch)
                    continue
                except Exception as e:
                    recs = [_failed(t, f"{type(e).__name__}: {e}") for t in batch]
                for rec in recs:
                    chunker.seen(rec)
                    on_record(rec)
            if broken:
                for batch in inflight.values():
                    broken.extend(batch)
                if isolate and len(broken) == 1:
                    on_record(_failed(broken[0], _died(procs)))
                else:
                    suspects.extend(broken)
                return
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def _mp_context(mp_context):
    """The start method's context; the forkserver is started at once, so that it imports the
    worker's modules while this process still reads the target."""
    import multiprocessing as mp
    from multiprocessing.context import BaseContext
    if isinstance(mp_context, BaseContext):
        return mp_context
    if mp_context is None:
        mp_context = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
    ctx = mp.get_context(mp_context)
    if mp_context == "forkserver":
        ctx.set_forkserver_preload(["co_sim.batch_worker", "co_sim.ssp", "fmpy"])
        from multiprocessing import forkserver
        forkserver.ensure_running()
    return ctx


def _processes(job, tasks, on_record, workers=None, mp_context=None, chunk=None, scratch=None, **_):
    ctx = _mp_context(mp_context)
    workers = int(workers or cores())
    chunker = _Chunker(chunk, workers)
    pending, suspects = deque(tasks), deque()
    while pending or suspects:
        if suspects:  # one at a time in a fresh process, to find the run that kills its worker
            _pool(job, suspects, 1, ctx, on_record, suspects, chunker, scratch)
        else:
            _pool(job, pending, min(workers, len(pending)), ctx, on_record, suspects, chunker, scratch)


def _dask(job, tasks, on_record, workers=None, scheduler=None, chunk=None, scratch=None, **_):
    from concurrent.futures import CancelledError

    import dask
    from distributed import Client, LocalCluster, as_completed
    from distributed.scheduler import KilledWorker

    from .batch_dask import ScratchPlugin
    from .batch_worker import release, run_chunk
    cluster = None
    if scheduler:
        client = Client(scheduler, timeout=30)
    else:
        # one task per one-thread worker process, and a run that kills its worker fails at once;
        # no sampling of the run's stack every 10 ms (profiler) nor of the GIL every 1 ms (they
        # cost the runs CPU time)
        with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                              "distributed.scheduler.worker-saturation": 1.0,
                              "distributed.worker.profile.enabled": False,
                              "distributed.admin.system-monitor.gil.enabled": False}):
            cluster = LocalCluster(n_workers=int(workers or cores()), threads_per_worker=1,
                                   processes=True, dashboard_address=None, silence_logs=logging.CRITICAL)
            client = Client(cluster)
    try:
        if cluster is not None and scratch is not None:  # our own workers extract into the sweep's folder
            client.register_plugin(ScratchPlugin(scratch))
        threads = sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()) or 1
        # our own workers read the archive where it is; remote ones get it scattered (again when
        # the workers holding it died: the tasks needing it are then cancelled)
        archive = None if cluster is not None else Path(job.path).read_bytes()
        data = [None if archive is None else client.scatter(archive, broadcast=True, hash=False)]
        lost = {"scatters": 0}
        tag = os.urandom(4).hex()
        chunker = _Chunker(chunk, threads)
        queue, futures, done = deque(tasks), {}, as_completed()
        # one task per worker thread at a time: chunks follow the run times, and a worker that dies
        # holds no other run the scheduler would blame (allowed-failures 0)
        window = threads
        retried: set[str] = set()

        def submit(batch):
            key = f"co-sim-runs-{batch[0].run_id}-{len(futures) + len(queue)}-{os.urandom(3).hex()}-{tag}"
            f = client.submit(run_chunk, job, batch, data[0], key=key, pure=False)
            futures[f] = batch
            done.add(f)

        def top_up():
            while queue and len(futures) < window:
                submit([queue.popleft() for _ in range(chunker.size(len(queue)))])

        top_up()
        for f in done:
            batch = futures.pop(f)
            try:
                recs = f.result()
            except KilledWorker as e:
                # again one run per task, and a run once more alone: only the run that kills its worker fails
                again = [t for t in batch if len(batch) > 1 or t.run_id not in retried]
                if again:
                    for t in again:
                        if len(batch) == 1:
                            retried.add(t.run_id)
                        submit([t])
                    f.release()
                    continue
                recs = [_failed(batch[0], f"worker process died while running this run, twice (Dask KilledWorker: {e})")]
            except CancelledError as e:
                if archive is not None and lost["scatters"] < 10:
                    lost["scatters"] += 1
                    data[0] = client.scatter(archive, broadcast=True, hash=False)
                    submit(batch)
                    continue
                recs = [_failed(t, f"{type(e).__name__}: {e}") for t in batch]
            except Exception as e:
                recs = [_failed(t, f"{type(e).__name__}: {e}") for t in batch]
            for rec in recs:
                chunker.seen(rec)
                on_record(rec)
            f.release()
            top_up()
    finally:
        if cluster is None:  # the scheduler's workers outlive the sweep: they let go of its target
            try:
                client.run(release, job)
            except Exception:
                pass
        client.close()
        if cluster is not None:
            cluster.close()


_RUNNERS = {"serial": _serial, "processes": _processes, "dask": _dask}


# -- the sweep ---------------------------------------------------------------------------------------
@dataclass
class SweepResult:
    rows: list[dict]                  # one per run of the sweep, in run order (see runs.csv)
    ran: list[str]                    # run_ids run this time
    skipped: list[str]                # run_ids found in the output folder
    out: Path
    files: list[Path] = field(default_factory=list)
    wall_time: float = 0.0

    @property
    def n_failed(self) -> int:
        return sum(r["status"] != "ok" for r in self.rows)

    def column(self, name: str) -> np.ndarray:
        """A parameter or metric over the runs (NaN where a run failed)."""
        vals = [r["params"].get(name, r["metrics"].get(name, np.nan)) for r in self.rows]
        return np.array([np.nan if v is None else v for v in vals], dtype=float)


def sweep(target: str | Path, grid: Mapping[str, Sequence] | None = None,
          samples: Mapping[str, Any] | None = None, runs: int | None = None, seed: int = 0,
          constants: Mapping[str, Any] | None = None, metrics: Sequence[str | Metric] = (),
          out: str | Path = "sweep", executor: str = "processes", workers: int | None = None,
          scheduler: str | None = None, stop: float | None = None, step: float | None = None,
          start: float | None = None, algorithm: str | None = None, record: Sequence[str] | None = None,
          seed_param: str | None = None, signals: bool = True, plots: bool = True,
          retry_failed: bool = False, progress: bool = True, mp_context: str | None = None,
          chunk: int | None = None) -> SweepResult:
    """Run a grid sweep and/or seeded Monte Carlo of an SSP system or a single FMU (module docstring).

    grid: {ref: values}; samples: {ref: Normal|Uniform|LogNormal}; constants: {ref: value} for
    every run; refs are 'instance.variable' for a system, the variable name for an FMU.
    metrics: 'NAME=func(signals..., numbers...)' strings (functions: ``METRIC_FUNCS``) or
    :class:`Metric`; by default the final value of every recorded signal.
    mp_context: start method of the worker processes (default forkserver where available).
    chunk: runs per task sent to a worker (processes, dask); default automatic (``_Chunker``).
    """
    t0 = time.perf_counter()
    if executor not in EXECUTORS:
        raise SweepError(f"executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if scheduler and executor != "dask":
        raise SweepError("--scheduler needs the dask executor")
    if workers is not None and (int(workers) != workers or workers < 1):
        raise SweepError(f"--workers must be an integer >= 1, got {workers!r}")
    if chunk is not None and (int(chunk) != chunk or chunk < 1):
        raise SweepError(f"--chunk must be an integer >= 1, got {chunk!r}")
    if executor == "processes":
        mp_context = _mp_context(mp_context)
    tgt = load_target(target)
    grid = {ref: _check_param(tgt, ref, vals, "--param") for ref, vals in (grid or {}).items()}
    constants = {ref: _check_param(tgt, ref, [v], "constant")[0] for ref, v in (constants or {}).items()}
    samples = dict(samples or {})
    for ref in samples:
        _check_param(tgt, ref, [], "--sample")
        if tgt.variables[ref][1] != "Real":
            raise SweepError(f"--sample {ref!r}: {ref} is {tgt.variables[ref][1]}; only Real parameters are sampled")
    if seed_param is not None:
        _check_param(tgt, seed_param, [0], "--seed-param")
    both = (set(grid) & set(samples)) | (set(constants) & (set(grid) | set(samples)))
    if both:
        raise SweepError(f"parameter(s) {', '.join(sorted(both))} given more than once")
    if int(seed) != seed:
        raise SweepError(f"--seed must be an integer, got {seed!r}")
    seed = int(seed)

    start = tgt.start if start is None else float(start)
    stop = tgt.stop if stop is None else float(stop)
    step = tgt.step if step is None else float(step)
    if stop is None or step is None:
        raise SweepError(f"give --stop and --step ({tgt.path.name} does not define them)")
    if not (step > 0 and math.isfinite(step)) or not stop > start:
        raise SweepError(f"need step > 0 and stop > start, got step={step!r}, start={start!r}, stop={stop!r}")
    algorithm = algorithm or tgt.algorithm or "jacobi"
    if tgt.kind == "ssp":
        from .system import ALGORITHMS
        if algorithm not in ALGORITHMS:
            raise SweepError(f"--algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
    recorded = list(record) if record else list(tgt.outputs)
    for r in recorded:
        if r not in tgt.variables:
            close = difflib.get_close_matches(r, list(tgt.variables), n=3, cutoff=0.5)
            raise SweepError(f"--record {r!r}: no such variable" + (f"; closest: {', '.join(close)}" if close else ""))
    ms = [m if isinstance(m, Metric) else Metric.parse(m) for m in metrics] or \
        [Metric(f"final({s})", "final", [s]) for s in recorded if tgt.variables[s][1] != "String"]
    names = [m.name for m in ms]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise SweepError(f"metric name(s) {', '.join(sorted(dup))} used twice")
    for m in ms:
        for s in m.signals:
            _check_signal(tgt, s, recorded, f"metric {m.name!r}")
    param_cols = list(grid) + list(samples) + list(constants)
    clash = set(names) & set(param_cols)
    if clash:
        raise SweepError(f"metric name(s) {', '.join(sorted(clash))} are also parameters")

    tasks = plan(grid, samples, runs, seed, constants, seed_param)
    manifest = {"target": tgt.path.name, "kind": tgt.kind, "sha256": tgt.sha256,
                "experiment": {"start": start, "stop": stop, "step": step, "algorithm": algorithm},
                "record": list(record) if record else None, "metrics": {m.name: m.spec for m in ms},
                "seed_param": seed_param}
    store = Store(out, manifest)
    # workers on this machine write the signal files themselves (the main process only journals);
    # workers of a scheduler given by address may not see the folder and send the signals back
    local = executor != "dask" or not scheduler
    if signals and local:
        store.signals.mkdir(exist_ok=True)
    job = Job(tgt.kind, tgt.sha256, str(tgt.path.resolve()), tgt.path.name, start, stop, step, algorithm,
              tuple(record) if record else None, tuple(ms), bool(signals),
              str(store.signals.resolve()) if signals and local else None)
    done = store.done()
    keep = {rid: rec for rid, rec in done.items() if rec["status"] == "ok" or not retry_failed}
    todo = [t for t in tasks if t.run_id not in keep]
    skipped = [t.run_id for t in tasks if t.run_id in keep]
    ran: list[str] = []
    fresh: dict[str, dict] = {}
    counts = {"failed": 0}

    bar = None
    if progress and todo:
        from tqdm import tqdm
        bar = tqdm(total=len(todo), unit="run", desc=f"sweep {tgt.path.name}", dynamic_ncols=True,
                   file=sys.stderr)
        bar.set_postfix(failed=0)

    def on_record(rec):
        rec = store.add(rec)
        fresh[rec["run_id"]] = rec
        ran.append(rec["run_id"])
        if rec["status"] != "ok":
            counts["failed"] += 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix(failed=counts["failed"])

    # worker processes started for this sweep make their temporary folders in here, removed
    # at the end even when a worker was killed before it could clean up
    scratch = tempfile.mkdtemp(prefix="co_sim_sweep_") if todo and executor != "serial" and local else None
    try:
        if todo:
            _RUNNERS[executor](job, todo, on_record, workers=workers, scheduler=scheduler,
                               mp_context=mp_context, chunk=chunk, scratch=scratch)
    finally:
        if bar is not None:
            bar.close()
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)
    by_id = {**keep, **fresh}
    rows = []
    for t in tasks:
        r = dict(by_id[t.run_id])
        r["run"] = t.index
        rows.append(r)
    files = store.write_table(rows, param_cols, names)
    if plots:
        files += store.plot(rows, param_cols, names)
    return SweepResult(rows, ran, skipped, store.out, files, time.perf_counter() - t0)


# -- command line -------------------------------------------------------------------------------------------
def main(argv=None) -> int:
    funcs = "; ".join(METRIC_HELP[f] for f in METRIC_FUNCS)
    p = argparse.ArgumentParser(
        prog="co-sim sweep", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Grid sweep or seeded Monte Carlo over the parameters of an SSP system or one FMU.",
        epilog=f"metric functions: {funcs}.\n\nExit status: 0 all runs ok, 1 some runs failed, 2 bad input.")
    p.add_argument("target", help="SYSTEM.ssp, or MODEL.fmu (a single co-simulation FMU)")
    p.add_argument("--param", action="append", default=[], metavar="REF=START:STOP:COUNT",
                   help="grid over a parameter (also REF=V1,V2,... or REF=VALUE); REF is instance.variable "
                        "(a variable name for an FMU); repeatable, the grid is the product")
    p.add_argument("--sample", action="append", default=[], metavar="REF=DIST(A,B)",
                   help="Monte Carlo parameter: normal(mu,sigma), uniform(low,high) or lognormal(mu,sigma)")
    p.add_argument("--runs", type=int, help="Monte Carlo samples (per grid point)")
    p.add_argument("--seed", type=int, default=0, help="Monte Carlo seed (default: %(default)s)")
    p.add_argument("--seed-param", metavar="REF", help="integer parameter given a seed per sample (FMU noise)")
    p.add_argument("--metric", action="append", default=[], metavar="NAME=FUNC(ARGS)",
                   help="a metric per run, e.g. err=distance(robot.x,robot.y,1.5,0); repeatable "
                        "(default: final value of every recorded signal)")
    p.add_argument("--record", action="append", metavar="SIGNAL", help="signal to record (default: outputs)")
    p.add_argument("--stop", type=float, help="stop time [s] (default: the target's)")
    p.add_argument("--step", type=float, help="communication step [s] (default: the target's)")
    p.add_argument("--start", type=float, help="start time [s] (default: the target's, else 0)")
    p.add_argument("--algorithm", help="jacobi or gauss-seidel (systems; default: the SSP's, else jacobi)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on this Dask scheduler")
    g.add_argument("--dask", action="store_true", help="run on a Dask LocalCluster of --workers processes")
    g.add_argument("--serial", action="store_true", help="run in this process, one run after another")
    p.add_argument("--workers", type=int, help="local worker processes (default: all cores)")
    p.add_argument("--chunk", type=int, help="runs per task sent to a worker (default: automatic, about "
                   f"{TASK_SECONDS:g} s of runs per task)")
    p.add_argument("--out", default="sweep", help="output folder (default: %(default)s)")
    p.add_argument("--retry-failed", action="store_true", help="rerun the failed runs found in --out")
    p.add_argument("--no-signals", action="store_true", help="do not keep the per-run signal files")
    p.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    executor = "dask" if (a.scheduler or a.dask) else "serial" if a.serial else "processes"
    try:
        grid = dict(parse_grid(x) for x in a.param)
        if len(grid) != len(a.param):
            raise SweepError("a parameter is given twice with --param")
        samples = dict(parse_sample(x) for x in a.sample)
        if len(samples) != len(a.sample):
            raise SweepError("a parameter is given twice with --sample")
        constants = {k: v[0] for k, v in list(grid.items()) if len(v) == 1}
        grid = {k: v for k, v in grid.items() if len(v) > 1}
        res = sweep(a.target, grid=grid, samples=samples, runs=a.runs, seed=a.seed, constants=constants,
                    metrics=a.metric, out=a.out, executor=executor, workers=a.workers, scheduler=a.scheduler,
                    stop=a.stop, step=a.step, start=a.start, algorithm=a.algorithm, record=a.record,
                    seed_param=a.seed_param, signals=not a.no_signals, plots=not a.no_plots,
                    retry_failed=a.retry_failed, progress=not a.no_progress, chunk=a.chunk)
    except (SweepError, ValueError, FileNotFoundError, FmuError) as e:
        print(f"co-sim sweep: {e}", file=sys.stderr)
        return 2
    n, nf = len(res.rows), res.n_failed
    print(f"{n} runs ({len(res.ran)} run now, {len(res.skipped)} already in {res.out}), {nf} failed, "
          f"{res.wall_time:.2f} s -> {res.out / 'runs.csv'}")
    for r in res.rows:
        if r["status"] != "ok":
            print(f"  run {r['run']} ({r['run_id']}) failed: {r['error'].splitlines()[0] if r['error'] else ''}",
                  file=sys.stderr)
    return 1 if nf else 0


if __name__ == "__main__":
    sys.exit(main())
