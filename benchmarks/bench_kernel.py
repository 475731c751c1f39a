"""The compiled stepping kernel on the native reference system, against the other masters.

    python benchmarks/bench_kernel.py [--stop 60] [--step 1e-3] [--fmi 2 3] [--skip libcosim ecos]

Each master steps the same native FMUs (``wmr_fmu.apps.demo.reference_system``: 11 instances,
Jacobi) in this process's run, one after another: co_sim with the kernel, co_sim's Python
loop, libcosim (libcosimpy, from the exported SSP), ecos (ecospy, the same SSP, in a child
process, recorder off), and the bare C loop: the kernel's own operation list run with no
recording and no master around it, i.e. only the FMU calls (the physical limit). Prints the
wall time per step and the ratios against the targets; also checks kernel == Python loop bit
for bit.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

ECOS = """
import ctypes, glob, json, sys, time
for lib in sorted(glob.glob(sys.prefix + "/lib/libtbb.so.12*")):
    ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
from ecospy import EcosSimulation
sim = EcosSimulation(ssp_path=sys.argv[1], step_size=float(sys.argv[2]))
sim.init(parameter_set="initialValues")
t0 = time.perf_counter()
sim.step_until(float(sys.argv[3]))
wall = time.perf_counter() - t0
x = sim.get_real("robot::x")
sim.terminate(); sim.free()
print(json.dumps({"wall": wall, "x": x}))
"""


def co_sim_run(fmus, stop, step, use_kernel):
    from wmr_fmu.apps import demo
    os.environ["CO_SIM_KERNEL"] = "1" if use_kernel else "0"
    sim = demo.reference_system(fmus).build("jacobi")
    res = sim.run(stop=stop, step=step)
    assert sim.kernel_used == use_kernel
    return res.wall_time, res  # the stepping loop only, as for the others (no instantiation)


def bare_loop(fmus, stop, step):
    """The FMU calls of the kernel's op list, nothing else: no recording, one C call, run in
    place of the kernel inside the master (after set-up, before terminate)."""
    from co_sim import kernel
    from wmr_fmu.apps import demo
    os.environ["CO_SIM_KERNEL"] = "1"
    lib, n, out = kernel.library(), int(round(stop / step)), {}
    rec = np.zeros((1, 1))

    def bare(program, z, recorder, *args, **kw):
        r = kernel.Run(k=0, n_steps=n, every=n + 1, row=0, rows=1 << 62, t0=0.0, h=step, peak=0.0)
        t0 = time.perf_counter()
        rc = lib.wmr_kernel_run(program.ops, program.n_ops, z.ctypes.data, rec.ctypes.data, 1, None, 0,
                                None, 0, ctypes.byref(r))
        out["wall"] = time.perf_counter() - t0
        assert rc == 0, rc
        return 0, 0.0, 0.0, np.zeros(0)
    orig, kernel.run = kernel.run, bare
    try:
        demo.reference_system(fmus).build("jacobi").run(stop=stop, step=step)
    finally:
        kernel.run = orig
    return out["wall"]


def realtime_fleet(fmus, robots, stop, step):
    """``robots`` reference systems in one system, paced to the wall clock at ``step``: deadline
    misses and the p99 of each step's lateness (from the recorded wall clock of each step)."""
    from co_sim.system import System
    from wmr_fmu.apps import demo
    os.environ["CO_SIM_KERNEL"] = "1"
    s = System("fleet")
    for k in range(robots):
        demo.reference_system(fmus, prefix=f"r{k}_", system=s)
    sim = s.build("jacobi")
    res = sim.run(stop=stop, step=step, realtime=True)
    assert sim.kernel_used
    late = np.maximum(sim.lateness, 0.0)
    return dict(res.realtime, p99=float(np.percentile(late, 99)), p50=float(np.percentile(late, 50))), len(s.instances)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stop", type=float, default=60.0)
    ap.add_argument("--step", type=float, default=1e-3)
    ap.add_argument("--fmi", type=int, nargs="*", default=[2, 3])
    ap.add_argument("--skip", nargs="*", default=[], choices=["libcosim", "ecos", "python", "realtime"])
    ap.add_argument("--robots", type=int, default=10, help="reference systems in the real-time run")
    ap.add_argument("--rt-stop", type=float, default=10.0, help="length of the real-time run [s]")
    a = ap.parse_args(argv)
    from co_sim.ssp import export_ssp
    from wmr_fmu.apps import demo
    from wmr_fmu.native.build import build_native
    n = int(round(a.stop / a.step))
    print(f"reference system, native FMUs, Jacobi, {a.stop:g} s at {a.step:g} s ({n} steps); "
          f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}")
    ok = True
    for fmi in a.fmi:
        paths = build_native(list(demo.FMU_NAMES), fmi)
        fmus = {p.stem: p for p in paths}
        rows = {}
        rows["co_sim kernel"], rk = co_sim_run(fmus, a.stop, a.step, True)
        if "python" not in a.skip:
            rows["co_sim Python loop"], rp = co_sim_run(fmus, a.stop, a.step, False)
            same = np.array_equal(np.asarray(rk.values[:rk.n_rows]), np.asarray(rp.values[:rp.n_rows]))
            print(f"FMI {fmi}: kernel == Python loop bit for bit: {same}")
            ok &= same
        rows["bare C loop"] = bare_loop(fmus, a.stop, a.step)
        with tempfile.TemporaryDirectory() as d:
            ssp = export_ssp(demo.reference_system(fmus), Path(d) / "ref.ssp", step=a.step, stop=a.stop)
            if "libcosim" not in a.skip and fmi == 2:  # libcosim 0.0.6 reads FMI 2 only
                from co_sim.reference import run_libcosim
                _, lc, rows["libcosim"] = run_libcosim(ssp, a.stop, a.step, ["robot.x"])
            if "ecos" not in a.skip:
                pr = subprocess.run([sys.executable, "-c", ECOS, str(ssp), str(a.step), str(a.stop)],
                                    capture_output=True, text=True, timeout=1800)
                if pr.returncode == 0:
                    rows["ecos"] = json.loads(pr.stdout.strip().splitlines()[-1])["wall"]
                else:
                    print(f"ecos failed: {pr.stderr.strip()[-300:]}")
        base = rows["co_sim kernel"]
        print(f"\nFMI {fmi}: {'master':<20} {'wall [s]':>9} {'us/step':>9} {'/ kernel':>9}")
        for k, v in rows.items():
            print(f"        {k:<20} {v:9.3f} {1e6 * v / n:9.2f} {v / base:9.2f}")
        targets = [("libcosim", 10.0, ">="), ("ecos", 5.0, ">="), ("co_sim Python loop", None, "")]
        for name, target, _ in targets:
            if name in rows and target:
                r = rows[name] / base
                print(f"        {name} / kernel = {r:.2f} (target >= {target:g}): {'met' if r >= target else 'NOT met'}")
        r = base / rows["bare C loop"]
        print(f"        kernel / bare C loop = {r:.2f} (target <= 3): {'met' if r <= 3 else 'NOT met'}")
    if "realtime" not in a.skip:
        paths = build_native(list(demo.FMU_NAMES), 2)
        rt, n_inst = realtime_fleet({p.stem: p for p in paths}, a.robots, a.rt_stop, a.step)
        share = rt["deadline_misses"] / rt["steps"]
        print(f"\nreal time: {a.robots} reference systems ({n_inst} native FMI 2 instances) at {1 / a.step:g} Hz "
              f"for {a.rt_stop:g} s: {rt['deadline_misses']} of {rt['steps']} deadlines missed ({100 * share:.3f} %, "
              f"target <= 0.1 %: {'met' if share <= 1e-3 else 'NOT met'}); lateness p50 {1e6 * rt['p50']:.1f} us, "
              f"p99 {1e6 * rt['p99']:.1f} us, worst {1e3 * rt['max_lateness_s']:.3f} ms; steal/load: "
              f"load average {os.getloadavg()[0]:.2f}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
