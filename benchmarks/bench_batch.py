"""Batch co-simulation throughput: the same Monte Carlo serially, on local processes and on Dask.

N runs (--runs, default 200) of the reference system, seeded Monte Carlo over two robot
parameters, each run --stop seconds at --step. The reference system is the `wmr-fmu demo`
closed loop (``wmr_fmu.apps.demo.reference_system``: trajectory, PI, motors, dynamics, encoders,
odometry) when its FMUs are in the catalog, else a DiffDrive FMU on constant wheel speeds
(said in the output). Each executor runs the whole sweep end to end (loading, worker start-up
and each worker's first run, which extracts and instantiates, per-run signal files, table)
into its own folder; printed: wall time, runs per second, per-run wall and CPU time inside the
workers, the share of CPU time the hypervisor stole during the sweep (/proc/stat), and the
speed-up over serial. The three tables must agree run by run (same seed), which is checked.

The machine's own ceiling is measured in the same run, before and after the parallel sweeps:
a pure-Python CPU loop, once in one process and then in ``workers`` processes at once; the
ratio of the throughputs is what ``workers`` busy processes can get here at best. The target
is 0.8 x cores for processes; it is also put beside that ceiling.

The speed-up needs otherwise idle cores: with Linux autogroup scheduling every process of one
terminal session shares that session's CPU share, so while other sessions keep the cores busy
more worker processes do not get more CPU; on a VM the host may also take CPU time away
(steal) once both virtual CPUs are busy. The load average is printed before and after.

    python benchmarks/bench_batch.py                 # 200 runs
    python benchmarks/bench_batch.py --runs 40       # quicker

With ``--kernel``: issue 18's Monte Carlo target instead. --runs (default 1,000) runs of the
reference system of *native* FMUs (FMI 2, or --fmi 3), 1 s at 10 ms, on local processes, twice
or more in the same run: without the kernel (CO_SIM_KERNEL=0: the Python loop and per-run
set-up, as before issue 18, CSV signal files) and with it (the prepared fast path of
``co_sim.batch.prepared``: instances reset, not re-instantiated, the run stepped in C), with
CSV and with npy signal files. Printed: runs/s of each and the ratios; the metrics and every
signal value must be identical across the variants (checked, exit 1 if not).

    python benchmarks/bench_batch.py --kernel              # 1,000 runs per variant
    python benchmarks/bench_batch.py --kernel --runs 200   # quicker
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path


def reference(tmp: Path, stop: float | None, step: float | None):
    """(SSP path, samples, metrics, stop, step, description) of the reference system."""
    from co_sim.batch import Normal
    from co_sim.ssp import export_ssp
    try:
        from wmr_fmu.apps.demo import reference_fmus, reference_system
        import wmr_fmu.apps.demo as demo
        system = reference_system(reference_fmus(fmi=2))
        stop, step = stop or 1.0, step or getattr(demo, "STEP", 1e-2)
        samples = {"robot.m": Normal(8.0, 0.4), "robot.J": Normal(0.4, 0.02)}
        metrics = ["x=final(robot.x)", "y=final(robot.y)", "path=path_length(robot.x,robot.y)",
                   "odo_err=pose_error(odo_exact.x,odo_exact.y,robot.x,robot.y)", "tau_peak=absmax(motor_L.tau)"]
        what = f"wmr-fmu demo reference system ({len(system.instances)} FMU instances)"
    except Exception as e:  # the closed loop's FMUs are not in the catalog yet
        from co_sim.system import System
        from wmr_fmu.build import build
        fmu = build(["DiffDrive"], fmi=(2,))[0]
        system = System("diffdrive")
        system.add_fmu("robot", fmu, parameters={"omega_L": 8.0, "omega_R": 12.0})
        stop, step = stop or 5.0, step or 1e-2
        samples = {"robot.r": Normal(0.05, 0.002), "robot.L": Normal(0.3, 0.01)}
        metrics = ["x=final(robot.x)", "y=final(robot.y)", "path=path_length(robot.x,robot.y)"]
        what = f"DiffDrive FMU on constant wheel speeds (reference system unavailable: {str(e)[:120]})"
    ssp = export_ssp(system, tmp / "reference.ssp", step=step, stop=stop)
    return ssp, samples, metrics, stop, step, what


def _spin(n: int) -> float:
    """Seconds of wall time for n iterations of a pure-Python loop (no memory traffic)."""
    t0 = time.perf_counter()
    s = 0
    for i in range(n):
        s += i * i
    return time.perf_counter() - t0


def ceiling(workers: int, seconds: float = 1.5) -> float:
    """Throughput of ``workers`` processes running the CPU loop at once over one process alone."""
    import multiprocessing as mp
    n = int(2e6)
    while _spin(n) < seconds / 4:
        n *= 2
    n = int(n * seconds / max(_spin(n), 1e-3))
    with mp.get_context("fork").Pool(workers) as pool:
        pool.map(_spin, [1000] * workers)        # started
        one = min(_spin(n) for _ in range(2))
        many = max(pool.map(_spin, [n] * workers))
    return workers * one / many


class Steal:
    """Share of the CPU time the hypervisor stole while busy, from /proc/stat (None off Linux)."""

    def __enter__(self):
        self.a = self._read()
        return self

    def __exit__(self, *exc):
        self.b = self._read()

    @staticmethod
    def _read():
        try:
            with open("/proc/stat") as f:
                v = [int(x) for x in f.readline().split()[1:9]]
            return v[0] + v[1] + v[2], v[7]
        except (OSError, ValueError, IndexError):
            return None

    @property
    def share(self) -> float | None:
        if self.a is None or self.b is None or self.b[0] == self.a[0]:
            return None
        return (self.b[1] - self.a[1]) / (self.b[0] - self.a[0] + self.b[1] - self.a[1])


def split_first(rows):
    """(first runs of a worker: it extracted and instantiated; the later runs: reset instances)."""
    first = [r for r in rows if r["status"] == "ok" and not r.get("resets")]
    return first, [r for r in rows if r["status"] == "ok" and r.get("resets")]


def _mean(rows, key) -> float:
    return sum(r[key] for r in rows) / len(rows) if rows else float("nan")


def _ms(rows, key) -> str:
    return f"{_mean(rows, key) * 1e3:.1f}"


def _load() -> str:
    import os
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def kernel_mc(a) -> int:
    """Issue 18's target: runs/s of the same Monte Carlo on processes without and with the kernel."""
    import os

    import numpy as np

    from co_sim.batch import Normal, sweep
    from co_sim.batch.store import read_signals
    from co_sim.ssp import export_ssp
    from wmr_fmu.apps.demo import reference_fmus, reference_system
    stop, step = a.stop or 1.0, a.step or 1e-2
    with tempfile.TemporaryDirectory(prefix="bench_batch_k_") as tmp:
        tmp = Path(tmp)
        system = reference_system(reference_fmus(fmi=a.fmi, native=True))
        ssp = export_ssp(system, tmp / "reference.ssp", step=step, stop=stop)
        samples = {"robot.m": Normal(8.0, 0.4), "robot.J": Normal(0.4, 0.02)}
        metrics = ["x=final(robot.x)", "y=final(robot.y)", "path=path_length(robot.x,robot.y)",
                   "odo_err=pose_error(odo_exact.x,odo_exact.y,robot.x,robot.y)", "tau_peak=absmax(motor_L.tau)"]
        print(f"native FMI {a.fmi} reference system ({len(system.instances)} instances), {a.runs} runs of {stop} s "
              f"at {step} s, Monte Carlo over {', '.join(samples)} + encoder noise seed (enc_L.seed); processes, "
              f"{a.workers or 'all'} workers; load average {_load()}", flush=True)
        variants = [("without kernel (Python loop), csv", "0", "csv"), ("with kernel, csv", "1", "csv"),
                    ("with kernel, npy", "1", "npy")]
        old = os.environ.get("CO_SIM_KERNEL")
        got = {}
        try:
            for rep in range(a.repeat):
                for label, k, fmt in variants:
                    os.environ["CO_SIM_KERNEL"] = k
                    out = tmp / f"{k}{fmt}{rep}"
                    with Steal() as st:
                        t0 = time.perf_counter()
                        res = sweep(ssp, samples=samples, runs=a.runs, seed=2024, metrics=metrics, out=out,
                                    executor="processes", workers=a.workers, plots=False, progress=False,
                                    chunk=a.chunk, seed_param="enc_L.seed", signals_format=fmt)
                        wall = time.perf_counter() - t0
                    steal = "n/a" if st.share is None else f"{100 * st.share:.0f} %"
                    fast = sum(1 for r in res.rows if r.get("fast_runs"))
                    print(f"  [{rep + 1}] {label:<36} {wall:7.2f} s  {a.runs / wall:8.1f} runs/s  steal {steal}; "
                          f"{res.n_failed} failed, {fast} runs on the fast path", flush=True)
                    got.setdefault(label, []).append((a.runs / wall, res, out, fmt))
        finally:
            if old is None:
                os.environ.pop("CO_SIM_KERNEL", None)
            else:
                os.environ["CO_SIM_KERNEL"] = old
        print(f"load average at the end {_load()}")
        base_label = variants[0][0]
        ok = True
        ref = got[base_label][0]
        ref_metrics = [(r["run_id"], r["metrics"]) for r in ref[1].rows]
        for label, runs in got.items():
            for rate, res, out, fmt in runs:
                same = [(r["run_id"], r["metrics"]) for r in res.rows] == ref_metrics
                for r in res.rows[:: max(1, len(res.rows) // 50)]:   # 50 runs' signal files, every value
                    x = read_signals(ref[2] / "signals" / f"{r['run_id']}.csv").values
                    y = read_signals(out / "signals" / f"{r['run_id']}.{fmt}").values
                    same = same and x.shape == y.shape and x.tobytes() == y.tobytes()
                ok = ok and same and res.n_failed == 0
        def steady(res, key):   # per run inside the workers, their first runs (loading) left out
            _, rows = split_first(res.rows)
            return _mean(rows, key)
        for label, runs in got.items():
            per = [f"{1e3 * steady(r[1], 'wall_time_s'):.2f} ms wall, {1e3 * steady(r[1], 'cpu_time_s'):.2f} ms CPU"
                   for r in runs]
            print(f"{label:<36} per run in the workers (after each worker's first): {' / '.join(per)}")
        for label, runs in got.items():
            if label == base_label:
                continue
            ratios = [r[0] / b[0] for r, b in zip(runs, got[base_label])]
            cpu = [steady(b[1], "cpu_time_s") / steady(r[1], "cpu_time_s") for r, b in zip(runs, got[base_label])]
            print(f"ratio {label} / {base_label}: end to end {' '.join(f'{x:.1f}x' for x in ratios)} "
                  f"(target >= 20x: {'met' if min(ratios) >= 20 else 'NOT met'}); per-run CPU in the workers "
                  f"{' '.join(f'{x:.1f}x' for x in cpu)}")
        print(f"metrics and signal values identical across the variants: {ok}")
        return 0 if ok else 1


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, help="runs per executor (default: 200; 1000 with --kernel)")
    p.add_argument("--kernel", action="store_true", help="issue 18's Monte Carlo target: without vs with the kernel")
    p.add_argument("--fmi", type=int, default=2, choices=[2, 3], help="--kernel: FMI version of the native FMUs")
    p.add_argument("--repeat", type=int, default=1, help="--kernel: repeat the variants (noisy machine)")
    p.add_argument("--stop", type=float, help="simulated time per run [s]")
    p.add_argument("--step", type=float, help="communication step [s]")
    p.add_argument("--workers", type=int, help="processes (default: all cores)")
    p.add_argument("--skip", nargs="*", default=[], choices=["processes", "dask"])
    p.add_argument("--chunk", type=int, help="runs per task (default: automatic)")
    a = p.parse_args(argv)
    a.runs = a.runs if a.runs is not None else (1000 if a.kernel else 200)
    if a.runs < 1:
        p.error("--runs must be >= 1")
    if a.kernel:
        return kernel_mc(a)

    from co_sim.batch import cores as n_cores, sweep
    cores = n_cores()
    a.workers = a.workers or cores
    with tempfile.TemporaryDirectory(prefix="bench_batch_") as tmp:
        tmp = Path(tmp)
        ssp, samples, metrics, stop, step, what = reference(tmp, a.stop, a.step)
        print(f"{what}\n{a.runs} runs of {stop} s at {step} s, Monte Carlo over {', '.join(samples)}; "
              f"{cores} cores, {a.workers} workers; load average {_load()} (other processes share the cores)")
        results = {}
        executors = ["serial"] + [e for e in ("processes", "dask") if e not in a.skip]
        ceilings = []
        for ex in executors:
            if ex == "processes" or (ex == "dask" and "processes" in a.skip):
                ceilings.append(ceiling(a.workers))
            with Steal() as st:
                t0 = time.perf_counter()
                res = sweep(ssp, samples=samples, runs=a.runs, seed=2024, metrics=metrics, out=tmp / ex,
                            executor=ex, workers=None if ex == "serial" else a.workers, plots=False,
                            progress=sys.stderr.isatty(), chunk=a.chunk)
                wall = time.perf_counter() - t0
            first, steady = split_first(res.rows)
            results[ex] = (wall, res, steady)
            steal = "n/a" if st.share is None else f"{100 * st.share:.0f} %"
            print(f"{ex:<10} {wall:8.2f} s wall  {a.runs / wall:8.2f} runs/s  per run in the workers: "
                  f"{_ms(steady, 'wall_time_s')} ms wall, {_ms(steady, 'cpu_time_s')} ms CPU "
                  f"(+ {len(first)} first run(s) extracting/instantiating, {_ms(first, 'wall_time_s')} ms each); "
                  f"steal {steal} ({res.n_failed} failed)", flush=True)
        if len(executors) > 1:
            ceilings.append(ceiling(a.workers))
        print(f"load average at the end {_load()}")
        base = results["serial"][0]
        ref = [(r["run_id"], r["metrics"]) for r in results["serial"][1].rows]
        ceil = float("nan")
        if ceilings:
            ceil = sum(ceilings) / len(ceilings)
            print(f"machine ceiling, {a.workers} processes of a pure CPU loop / 1: "
                  f"{' and '.join(f'{c:.2f}x' for c in ceilings)} (before and after; mean {ceil:.2f}x)")
        for ex, (wall, res, steady) in results.items():
            if ex == "serial":
                continue
            same = [(r["run_id"], r["metrics"]) for r in res.rows] == ref
            ratio = base / wall
            runs_at_once = len({r["worker"] for r in res.rows})
            warm = runs_at_once * _mean(results["serial"][2], "wall_time_s") / _mean(steady, "wall_time_s")
            line = (f"speed-up {ex}/serial: {ratio:.2f}x end to end ({ratio / ceil:.0%} of the machine ceiling), "
                    f"{warm:.2f}x between first runs ({runs_at_once} workers x serial/{ex} wall per run)")
            if ex == "processes":
                target = 0.8 * min(cores, a.workers)
                line += (f"; target 0.8 x {min(cores, a.workers)} cores = {target:.2f}x: "
                         f"{'met' if ratio >= target else 'NOT met'}"
                         f"{'' if ratio >= target or ceil >= target else ' (above this machine ceiling now)'}")
            print(line + f"; metrics identical to serial: {same}")
            if not same:
                return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
