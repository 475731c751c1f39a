"""``co-sim sweep``: the command line over :func:`co_sim.batch.sweep`.

Library errors name SweepSpec fields (``runs``, ``grid``, ...); here they are worded with the
flags that set them (``--runs``, ``--param``, ...). Exit status: 0 all runs ok, 1 some runs
failed or the sweep was stopped (its results so far are kept), 2 bad input.
"""

from __future__ import annotations

import argparse
import math
import re
import sys

import numpy as np

from ..fmu import FmuError
from .executors import TASK_SECONDS
from .metrics import METRIC_FUNCS, METRIC_HELP
from .run import sweep
from .spec import DISTRIBUTIONS, MAX_RUNS, SweepError
from .store import SweepAborted

# SweepSpec field -> the flag that sets it
FLAGS = {"target": "TARGET", "grid": "--param", "constants": "--param", "samples": "--sample", "runs": "--runs N",
         "seed": "--seed", "seed_param": "--seed-param", "metrics": "--metric", "record": "--record",
         "stop": "--stop", "step": "--step", "start": "--start", "algorithm": "--algorithm",
         "scheduler": "--scheduler", "workers": "--workers", "chunk": "--chunk", "out": "--out",
         "max_runs": "--max-runs", "retry_failed": "--retry-failed"}


def flag_message(e: SweepError) -> str:
    """e's message with the first use of each field it names replaced by its flag."""
    msg = str(e)
    for name in ([e.field] if e.field else []) + list(e.mentions):
        if name in FLAGS:
            msg = re.sub(rf"(?<![\w.'-]){re.escape(name)}(?![\w.'-])", FLAGS[name], msg, count=1)
    return msg


def _split_ref(text: str, option: str) -> tuple[str, str]:
    ref, eq, spec = text.partition("=")
    if not eq or not ref.strip() or not spec.strip():
        raise SweepError(f"{option} {text!r}: expected NAME=SPEC")
    return ref.strip(), spec.strip()


def _num(x: str):
    """An integer literal as an int (exact beyond 2**53), else a float."""
    try:
        return int(x)
    except ValueError:
        return float(x)


def parse_grid(text: str, max_count: int = MAX_RUNS) -> tuple[str, list]:
    """``instance.name=start:stop:count`` (inclusive, evenly spaced; count <= max_count),
    ``=a,b,c`` or ``=value``."""
    ref, spec = _split_ref(text, "--param")
    try:
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) != 3:
                raise ValueError
            a, b, n = float(parts[0]), float(parts[1]), parts[2]
            if not n.strip().isdigit() or int(n) < 1:
                raise SweepError(f"--param {text!r}: count {n!r} must be an integer >= 1")
            if int(n) > max_count:
                raise SweepError(f"--param {text!r}: count {int(n)} is more than --max-runs {max_count} runs")
            vals = np.linspace(a, b, int(n)).tolist()
        else:
            vals = [_num(x) for x in spec.split(",")]
    except SweepError:
        raise
    except ValueError:
        raise SweepError(f"--param {text!r}: expected {ref}=START:STOP:COUNT, {ref}=V1,V2,... or "
                         f"{ref}=VALUE with numbers") from None
    if not all(isinstance(v, int) or math.isfinite(v) for v in vals):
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


def main(argv=None) -> int:
    funcs = "; ".join(METRIC_HELP[f] for f in METRIC_FUNCS)
    p = argparse.ArgumentParser(
        prog="co-sim sweep", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Grid sweep or seeded Monte Carlo over the parameters of an SSP system or one FMU.",
        epilog=f"metric functions: {funcs}.\n\nExit status: 0 all runs ok, 1 some runs failed or the sweep "
               "stopped (what it ran is kept in --out), 2 bad input (nothing run).")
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
    p.add_argument("--max-runs", type=int, default=MAX_RUNS,
                   help="refuse a sweep of more runs than this (default: %(default)s)")
    p.add_argument("--retry-failed", action="store_true", help="rerun the failed runs found in --out")
    p.add_argument("--no-signals", action="store_true", help="do not keep the per-run signal files")
    p.add_argument("--signals-format", choices=["csv", "npy"], default="csv",
                   help="per-run signal files: csv (default) or npy (numpy arrays, the same values, faster)")
    p.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    executor = "dask" if (a.scheduler or a.dask) else "serial" if a.serial else "processes"
    try:
        grid = dict(parse_grid(x, max(1, a.max_runs)) for x in a.param)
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
                    seed_param=a.seed_param, signals=not a.no_signals, signals_format=a.signals_format,
                    plots=not a.no_plots,
                    retry_failed=a.retry_failed, progress=not a.no_progress, chunk=a.chunk,
                    max_runs=a.max_runs)
    except SweepError as e:
        print(f"co-sim sweep: {flag_message(e)}", file=sys.stderr)
        return 2
    except (ValueError, FileNotFoundError, FmuError) as e:   # UnsafeArchive, SystemDefinitionError, ...
        print(f"co-sim sweep: {e}", file=sys.stderr)
        return 2
    except SweepAborted as e:
        print(f"co-sim sweep: stopped: {e}", file=sys.stderr)
        return 1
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
