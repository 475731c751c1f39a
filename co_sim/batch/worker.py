"""Worker side of batch runs: a per-process cache of loaded systems/FMUs, one run, its metrics.

Every worker process (local or Dask) keeps, per thread, one runner per target (keyed by the
SHA-256 of the archive): the archive is extracted and each FMU instantiated on the first run,
then reset (``fmi2Reset``/``fmi3Reset``) and given the run's parameters for every later run.
Each runner counts its extractions, instantiations and resets (``stats``, reported per run).
The instances of a run that failed are freed and instantiated again for the next run (after
an error FMI allows only reset or free, after a fatal error only free); a failing reset does
the same. A task is one run (``run_task``) or a chunk of runs (``run_chunk``); with
``Job.signals_dir`` the worker writes each run's signal file itself and returns only the row.
``release`` closes a target's runners (instances, extraction folders) when a sweep ends.
"""

from __future__ import annotations

import atexit
import os
import shutil
import socket
import tempfile
import threading
import time
import traceback
import warnings
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import kernel
from ..fmu import FmuComponent
from .metrics import RunData
from .prepared import NotChunked, NotPrepared, PreparedSystem, same

_local = threading.local()
_all_runners: list = []   # (key, the thread's cache, runner) of every thread
_copies: list = []
_lock = threading.Lock()
_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}


# -- what a run is -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Job:
    """Everything a worker needs besides the run's parameters (sent once per task, small)."""

    kind: str                      # "ssp" (a system) or "fmu" (a single FMU, fmpy semantics)
    sha256: str                    # of the archive: the cache key
    path: str                      # the archive on this machine (used when data is None)
    name: str                      # file name, for the temporary copy made from data
    start: float
    stop: float
    step: float
    algorithm: str = "jacobi"
    record: tuple | None = None    # signals to record; None: every output
    metrics: tuple = ()
    keep_signals: bool = True
    signals_dir: str | None = None  # the worker writes <signals_dir>/<run_id>.csv itself (a shared
    #                                 folder); None: the signals go back in the record
    signals_format: str = "csv"     # or "npy" (store.write_signals)
    kernel: bool = True            # the compiled kernel and the prepared fast path (CO_SIM_KERNEL of
    #                                the sweep's process); False: the Python loop, as before issue 18
    cache: str | None = None       # folder of the shared extractions (archive.cached_extract); None:
    #                                each worker extracts the target into its own temporary folder


@dataclass
class Task:
    index: int
    run_id: str
    params: dict
    sample: int | None = None
    fmu_seed: dict = field(default_factory=dict)


