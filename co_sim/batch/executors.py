"""Executors of a sweep: ``serial`` (this process), ``processes`` (``ProcessPoolExecutor``)
and ``dask`` (a scheduler address, or a ``LocalCluster`` started for the sweep).

Each is called as ``RUNNERS[name](job, tasks, on_record, ...)`` and hands every finished run's
record to ``on_record``; a worker process that dies is found out and its run recorded as
failed (see the package docstring).
"""

from __future__ import annotations

import logging
import os
from collections import deque
from pathlib import Path

from .worker import Task, run_task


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
    from .worker import release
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


def _noop():
    return None


def prestart(job, n, context=None, scratch=None):
    """A pool of n worker processes for job, started now: each loads the target
    (``worker.init_worker``) while the sweep's process still makes the tasks; the ``processes``
    executor takes it (``pool=``)."""
    from concurrent.futures import ProcessPoolExecutor

    from .worker import init_worker
    ex = ProcessPoolExecutor(n, mp_context=mp_context(context), initializer=init_worker,
                             initargs=(job, None, scratch, os.getpid()))
    ex.co_sim_workers = n
    for _ in range(n):   # one process per submit while none is idle
        ex.submit(_noop)
    return ex


def _pool(job, queue, n, ctx, on_record, suspects, chunker, scratch=None, pool=None) -> None:
    """Run tasks from queue on an n-process pool until it is empty or the pool breaks.

    Runs go in chunks (``chunker``). When a worker dies every chunk in flight fails with
    BrokenProcessPool; their runs go to suspects (the runs of a chunk that had finished
    before are lost with it and run again). With n == 1 and one run in flight (isolation)
    the run in flight is the one that killed it.
    """
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    from .worker import init_worker, run_chunk
    isolate = n == 1 and queue is suspects
    limit = 1 if isolate else n + 1
    ex = pool if pool is not None else ProcessPoolExecutor(n, mp_context=ctx, initializer=init_worker,
                                                           initargs=(job, None, scratch, os.getpid()))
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


def mp_context(context=None):
    """The start method's context; the forkserver is started at once, so that it imports the
    worker's modules while this process still reads the target. The forkserver and the
    workers die with this process (``_forkserver``, ``worker.init_worker``)."""
    import multiprocessing as mp
    from multiprocessing.context import BaseContext
    if isinstance(context, BaseContext):
        return context
    if context is None:
        context = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
    ctx = mp.get_context(context)
    if context == "forkserver":
        os.environ["CO_SIM_SWEEP_MAIN"] = str(os.getpid())
        ctx.set_forkserver_preload(["co_sim.batch._forkserver", "co_sim.batch.worker", "co_sim.ssp", "fmpy"])
        from multiprocessing import forkserver
        forkserver.ensure_running()
    return ctx


def _processes(job, tasks, on_record, workers=None, context=None, chunk=None, scratch=None, pool=None, **_):
    ctx = mp_context(context)
    workers = int(workers or cores())
    chunker = _Chunker(chunk, workers)
    pending, suspects = deque(tasks), deque()
    if pool is not None and getattr(pool, "co_sim_workers", None) != min(workers, len(pending)):
        pool.shutdown(wait=True, cancel_futures=True)
        pool = None
    while pending or suspects:
        if suspects:  # one at a time in a fresh process, to find the run that kills its worker
            _pool(job, suspects, 1, ctx, on_record, suspects, chunker, scratch)
        else:
            _pool(job, pending, min(workers, len(pending)), ctx, on_record, suspects, chunker, scratch, pool)
            pool = None   # shut down by _pool


DASK_STALL_S = 60.0   # no task of the sweep finished for this long [s]: is the own cluster short of workers?
DASK_REBUILDS = 3     # times the own cluster is started anew when it lost workers for good
DASK_CLOSE_S = 30     # timeout of closing the client and the cluster [s]


def _dask_cluster(n: int, scratch=None):
    """A LocalCluster of n one-thread worker processes for the sweep, and its client.

    One task per worker process, and a task whose worker dies fails at once (the sweep
    retries, ``_dask_killed``); no sampling of the run's stack every 10 ms (profiler) nor of
    the GIL every 1 ms (they cost the runs CPU time)."""
    import dask
    from distributed import Client, LocalCluster

    from .dask import ScratchPlugin
    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.scheduler.worker-saturation": 1.0,
                          "distributed.worker.profile.enabled": False,
                          "distributed.admin.system-monitor.gil.enabled": False}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=int(os.environ.get("CO_SIM_DASK_LOG", logging.CRITICAL)))
        client = Client(cluster)
    if scratch is not None:   # our own workers extract into the sweep's folder
        client.register_plugin(ScratchPlugin(scratch))
    return cluster, client


def _dask_close(client, cluster) -> None:
    """Close the client and (if the sweep started it) the cluster, each within DASK_CLOSE_S."""
    try:
        client.close(timeout=DASK_CLOSE_S)
    except Exception:
        pass
    if cluster is not None:
        try:
            cluster.close(timeout=DASK_CLOSE_S)
        except Exception:
            pass


DASK_ALONE_DEATHS = 2   # deaths of its worker while a run runs alone before it is failed


