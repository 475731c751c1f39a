"""Batch co-simulation: grid sweeps and seeded Monte Carlo over the parameters of an SSP system or
of a single FMU, on local processes (default), serially, or on Dask.

>>> res = sweep("system.ssp", grid={"robot.r": np.linspace(0.04, 0.06, 5)},
...             metrics=["err=distance(robot.x,robot.y,1.0,0.0)", "absmax(motor_L.tau)"], out="out/sweep")
>>> res = sweep("system.ssp", samples={"robot.m": Normal(8.0, 0.5)}, runs=100, seed=1,
...             executor="dask", scheduler="tcp://10.0.0.5:8786", out="out/mc")

What a sweep is: :class:`SweepSpec` (``sweep(spec)`` or ``sweep(target, **fields)``), refused
(:class:`SweepError`, naming the field and parameter) before any run if it cannot run: more
than ``max_runs`` runs, an experiment with more than ``MAX_STEPS`` steps, integer values
outside the variable's FMI range, ...

Modules: ``spec`` (SweepSpec, distributions), ``plan`` (lazy run plan, run ids), ``target``
(the .ssp/.fmu read once, checks against it), ``store`` (output folder), ``executors``,
``worker`` (runs in worker processes), ``metrics``, ``dask`` (worker plugin), ``run``
(``sweep``), ``cli`` (``co-sim sweep``).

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
- ``runs.jsonl``: the journal, one line per finished run, each written whole as runs finish;
  a sweep started again on the same folder skips the runs it already holds (``retry_failed``
  reruns the failed ones) after cutting off a torn last line; ``sweep.json``: what the folder
  is a sweep of (refused if it differs); ``.lock``: one sweep at a time; ``.scratch``: the
  workers' temporary files, removed at the end (or by the next sweep, after a kill).

Executors: ``serial``; ``processes`` (``ProcessPoolExecutor``, ``workers`` processes, default
all cores; each worker loads the target once in its initializer); ``dask`` (a scheduler
address, the archive scattered to its workers; or a ``LocalCluster`` of ``workers``
one-thread processes started for the sweep, reading the archive where it is). Runs go to the
workers in chunks (``chunk``; by default as many as take about ``TASK_SECONDS``, one for runs
longer than that). Workers on this machine write each run's signal file themselves and send
back only the row (metrics, status, times); workers of a scheduler given by address send the
signals back. Worker processes started for a sweep make their temporary folders in the
folder's ``.scratch``; the forkserver and the pool's workers die with the sweep's process.

A run that fails (FMU error status, an exception, a metric error) is recorded with its error;
a worker process that dies is found out and its run recorded as failed (processes: the runs
in flight when the pool broke, whole chunks, are rerun one at a time in a fresh process;
Dask: ``KilledWorker``, the runs of a chunk are run again one per task and a run once more
alone); the other runs finish.
"""

from .cli import main, parse_grid, parse_sample
from .executors import MAX_CHUNK, RUNNERS, TASK_SECONDS, _Chunker, cores
from .metrics import METRIC_FUNCS, METRIC_HELP, Metric, RunData
from .plan import Plan, fmu_seed, plan, run_id, sample_params
from .run import SweepResult, sweep
from .spec import DISTRIBUTIONS, EXECUTORS, MAX_RUNS, MAX_STEPS, LogNormal, Normal, SweepError, SweepSpec, Uniform
from .store import Store, SweepAborted
from .target import Target, load_target
from .worker import Job, Task

__all__ = ["sweep", "SweepSpec", "SweepResult", "SweepError", "SweepAborted", "Normal", "Uniform", "LogNormal",
           "Metric", "RunData", "plan", "Plan", "run_id", "parse_grid", "parse_sample", "main", "load_target",
           "MAX_RUNS", "MAX_STEPS", "EXECUTORS", "TASK_SECONDS", "MAX_CHUNK", "RUNNERS", "_Chunker", "cores",
           "METRIC_FUNCS", "METRIC_HELP", "fmu_seed", "sample_params", "DISTRIBUTIONS", "Store", "Target",
           "Job", "Task"]