# -- a system loaded once per worker -------------------------------------------------------------
class SystemRunner:
    """An SSP system loaded once; runs it with per-run parameter overrides.

    Its FMU instances are kept between runs (``FmuComponent(reuse=True)``): reset, not freed,
    when a run ends well; freed after a failed run (after an error FMI allows only reset or
    free, after a fatal error only free), so the next run instantiates them again.
    """

    def __init__(self, archive: Path, cache: str | None = None):
        from ..ssp import import_ssp
        self.ssp = import_ssp(archive, cache=cache)
        self.fmus: list[FmuComponent] = []
        self.base = {}
        self.prepared = None        # PreparedSystem of the last experiment, False: not possible
        self._prepared_key = None
        self.fast_runs = 0
        self.reset_checks = 0
        self.fast_fallbacks = 0
        self.chunk_broken = False   # the chunked path failed once (not a run): runs one by one
        try:
            for name, inst in self.ssp.system.instances.items():
                c = inst.component
                if isinstance(c, FmuComponent):
                    inst.component = FmuComponent(name, c.path, unzipdir=c.unzipdir, model_description=c.md,
                                                  reuse=True)
                    self.fmus.append(inst.component)
                self.base[name] = dict(inst.parameters)
        except BaseException:
            self.ssp.close()
            raise

    @property
    def stats(self) -> dict:
        return {"extractions": 1, "instantiations": sum(c.counts["instantiations"] for c in self.fmus),
                "resets": sum(c.counts["resets"] for c in self.fmus), "fast_runs": self.fast_runs,
                "fast_fallbacks": self.fast_fallbacks}

    def run(self, job: Job, params: dict) -> RunData:
        sysm = self.ssp.system
        if job.record is not None:
            sysm.recorded = list(job.record)
        per = {n: dict(b) for n, b in self.base.items()}
        for ref, val in params.items():
            inst, var = ref.split(".", 1)
            per[inst][var] = val
        if job.kernel and self.prepared is not False:
            try:
                res = self._run_prepared(job, per)
                self.fast_runs += 1
                return _data(res)
            except NotPrepared:
                self.prepared = False
            except Exception:
                self.fast_fallbacks += 1   # the run again on the per-run path below, which reports what failed
        for n, inst in sysm.instances.items():
            c = inst.component
            if isinstance(c, FmuComponent):
                c.clear_parameters()
            c.set_parameters(per[n])
        try:
            res = sysm.run(stop=job.stop, step=job.step, start=job.start, algorithm=job.algorithm)
        except BaseException as e:
            for c in self.fmus:
                c.free()
            part = getattr(e, "result", None)
            if part is not None and part.n_rows:
                e.partial = _data(part)
            raise
        return _data(res)

    def _run_prepared(self, job: Job, per: dict):
        """The run on the prepared fast path (``co_sim.batch.prepared``). Before the first run
        on reset instances, the last run made on fresh instances is made again on the reset
        ones and compared bit for bit (that check is not counted in ``stats``)."""
        sysm = self.ssp.system
        key = (job.start, job.stop, job.step, job.algorithm, tuple(sysm.recorded or ()))
        if self.prepared is None or self._prepared_key != key:
            self.prepared = PreparedSystem(sysm, job.algorithm, job.start, job.stop, job.step)
            self._prepared_key = key
        p = self.prepared
        if not p.verified and p.last_fresh is not None and all(c.fmu is not None for c in self.fmus):
            params, want = p.last_fresh
            counts = [dict(c.counts) for c in self.fmus]
            try:
                got = p.run(params)
            finally:
                for c, n in zip(self.fmus, counts):
                    c.counts.update(n)
            p.verified = True
            self.reset_checks += 1
            if not same(got, want):
                p.reset_ok = False
                warnings.warn(f"{job.name}: a run on reset FMU instances differs from the same run on new "
                              "instances (an FMU's reset keeps state); instantiating anew for every run",
                              RuntimeWarning, stacklevel=2)
        return p.run(per)

    def run_chunk(self, job: Job, tasks: list, data: bytes | None = None) -> list[dict]:
        """The records of tasks (as ``run_task`` makes them): runs on the prepared fast path go
        to C a chunk at a time (``PreparedSystem.run_chunk``), the others, a run that fails
        there (run again here, which reports it) and a worker's first runs (instantiating, the
        check of reset against fresh instances) one by one. The wall and CPU times of the runs
        of one C call are their mean."""
        recs, i = [], 0
        while i < len(tasks):
            p = self.prepared
            key = (job.start, job.stop, job.step, job.algorithm, tuple(job.record or self.ssp.system.recorded or ()))
            if not (job.kernel and p and self._prepared_key == key and not self.chunk_broken and p.chunk_ready()):
                recs.append(run_task(job, tasks[i], data))
                i += 1
                continue
            t0, c0 = time.perf_counter(), time.process_time()
            part = tasks[i:]
            try:
                rec, n = p.run_chunk(self.base, [{**t.params, **t.fmu_seed} for t in part])
            except NotPrepared:
                self.prepared = False
                continue
            except NotChunked:
                n = 0
            except Exception as e:   # a fault of the chunked path itself: this worker runs one by one
                self.chunk_broken = True
                warnings.warn(f"{job.name}: the chunked C path failed ({type(e).__name__}: {e}); "
                              "this worker makes its runs one by one", RuntimeWarning, stacklevel=2)
                for c in self.fmus:
                    c.free()
                p.program = None
                n = 0
            out = []
            if n and job.keep_signals and job.signals_dir is not None and job.signals_format == "npy":
                from .store import write_columns
                write_columns(Path(job.signals_dir), p.recorded, p.units, p.types)
            for r in range(n):
                t = part[r]
                self.fast_runs += 1
                out.append(_chunk_record(job, t, rec[r], p))
            stats = self.stats
            if n:
                wall, cpu = (time.perf_counter() - t0) / n, (time.process_time() - c0) / n
                n_fmus = len(self.fmus)
                for j, r in enumerate(out):
                    r.update(wall_time_s=wall, cpu_time_s=cpu, worker=worker_id(), **stats)
                    r["resets"] -= (n - 1 - j) * n_fmus
                    r["fast_runs"] -= n - 1 - j
            recs += out
            i += n
            if i < len(tasks):   # failed or refused in the chunk: once more alone, which reports it
                recs.append(run_task(job, tasks[i], data))
                i += 1
        return recs

    def close(self):
        for c in self.fmus:
            c.close()
        self.ssp.close()


