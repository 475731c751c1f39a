"""``sweep()``: a :class:`SweepSpec` (or its fields as keywords) checked against its target,
planned, run on an executor into its output folder; :class:`SweepResult`."""

from __future__ import annotations

import dataclasses
import logging
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import kernel
from . import executors
from .metrics import Metric
from .plan import Plan
from .spec import SweepError, SweepSpec, check_experiment
from .store import Store, SweepAborted
from .target import check_param, check_signal, load_target
from .worker import Job

log = logging.getLogger("co_sim.batch")


@dataclass
class SweepResult:
    rows: list[dict]                  # one per run of the sweep, in run order (see runs.csv)
    ran: list[str]                    # run_ids run this time
    skipped: list[str]                # run_ids found in the output folder
    out: Path
    files: list[Path] = field(default_factory=list)
    wall_time: float = 0.0
    repaired: list[str] = field(default_factory=list)   # what was cleaned up in the folder first

    @property
    def n_failed(self) -> int:
        return sum(r["status"] != "ok" for r in self.rows)

    def column(self, name: str) -> np.ndarray:
        """A parameter or metric over the runs (NaN where a run failed)."""
        vals = [r["params"].get(name, r["metrics"].get(name, np.nan)) for r in self.rows]
        return np.array([np.nan if v is None else v for v in vals], dtype=float)


def sweep(target: str | Path | SweepSpec, *args, **fields) -> SweepResult:
    """Run a grid sweep and/or seeded Monte Carlo of an SSP system or a single FMU.

    target: a :class:`SweepSpec`, or the target's path with the other fields of SweepSpec as
    keywords, or positional in the order of SweepSpec (``sweep(spec, **fields)`` replaces those
    fields of spec). Raises
    :class:`SweepError` (a ValueError) for a sweep that cannot be run as asked, before any run;
    :class:`SweepAborted` if results could no longer be kept (what was kept stays).
    """
    t0 = time.perf_counter()
    if isinstance(target, SweepSpec):
        if args:
            raise TypeError("sweep(spec, ...) takes the fields to replace as keywords")
        spec = dataclasses.replace(target, **fields) if fields else target
    else:
        spec = SweepSpec(target, *args, **fields)
    context = executors.mp_context(spec.mp_context) if spec.executor == "processes" else None
    cache, own = _extraction_cache(spec)
    try:
        return _sweep(spec, context, cache, t0)
    finally:
        if own:   # the workers are gone
            import shutil
            shutil.rmtree(cache, ignore_errors=True)


def _extraction_cache(spec) -> tuple[Path | None, bool]:
    """(folder, removed at the end) of the extractions the sweep's process shares with its workers
    on this machine (``archive.cached_extract``): $CO_SIM_EXTRACT_CACHE if set (kept, shared by
    every sweep using it), none with CO_SIM_EXTRACT_CACHE=off or a scheduler given by address,
    else a temporary folder of this sweep."""
    import os
    import tempfile
    env = os.environ.get("CO_SIM_EXTRACT_CACHE", "").strip()
    if env.lower() in ("off", "0", "no", "false") or (spec.executor == "dask" and spec.scheduler):
        return None, False
    if env:
        return Path(env), False
    return Path(tempfile.mkdtemp(prefix="co_sim_sweep_")), True


def _sweep(spec, context, cache, t0) -> SweepResult:
    tgt = load_target(spec.target, cache)
    grid = {ref: check_param(tgt, ref, vals, "grid") for ref, vals in spec.grid.items()}
    constants = {ref: check_param(tgt, ref, [v], "constants")[0] for ref, v in spec.constants.items()}
    for ref in spec.samples:
        check_param(tgt, ref, [], "samples")
        if tgt.variables[ref][1] != "Real":
            raise SweepError(f"samples {ref!r}: {ref} is {tgt.variables[ref][1]}; only Real parameters are sampled",
                             "samples")
    if spec.seed_param is not None:   # seeds are 0 .. 2**31 - 1
        check_param(tgt, spec.seed_param, [0, 0x7FFFFFFF], "seed_param")

    start, stop, step = check_experiment(
        tgt.start if spec.start is None else spec.start, tgt.stop if spec.stop is None else spec.stop,
        tgt.step if spec.step is None else spec.step, tgt.kind == "ssp", tgt.path.name)
    algorithm = spec.algorithm or tgt.algorithm or "jacobi"
    if tgt.kind == "ssp":
        from ..system import ALGORITHMS
        if algorithm not in ALGORITHMS:
            raise SweepError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}", "algorithm")
    record = spec.record
    recorded = list(record) if record else list(tgt.outputs)
    for r in recorded:
        if r not in tgt.variables:
            import difflib
            close = difflib.get_close_matches(r, list(tgt.variables), n=3, cutoff=0.5)
            raise SweepError(f"record {r!r}: no such variable" + (f"; closest: {', '.join(close)}" if close else ""),
                             "record")
    ms = spec.metrics or [Metric(f"final({s})", "final", [s]) for s in recorded if tgt.variables[s][1] != "String"]
    names = [m.name for m in ms]
    for m in ms:
        for s in m.signals:
            check_signal(tgt, s, recorded, f"metric {m.name!r}")
    param_cols = list(grid) + list(spec.samples) + list(constants)

    tasks = Plan(grid, spec.samples, spec.runs, spec.seed, constants, spec.seed_param)
    manifest = {"target": tgt.path.name, "kind": tgt.kind, "sha256": tgt.sha256,
                "experiment": {"start": start, "stop": stop, "step": step, "algorithm": algorithm},
                "record": list(record) if record else None, "metrics": {m.name: m.spec for m in ms},
                "seed_param": spec.seed_param,
                **({"signals_format": spec.signals_format} if spec.signals_format != "csv" else {})}
    store = Store(spec.out, manifest, spec.signals_format)
    for note in store.repaired:
        log.warning("sweep %s: %s", store.out, note)
    try:
        return _run(spec, tgt, tasks, store, ms, names, param_cols, start, stop, step, algorithm, context, t0,
                    cache)
    finally:
        store.close()