def _dask_killed(batch, alone, error, suspects, alone_deaths) -> list[dict]:
    """What a Dask task whose worker died (KilledWorker) leaves: the records of runs to fail now.

    The scheduler fails every task *assigned* to a dead worker, not just the one it was
    running (dask/distributed#5234), so a task's KilledWorker does not say which of its runs,
    nor even whether one of them, killed the worker. Its runs become suspects, run again one
    at a time with nothing else of the sweep in flight; a run is failed only when its worker
    died DASK_ALONE_DEATHS times while it ran alone (once may be the worker's own death)."""
    if not alone:
        suspects.extend(batch)
        return []
    t = batch[0]
    alone_deaths[t.run_id] = alone_deaths.get(t.run_id, 0) + 1
    if alone_deaths[t.run_id] < DASK_ALONE_DEATHS:
        suspects.appendleft(t)
        return []
    return [_failed(t, f"worker process died while running this run, {alone_deaths[t.run_id]} times while it "
                       f"ran alone (Dask KilledWorker: {error})")]


def _dask(job, tasks, on_record, workers=None, scheduler=None, chunk=None, scratch=None, **_):
    from concurrent.futures import CancelledError

    import dask
    from distributed import Client, wait
    from distributed.scheduler import KilledWorker

    from .worker import release, run_chunk
    cluster, cluster_n, rebuilt, keep = None, 0, {"n": 0}, None
    if scheduler:
        client = Client(scheduler, timeout=30)
    else:
        # the LocalCluster closes for good a nanny whose worker has been gone for
        # lost-worker-timeout (15 s), read when the worker is removed: a worker killed again
        # and again by runs loses its nanny, then the sweep has no worker left (and a closing
        # worker fails the run it holds). The nanny restarts it; the cluster keeps its nannies.
        keep = dask.config.set({"distributed.deploy.lost-worker-timeout": "3650 days"})
        cluster_n = int(workers or cores())
        cluster, client = _dask_cluster(cluster_n, scratch)
    try:
        threads = sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()) or 1
        # our own workers read the archive where it is; remote ones get it scattered (again when
        # the workers holding it died: the tasks needing it are then cancelled)
        archive = None if cluster is not None else Path(job.path).read_bytes()
        data = [None if archive is None else client.scatter(archive, broadcast=True, hash=False)]
        lost = {"scatters": 0}
        tag = os.urandom(4).hex()
        chunker = _Chunker(chunk, threads)
        queue, futures = deque(tasks), {}
        # one task per worker thread at a time: chunks follow the run times
        window = threads
        suspects: deque = deque()          # runs of tasks whose worker died, to run again alone
        alone_deaths: dict[str, int] = {}  # run_id -> deaths of its worker while it ran alone

        def submit(batch, alone=False):
            key = f"co-sim-runs-{batch[0].run_id}-{len(futures) + len(queue)}-{os.urandom(3).hex()}-{tag}"
            f = client.submit(run_chunk, job, batch, data[0], key=key, pure=False)
            futures[f] = (batch, alone)

        def top_up():
            if suspects:   # isolation: one suspect, alone in the sweep, once the tasks in flight are done
                if not futures:
                    if cluster is not None:   # not onto a worker the nanny is still restarting
                        try:
                            client.wait_for_workers(cluster_n, timeout=DASK_STALL_S)
                        except Exception:
                            pass
                    submit([suspects.popleft()], alone=True)
                return
            while queue and len(futures) < window:
                submit([queue.popleft() for _ in range(chunker.size(len(queue)))])

        top_up()
        while futures:
            try:
                fin, _ = wait(list(futures), timeout=DASK_STALL_S, return_when="FIRST_COMPLETED")
            except TimeoutError:
                fin = ()
            except CancelledError:   # futures whose scattered archive was lost: handled below
                fin = [f for f in futures if f.done()]
            if not fin:
                if cluster is not None and len(client.scheduler_info()["workers"]) < cluster_n:
                    # a nanny that failed to restart its worker leaves the sweep waiting for ever:
                    # the tasks in flight go back (nothing of them is blamed) to a new cluster
                    rebuilt["n"] += 1
                    if rebuilt["n"] > DASK_REBUILDS:
                        raise RuntimeError(f"the Dask LocalCluster lost its workers {rebuilt['n']} times "
                                           f"and they did not come back within {DASK_STALL_S:g} s")
                    for batch, alone in reversed(list(futures.values())):
                        (suspects.extendleft if alone else queue.extendleft)(reversed(batch))
                    futures.clear()
                    _dask_close(client, cluster)
                    cluster, client = _dask_cluster(cluster_n, scratch)
                    top_up()
                continue
            for f in fin:
                batch, alone = futures.pop(f)
                try:
                    recs = f.result()
                except KilledWorker as e:
                    recs = _dask_killed(batch, alone, e, suspects, alone_deaths)
                except CancelledError as e:
                    if archive is not None and lost["scatters"] < 10:
                        lost["scatters"] += 1
                        data[0] = client.scatter(archive, broadcast=True, hash=False)
                        submit(batch, alone)
                        f.release()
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
        _dask_close(client, cluster)
        if keep is not None:
            keep.__exit__(None, None, None)


RUNNERS = {"serial": _serial, "processes": _processes, "dask": _dask}
