"""Per-step cost of each native FMU against its pythonfmu twin, in one run.

For every FMU with a native implementation (``wmr_fmu.native.build.native_names``),
both backends are built from the same catalog definition and stepped with the
definition's default parameters and constant inputs:

- in the C host (``fmus/_native/host/wmr_host.c``): doStep timed inside the
  host process, no Python in the loop (the pythonfmu twin gets libpython
  preloaded, which it needs);
- through fmpy (Python calling doStep via ctypes), the way a Python master does.

Then, if the co-simulation reference system's FMUs all exist natively, the
reference system of ``co_sim`` with native vs pythonfmu FMUs (wall time).
Target: native doStep at least 50x cheaper in the C host.

    python benchmarks/bench_native.py              # default sizes (~1 min)
    python benchmarks/bench_native.py --quick      # smoke run
    python benchmarks/bench_native.py --fmi 3 --json out.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

TARGET = 50.0


def _fmpy_ns_per_step(path, n, h, values):
    from wmr_fmu.native.replay import Fmu

    f = Fmu(path)
    f.start()
    f.set(values)
    f.exit_init()
    step = f.fmu.doStep
    t = 0.0
    t0 = time.perf_counter()
    for _ in range(n):
        step(t, h)
        t += h
    wall = time.perf_counter() - t0
    f.stop()
    return 1e9 * wall / n


def _inputs(defn):
    """Non-trivial constant inputs: 1.0 + 0.25 k for the k-th Real input."""
    return {v.name: 1.0 + 0.25 * k for k, v in enumerate(defn.inputs) if v.type == "Real"}


def bench(names, fmi, n_native, n_python, h=1e-3, log=print):
    from wmr_fmu import build as pybuild
    from wmr_fmu.native import build as nbuild
    from wmr_fmu.native.host import build_host, libpython, run_host

    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_native_") as tmp:
        tmp = Path(tmp)
        host = build_host(tmp)
        native = {p.stem: p for p in nbuild.build_native(names, (fmi,), tmp / "native")}
        python = {p.stem: p for p in pybuild.build(names, fmi=(fmi,), out=tmp / "python")}
        for name in names:
            defn = nbuild.load(name)
            u = _inputs(defn)
            nat = run_host(host, native[name], n_native, h, u)
            py = run_host(host, python[name], n_python, h, u, preload=libpython(), strict=False)
            if py["exit_status"]:
                log(f"  note: the pythonfmu {name} FMI{fmi} host process crashed at exit (status "
                    f"{py['exit_status']:.0f}) after its timed steps completed")
            assert nat["python_in_process"] == 0.0
            f_nat = _fmpy_ns_per_step(native[name], n_native // 10, h, u)
            f_py = _fmpy_ns_per_step(python[name], n_python, h, u)
            row = dict(name=name, fmi=fmi, host_native_ns=nat["ns_per_step"], host_python_ns=py["ns_per_step"],
                       host_ratio=py["ns_per_step"] / nat["ns_per_step"],
                       fmpy_native_ns=f_nat, fmpy_python_ns=f_py, fmpy_ratio=f_py / f_nat)
            rows.append(row)
            log(f"{name:22s} FMI{fmi}  C host: native {row['host_native_ns']:9.0f} ns  python "
                f"{row['host_python_ns']:10.0f} ns  x{row['host_ratio']:7.0f} | fmpy: native "
                f"{row['fmpy_native_ns']:7.0f} ns  python {row['fmpy_python_ns']:9.0f} ns  x{row['fmpy_ratio']:5.1f}")
    return rows


def bench_cosim(stop, step, log=print):
    """The co_sim reference system with pythonfmu vs native FMUs; None if not available natively."""
    import numpy as np

    try:
        from wmr_fmu.apps.demo import FMU_NAMES, reference_fmus, reference_system
    except ImportError:
        log("co_sim reference system: wmr_fmu.apps.demo has no reference_fmus/reference_system yet, skipped")
        return None
    from wmr_fmu.native.build import build_native, native_names

    missing = [n for n in FMU_NAMES if n not in native_names()]
    if missing:
        log(f"co_sim reference system: no native {', '.join(missing)} yet, skipped")
        return None
    build_native(list(FMU_NAMES), (2,))  # into fmus/dist/native, where reference_fmus looks
    out, res = {}, {}
    for native in (False, True):
        key = "native" if native else "python"
        res[key] = reference_system(reference_fmus(fmi=2, native=native)).run(stop=stop, step=step,
                                                                              algorithm="jacobi")
        out[key] = res[key].wall_time
    out["ratio"] = out["python"] / out["native"]
    sig = ["robot.x", "robot.y", "robot.phi"]
    out["max_pose_difference"] = max(float(np.max(np.abs(res["native"][s] - res["python"][s]))) for s in sig)
    log(f"co_sim reference system, {stop} s at {step} s: python FMUs {out['python']:.3f} s, "
        f"native FMUs {out['native']:.3f} s, x{out['ratio']:.1f}; max pose difference "
        f"{out['max_pose_difference']:.2e}")
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("names", nargs="*", help="FMUs (default: every native one)")
    p.add_argument("--fmi", type=int, choices=(2, 3), action="append", help="FMI version (default: 2 and 3)")
    p.add_argument("--quick", action="store_true", help="small step counts (smoke test)")
    p.add_argument("--json", help="write the rows to this file")
    p.add_argument("--cosim-stop", type=float, default=2.0, help="simulated time of the co_sim run [s]")
    a = p.parse_args(argv)
    from wmr_fmu.native.build import native_names

    names = a.names or native_names()
    n_native, n_python = (20000, 500) if a.quick else (200000, 5000)
    rows = []
    for fmi in a.fmi or (2, 3):
        rows += bench(names, fmi, n_native, n_python)
    cosim = bench_cosim(0.2 if a.quick else a.cosim_stop, 1e-3)
    worst = min(r["host_ratio"] for r in rows)
    print(f"slowest native/python ratio in the C host: x{worst:.0f} (target x{TARGET:.0f}): "
          f"{'met' if worst >= TARGET else 'NOT met'}")
    if a.json:
        Path(a.json).write_text(json.dumps({"rows": rows, "cosim": cosim}, indent=2))
    return 0 if worst >= TARGET else 1


if __name__ == "__main__":
    sys.exit(main())