def _run(spec, tgt, tasks, store, ms, names, param_cols, start, stop, step, algorithm, context, t0, cache=None):
    # workers on this machine write the signal files themselves (the main process only journals);
    # workers of a scheduler given by address may not see the folder and send the signals back
    local = spec.executor != "dask" or not spec.scheduler
    try:
        if spec.signals and local:
            store.signals.mkdir(exist_ok=True)
    except OSError as e:
        raise SweepAborted(f"signals folder {store.signals}: {e.strerror or e}") from None
    record = spec.record
    job = Job(tgt.kind, tgt.sha256, str(tgt.path.resolve()), tgt.path.name, start, stop, step, algorithm,
              tuple(record) if record else None, tuple(ms), spec.signals,
              str(store.signals.resolve()) if spec.signals and local else None, spec.signals_format,
              kernel.enabled(), None if cache is None else str(cache))
    done = store.done()
    keep = {rid: rec for rid, rec in done.items() if rec["status"] == "ok" or not spec.retry_failed}
    pool = scratch = None
    if spec.executor == "processes" and len(tasks) > len(keep):   # some run to do: its workers load the
        scratch = str(store.make_scratch().resolve())              # target while the tasks are made
        pool = executors.prestart(job, min(int(spec.workers or executors.cores()), len(tasks) - len(keep)),
                                  context, scratch)
    try:
        return _run_tasks(spec, tgt, tasks, store, ms, names, param_cols, job, keep, local, context, t0, scratch,
                          pool)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)


def _run_tasks(spec, tgt, tasks, store, ms, names, param_cols, job, keep, local, context, t0, scratch, pool):
    tasks = list(tasks)   # once: each task's samples, FMU seed and run id cost ~0.3 ms to make
    todo = [t for t in tasks if t.run_id not in keep]
    skipped = [t.run_id for t in tasks if t.run_id in keep]
    ran: list[str] = []
    fresh: dict[str, dict] = {}
    counts = {"failed": 0}

    bar = None
    if spec.progress and todo:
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

    # worker processes started for this sweep make their temporary folders in the folder's
    # scratch, removed at the end, or by the next sweep on the folder if this one is killed
    if scratch is None:
        scratch = str(store.make_scratch().resolve()) if todo and spec.executor != "serial" and local else None
    try:
        if todo:
            executors.RUNNERS[spec.executor](job, todo, on_record, workers=spec.workers, scheduler=spec.scheduler,
                                             context=context, chunk=spec.chunk, scratch=scratch, pool=pool)
    finally:
        if bar is not None:
            bar.close()
    by_id = {**keep, **fresh}
    rows = []
    for t in tasks:
        r = dict(by_id[t.run_id])
        r["run"] = t.index
        rows.append(r)
    try:
        files = store.write_table(rows, param_cols, names)
        if spec.plots:
            units = {ref: (v[2] or "") for ref, v in tgt.variables.items()}
            units = {**{c: units.get(c) for c in param_cols}, **{m.name: m.unit(units) for m in ms}}
            files += store.plot(rows, param_cols, names, units)
    except OSError as e:
        raise SweepAborted(f"{e.filename or store.out}: {e.strerror or e}; every run is journalled in "
                           f"{store.journal}") from None
    return SweepResult(rows, ran, skipped, store.out, files, time.perf_counter() - t0, store.repaired)