def _data(res) -> RunData:
    n = res.n_rows
    return RunData(res.time[:n], res.names, res.units, res.types, res.values[:n])


class FmuRunner:
    """A single FMU run with ``fmpy.simulate_fmu`` on one extracted copy and one reused instance.

    The FMU logs (with logging on) into a buffer cleared at the start of each run; an error
    of the run quotes it.
    """

    def __init__(self, archive: Path):
        from fmpy import read_model_description
        from ..archive import safe_extract
        self.unzipdir = safe_extract(archive)
        self.stats = {"extractions": 1, "instantiations": 0, "resets": 0}
        self.md = read_model_description(str(self.unzipdir), validate=False)
        self.fmu = None
        self._vars = {v.name: v for v in self.md.modelVariables}
        self._log: deque = deque(maxlen=200)
        self._logger = self._logger2 if self.md.fmiVersion.startswith(("1", "2")) else self._logger3

    def _logger2(self, env, instance, status, category, message):
        text = lambda b: (b or b"").decode(errors="replace") if isinstance(b, (bytes, type(None))) else str(b)
        self._log.append(f"[{_STATUS.get(status, status)}] {text(category)}: {text(message)}")

    def _logger3(self, env, status, category, message):
        self._logger2(env, None, status, category, message)

    def run(self, job: Job, params: dict) -> RunData:
        from fmpy import simulate_fmu
        from fmpy.simulation import instantiate_fmu
        self._log.clear()
        try:
            if self.fmu is None:
                self.fmu = instantiate_fmu(str(self.unzipdir), self.md, "CoSimulation", debug_logging=True,
                                           logger=self._logger)
                self.stats["instantiations"] += 1
            else:
                self.fmu.reset()
                self.stats["resets"] += 1
            res = simulate_fmu(str(self.unzipdir), model_description=self.md, fmu_instance=self.fmu,
                               start_time=job.start, stop_time=job.stop, output_interval=job.step,
                               start_values=dict(params), output=list(job.record) if job.record else None,
                               fmi_type="CoSimulation")
        except Exception as e:
            self._free()
            log = "\n".join(self._log).rstrip()
            raise RuntimeError(f"{job.name}: {type(e).__name__}: {e}"
                               + (f"\n--- log of {job.name} ---\n{log}" if log else " (the FMU logged nothing)")) \
                from e
        except BaseException:
            self._free()
            raise
        names = [n for n in res.dtype.names if n != "time"]
        units = [self._vars[n].unit or "" if n in self._vars else "" for n in names]
        types = ["Real" if self._vars[n].type in ("Real", "Float64", "Float32") else "Integer"
                 for n in names]
        values = np.column_stack([np.asarray(res[n], dtype=float) for n in names]) if names else \
            np.zeros((len(res), 0))
        return RunData(res["time"], names, units, types, values)

    def _free(self):
        if self.fmu is not None:
            try:
                self.fmu.freeInstance()
            except Exception:
                pass
            self.fmu = None

    def close(self):
        self._free()
        shutil.rmtree(self.unzipdir, ignore_errors=True)


