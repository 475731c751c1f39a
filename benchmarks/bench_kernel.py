"""The compiled stepping kernel on the native reference system, against the other masters.

    python benchmarks/bench_kernel.py [--stop 60] [--step 1e-3] [--fmi 2 3] [--skip libcosim ecos]

Each master steps the same native FMUs (``wmr_fmu.apps.demo.reference_system``: 11 instances,
Jacobi) in this process's run, one after another: co_sim with the kernel, co_sim's Python
loop, libcosim (libcosimpy, from the exported SSP), ecos (ecospy, the same SSP, in a child
process, recorder off), and the bare C loop: the kernel's own operation list run with no
recording and no master around it, i.e. only the FMU calls (the physical limit). Prints the
wall time per step and the ratios against the targets; also checks kernel == Python loop bit
for bit.

    python benchmarks/bench_kernel.py --realtime-only [--robots 10] [--rt-stop 10] [--rt-mode one threads]
        [--tolerance 0] [--priority 50 | --priority 0] [--no-mlock]

The real-time target: ``--robots`` reference systems paced to the wall clock at 1 kHz, either in
one system stepped by one thread (``one``) or as one system per thread (``threads``). A step is
a deadline miss when it ends more than ``--tolerance`` (default 0: any lateness) after its
deadline, start + (k + 1) h; printed per mode: misses (also as they would count at a 100 us
tolerance), lateness p50/p99/worst, pacing jitter p99 (when each step started after its start
time: the sleep's and spin's error), what became of SCHED_FIFO/mlockall, and the share of CPU
time the hypervisor stole (/proc/stat) and the load average during the run.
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


def _cpu():
    with open("/proc/stat") as f:
        v = [int(x) for x in f.readline().split()[1:9]]
    return sum(v), v[7]


def realtime_modes(fmus, robots, stop, step, mode, tolerance, priority, mlock):
    """Pacing of ``robots`` reference systems: one system in one thread, or one per thread."""
    import threading

    from co_sim import kernel
    from co_sim.system import System
    from wmr_fmu.apps import demo
    os.environ["CO_SIM_KERNEL"] = "1"
    old = kernel.configure(tolerance=tolerance, priority=priority, lock_memory=mlock)
    try:
        if mode == "one":
            s = System("fleet")
            for k in range(robots):
                demo.reference_system(fmus, prefix=f"r{k}_", system=s)
            sims = [s.build("jacobi")]
        else:
            sims = [demo.reference_system(fmus).build("jacobi") for _ in range(robots)]
        infos = [None] * len(sims)

        def go(i):
            sims[i].run(stop=stop, step=step, realtime=True)
            assert sims[i].kernel_used
            infos[i] = kernel.last_run()
        c0 = _cpu()
        threads = [threading.Thread(target=go, args=(i,)) for i in range(len(sims))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        c1 = _cpu()
    finally:
        kernel.configure(**old)
    late = np.concatenate([i["lateness"] for i in infos])
    wake = np.concatenate([i["wake"] for i in infos])
    steal = (c1[1] - c0[1]) / max(1, c1[0] - c0[0])
    return {"steps": len(late), "misses": sum(i["misses"] for i in infos), "misses_100us": int(np.sum(late > 100e-6)),
            "p50": float(np.percentile(late, 50)), "p99": float(np.percentile(late, 99)), "worst": float(late.max()),
            "jitter_p99": float(np.percentile(wake, 99)), "notes": sorted({n for i in infos for n in i["notes"]}),
            "steal": steal, "threads": len(sims)}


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
    ap.add_argument("--realtime-only", action="store_true", help="only the real-time target (modes below)")
    ap.add_argument("--rt-mode", nargs="*", default=["one", "threads"], choices=["one", "threads"])
    ap.add_argument("--tolerance", type=float, default=0.0, help="deadline-miss tolerance [s] (default 0)")
    ap.add_argument("--priority", type=int, default=50,
                    help="SCHED_FIFO priority of the pacing thread(s), 0: the default scheduler (default: %(default)s; "
                         "refused without the privilege, which is printed)")
    ap.add_argument("--no-mlock", dest="mlock", action="store_false", help="no mlockall during the run")
    a = ap.parse_args(argv)
    if a.realtime_only:
        from wmr_fmu.apps import demo
        from wmr_fmu.native.build import build_native
        fmus = {p.stem: p for p in build_native(list(demo.FMU_NAMES), 2)}
        print(f"real time: {a.robots} reference systems (native FMI 2) at {1 / a.step:g} Hz for {a.rt_stop:g} s; "
              f"{os.cpu_count()} CPUs, load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}; miss: a step "
              f"ending more than {1e6 * a.tolerance:g} us after its deadline", flush=True)
        for mode in a.rt_mode:
            r = realtime_modes(fmus, a.robots, a.rt_stop, a.step, mode, a.tolerance, a.priority, a.mlock)
            share = r["misses"] / r["steps"]
            print(f"  {mode:<7} ({r['threads']} thread{'s' if r['threads'] > 1 else ''}): {r['misses']} of {r['steps']} "
                  f"deadlines missed ({100 * share:.3f} %, target <= 0.1 %: {'met' if share <= 1e-3 else 'NOT met'}; "
                  f"{100 * r['misses_100us'] / r['steps']:.3f} % at a 100 us tolerance); lateness p50 "
                  f"{1e6 * r['p50']:.1f} us, p99 {1e6 * r['p99']:.1f} us, worst {1e3 * r['worst']:.3f} ms; pacing "
                  f"jitter p99 {1e6 * r['jitter_p99']:.1f} us; {', '.join(r['notes']) or 'default scheduler'}; "
                  f"steal {100 * r['steal']:.1f} %, load average {os.getloadavg()[0]:.2f}", flush=True)
        return 0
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
