"""One-robot fast paths and FMU bytecode: each new path against its baseline, in the same run.

- odometry: ``EncoderOdometry.update`` of one robot (counts shape (n_wheels,), the fast path)
  against the same estimator fed a batch of one (shape (1, n_wheels), the numpy path), per drive;
- dynamics: ``step`` of one robot (state (n_state,)) against a batch of one, per model;
- FMU first instantiation: a fresh Python process extracts an FMU and instantiates it with
  fmpy (which imports the FMU's ~40 Python files); the FMU built with its bytecode against the
  same FMU built without (``build_fmu(..., pyc=False)``), median of --starts processes each.

Prints microseconds per call (milliseconds per start) of both paths and their ratio (baseline / new); the results of the
timed calls are checked bit-equal here (tests/test_fast_paths.py checks 1e-12 on random inputs).

    python benchmarks/bench_fast.py [--n 2000] [--starts 5] [--skip fmu]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _per_call(fn, n: int) -> float:
    """Best of three: microseconds per call of fn(i) over n calls."""
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for i in range(n):
            fn(i)
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return best


def odometry(n: int):
    from wmr_fmu.models.odometry import BicycleOdometry, DiffDriveOdometry, MecanumOdometry
    cases = {
        "DiffDriveOdometry": (lambda: DiffDriveOdometry(0.05, 0.3, 1024, 16), (3, 4), {}),
        "BicycleOdometry": (lambda: BicycleOdometry(1.2, 0.3, 1000, 12), (5,), {"alpha": 0.3}),
        "MecanumOdometry": (lambda: MecanumOdometry(0.05, 0.2, 0.15, 1000, 16), (3, 4, 5, 6), {}),
    }
    for name, (make, inc, aux) in cases.items():
        inc = np.array(inc)
        one, batch = make(), make()
        one.update(0 * inc, **aux)
        batch.update(0 * inc[None], **{k: np.array([v]) for k, v in aux.items()})
        baux = {k: np.array([v]) for k, v in aux.items()}
        t_new = _per_call(lambda i: one.update(i * inc, dt=0.01, **aux), n)
        t_old = _per_call(lambda i: batch.update((i * inc)[None], dt=0.01, **baux), n)
        assert np.array_equal(one.pose, batch.pose[0]) and np.array_equal(one.P, batch.P[0])
        yield f"odometry update {name}", t_old, t_new


def dynamics(n: int):
    from wmr_fmu.models import dynamics as dyn
    cases = {
        "DiffDriveDynamics n_sub=4": dyn.DiffDriveDynamics(8.0, 0.4, 0.05, 0.3, I_w=0.002, c_roll=0.5),
        "UnicycleDynamics n_sub=4": dyn.UnicycleDynamics(5.0, 0.3, c_v=0.7, c_omega=0.05),
        "TrackedDynamics n_sub=4": dyn.TrackedDynamics(60.0, 4.0, 0.12, 0.6, 0.8, n_sub=4),
        "BicycleDynamics rate n_sub=4": dyn.BicycleDynamics(150.0, 20.0, 1.1, 0.3, a=0.4, steering="rate"),
    }
    for name, model in cases.items():
        x = np.full(model.n_state, 0.1)
        u = [0.3 + 0.01 * k for k in range(len(model.inputs))]
        ub = [np.array([a]) for a in u]
        t_new = _per_call(lambda i: model.step(x, *u, T=0.01), n // 4)
        t_old = _per_call(lambda i: model.step(x[None], *ub, T=0.01), n // 4)
        assert np.array_equal(model.step(x, *u, T=0.01), model.step(x[None], *ub, T=0.01)[0])
        yield f"dynamics step {name}", t_old, t_new


_START = """
import os, sys, time, fmpy
from fmpy.fmi2 import FMU2Slave
t0 = time.perf_counter()
md = fmpy.read_model_description(sys.argv[1])
where = fmpy.extract(sys.argv[1])
fmu = FMU2Slave(guid=md.guid, unzipDirectory=where, modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="x")
fmu.instantiate()
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode(); fmu.exitInitializationMode()
fmu.doStep(0.0, 0.01)
print(time.perf_counter() - t0, flush=True)
fmu.terminate(); fmu.freeInstance()
os._exit(0)  # README: pythonfmu's library can corrupt the heap at interpreter exit
"""


def first_instantiation(starts: int, name: str = "DiffDriveDynamics"):
    from wmr_fmu import catalog
    from wmr_fmu.fmi.package import build_fmu
    with tempfile.TemporaryDirectory(prefix="bench_fast_") as tmp:
        paths = {pyc: build_fmu(catalog.get(name), 2, Path(tmp) / f"{name}_{int(pyc)}.fmu", pyc=pyc)
                 for pyc in (False, True)}
        times = {False: [], True: []}
        for _ in range(starts):  # interleaved, so load changes hit both alike
            for pyc, path in paths.items():
                out = subprocess.run([sys.executable, "-c", _START, str(path)], capture_output=True,
                                     text=True, check=True)
                times[pyc].append(float(out.stdout.strip().splitlines()[-1]))
    med = {k: statistics.median(v) * 1e3 for k, v in times.items()}
    yield f"first instantiation {name} FMU (fresh process)", med[False], med[True]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=2000, help="calls per timing (default: %(default)s)")
    p.add_argument("--starts", type=int, default=5, help="fresh processes per FMU variant (default: %(default)s)")
    p.add_argument("--skip", nargs="*", default=[], choices=["odometry", "dynamics", "fmu"])
    a = p.parse_args(argv)
    print(f"{'':58s} {'baseline':>12s} {'new':>12s} {'ratio':>7s}")
    groups = {"odometry": lambda: odometry(a.n), "dynamics": lambda: dynamics(a.n),
              "fmu": lambda: first_instantiation(a.starts)}
    for key, gen in groups.items():
        if key in a.skip:
            continue
        for what, old, new in gen():
            unit = "ms" if what.startswith("first") else "us"
            print(f"{what:58s} {old:10.1f}{unit} {new:10.1f}{unit} {old / new:6.2f}x", flush=True)


if __name__ == "__main__":
    main()