# -- the cache and one run -------------------------------------------------------------------------
def _archive(job: Job, data: bytes | None) -> Path:
    if data is None:
        return Path(job.path)
    d = Path(tempfile.gettempdir()) / f"co_sim_batch_{os.getpid()}_{job.sha256[:16]}"
    d.mkdir(parents=True, exist_ok=True)
    _copies.append(d)
    p = d / job.name
    if not p.is_file():   # written whole, then renamed: another thread never reads half of it
        tmp = d / f".{job.name}.{threading.get_ident()}"
        tmp.write_bytes(data)
        os.replace(tmp, p)
    return p


def runner_for(job: Job, data: bytes | None = None):
    cache = getattr(_local, "runners", None)
    if cache is None:
        cache = _local.runners = {}
    key = (job.kind, job.sha256)
    r = cache.get(key)
    if r is None:
        _register_cleanup()
        archive = _archive(job, data)
        r = SystemRunner(archive, job.cache if data is None else None) if job.kind == "ssp" else FmuRunner(archive)
        cache[key] = r
        with _lock:
            _all_runners.append((key, cache, r))
    return r


def init_worker(job: Job, data: bytes | None = None, scratch: str | None = None,
                main_pid: int | None = None) -> None:
    """Process-pool initializer: extract and load the target once in this worker.

    scratch: a folder of the sweep for this process's temporary files (extractions), which
    the sweep removes at the end even if this process is killed. main_pid: the sweep's
    process; this worker is killed when its parent (that process or the forkserver, which
    dies with it) dies. A load error is not raised here (it would break the pool): the first
    run reports it.
    """
    if main_pid is not None:
        die_with_parent()
    if scratch is not None:
        use_scratch(scratch)
    try:
        runner_for(job, data)
    except Exception:
        pass


def die_with_parent(sig: int = 9) -> None:
    """Linux: have the kernel send sig to this process when its parent dies (PR_SET_PDEATHSIG);
    exit at once if the parent is already gone. Elsewhere nothing."""
    import sys
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    parent = os.getppid()
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, sig, 0, 0, 0)   # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:   # the parent died before the request took hold
        os._exit(1)


def use_scratch(scratch: str) -> None:
    """Make this worker process put its temporary folders under scratch."""
    tempfile.tempdir = scratch


def release(job: Job) -> None:
    """Close the runners of job's target in every thread of this process (instances, extraction
    folders, the archive's copy); the next run of it loads it again."""
    key = (job.kind, job.sha256)
    with _lock:
        mine = [e for e in _all_runners if e[0] == key]
        for e in mine:
            _all_runners.remove(e)
        copies = [d for d in _copies if d.name.endswith(job.sha256[:16])]
        for d in copies:
            _copies.remove(d)
    for _, cache, r in mine:
        cache.pop(key, None)
        _close(r)
    for d in copies:
        shutil.rmtree(d, ignore_errors=True)


def _close(r) -> None:
    try:
        r.close()
    except Exception:
        pass


def close_all() -> None:
    with _lock:
        runners = [r for _, _, r in _all_runners]
        _all_runners.clear()
    for r in runners:
        _close(r)
    while _copies:
        shutil.rmtree(_copies.pop(), ignore_errors=True)


atexit.register(close_all)
_finalize_pid = [None]


def _register_cleanup() -> None:
    """Multiprocessing children skip atexit and drop finalizers inherited by fork: register here."""
    if _finalize_pid[0] != os.getpid():
        from multiprocessing import util
        util.Finalize(None, close_all, exitpriority=10)
        _finalize_pid[0] = os.getpid()


_worker_id = [None, ""]   # (pid, id): the host name is looked up once per process


def worker_id() -> str:
    if _worker_id[0] != os.getpid():
        _worker_id[:] = [os.getpid(), f"{socket.gethostname()}:{os.getpid()}"]
    return _worker_id[1]


def run_task(job: Job, task: Task, data: bytes | None = None) -> dict:
    """Run one task; never raises for a failing run (the record says status 'failed' and why)."""
    t0, c0 = time.perf_counter(), time.process_time()
    rec = {"run": task.index, "run_id": task.run_id, "status": "ok", "error": "",
           "params": dict(task.params), "sample": task.sample, "metrics": {}, "signals": None}
    params = {**task.params, **task.fmu_seed}
    runner = None
    try:
        runner = runner_for(job, data)
        with kernel.enabled_as(job.kernel):
            data_ = runner.run(job, params)
        for m in job.metrics:
            try:
                rec["metrics"][m.name] = m(data_, params)
            except Exception as e:
                raise RuntimeError(f"metric {m.name!r} ({m.spec}): {type(e).__name__}: {e}") from e
        if job.keep_signals:
            _keep_signals(job, rec, data_)
    except Exception as e:
        rec["status"] = "failed"
        msg = str(e) or type(e).__name__
        rec["error"] = msg if isinstance(e, (RuntimeError, ValueError, KeyError)) else \
            f"{type(e).__name__}: {msg}"
        rec["traceback"] = traceback.format_exc(limit=8)
        part = getattr(e, "partial", None)
        if job.keep_signals and part is not None:  # the rows recorded up to the failure
            try:
                _keep_signals(job, rec, part)
            except Exception as e2:
                rec["error"] += f"; the rows up to the failure were not kept ({e2})"
    rec["wall_time_s"] = time.perf_counter() - t0
    rec["cpu_time_s"] = time.process_time() - c0
    rec["worker"] = worker_id()
    rec.update({k: int(v) for k, v in getattr(runner, "stats", {}).items()})
    return rec


def run_chunk(job: Job, tasks: list[Task], data: bytes | None = None) -> list[dict]:
    """Several runs in one round trip to the worker, one record each (in order); a native
    system's runs on the prepared fast path go to C together (``SystemRunner.run_chunk``)."""
    if job.kind == "ssp" and job.kernel and len(tasks) > 1:
        try:
            runner = runner_for(job, data)
        except Exception:
            runner = None
        if isinstance(runner, SystemRunner):
            with kernel.enabled_as(job.kernel):
                return runner.run_chunk(job, tasks, data)
    return [run_task(job, t, data) for t in tasks]


def _chunk_record(job: Job, task: Task, rows: np.ndarray, p) -> dict:
    """The record of a run done in a chunk (rows: time [s] and the recorded signals), as run_task."""
    rec = {"run": task.index, "run_id": task.run_id, "status": "ok", "error": "",
           "params": dict(task.params), "sample": task.sample, "metrics": {}, "signals": None}
    if job.keep_signals and job.signals_dir is None:   # the record keeps them, not the chunk's buffer
        rows = rows.copy()
    data = RunData(rows[:, 0], p.recorded, p.units, p.types, rows[:, 1:])
    data.block = rows
    params = {**task.params, **task.fmu_seed}
    try:
        for m in job.metrics:
            try:
                rec["metrics"][m.name] = m(data, params)
            except Exception as e:
                raise RuntimeError(f"metric {m.name!r} ({m.spec}): {type(e).__name__}: {e}") from e
        if job.keep_signals and job.signals_dir is not None and job.signals_format == "npy":
            from .store import write_npy_rows
            path = f"{job.signals_dir}/{task.run_id}.npy"
            try:
                write_npy_rows(rows, path, f"{job.signals_dir}/.{task.run_id}.npy.{os.getpid()}.tmp")
            except OSError as e:
                raise OSError(f"signals file {path}: {e.strerror or e}") from e
            rec["signals_file"] = path
        elif job.keep_signals:
            _keep_signals(job, rec, data)
    except Exception as e:
        rec["status"] = "failed"
        rec["error"] = str(e) if isinstance(e, (RuntimeError, ValueError, KeyError)) else f"{type(e).__name__}: {e}"
        rec["traceback"] = traceback.format_exc(limit=8)
    return rec


def _keep_signals(job: Job, rec: dict, data: RunData) -> None:
    """The run's signals into the record, or (with ``job.signals_dir``) into its CSV file.

    The file appears whole or not at all (written beside it, then renamed).
    """
    if job.signals_dir is None:
        rec["signals"] = {"time": data.time, "names": data.names, "units": data.units,
                          "types": data.types, "values": data.values}
        return
    from .store import write_signals
    path = Path(job.signals_dir) / f"{rec['run_id']}.{job.signals_format}"
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write_signals(data, tmp, job.signals_format)
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise OSError(f"signals file {path}: {e.strerror or e}") from e
    rec["signals_file"] = str(path)
