"""Co-simulation masters on the reference closed-loop system: co_sim vs fmpy.ssp vs libcosim.

Same FMUs, same SSP, same run: the reference system of ``wmr-fmu demo`` (Trajectory ->
two WheelSpeedPI -> two DCMotor -> DiffDriveDynamics -> two WheelEncoder -> three
DiffDriveOdometry) for --stop seconds at --step, Jacobi in all three masters.

Printed per master: wall time, real-time factor (simulated / wall), time per step, and the
master's own overhead per instance and step = (wall - the FMUs' own doStep time) /
(instances x steps). The doStep time is measured by a second co_sim run that times every
doStep call (same FMUs, same calls); co_sim's overhead is that run's wall time minus it, the
other masters' their wall time minus it. On a loaded machine the figures move between runs. Ratios are fmpy/co_sim and
libcosim/co_sim.

    python benchmarks/bench_cosim.py            # 60 s at 1 ms (about two minutes)
    python benchmarks/bench_cosim.py --quick    # 1 s at 1 ms, smoke test
    python benchmarks/bench_cosim.py --native   # native FMUs (fmus/dist/native), if built
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--stop", type=float, default=60.0, help="simulated time [s] (default: %(default)s)")
    p.add_argument("--step", type=float, default=1e-3, help="base step [s] (default: %(default)s)")
    p.add_argument("--quick", action="store_true", help="1 s of simulated time")
    p.add_argument("--native", action="store_true", help="use the native FMUs instead of pythonfmu")
    p.add_argument("--fmu-dir", help="take <Name>.fmu from this folder instead of the catalog build")
    p.add_argument("--skip", nargs="*", default=[], choices=["fmpy", "libcosim"], help="masters to skip")
    a = p.parse_args(argv)
    stop = 1.0 if a.quick else a.stop

    from wmr_fmu.apps.demo import FMU_NAMES, reference_fmus, reference_system

    if a.native:
        # the native catalog so far has the kinematic drives: DiffDrive's (v, omega) drive a Unicycle
        fmus = reference_fmus(fmi=2, native=True, names=("DiffDrive", "Unicycle"))
        cases = [("two native FMUs (DiffDrive -> Unicycle)", lambda: native_pair(fmus),
                  ["dd.x", "dd.y", "uni.x", "uni.y"])]
        try:
            ref = reference_fmus(fmi=2, native=True)
            cases.append(("reference system", lambda: reference_system(ref), REF_SIGNALS))
        except FileNotFoundError as e:
            print(f"reference system skipped: {e}")
    else:
        if a.fmu_dir:
            fmus = {n: Path(a.fmu_dir) / f"{n}.fmu" for n in FMU_NAMES + ("DiffDrive",)}
        else:
            fmus = reference_fmus(fmi=2)
            fmus.update(reference_fmus(fmi=2, names=("DiffDrive",)))
        cases = [("two-FMU system (Trajectory -> DiffDrive)", lambda: two_fmu_system(fmus),
                  ["robot.x", "robot.y", "robot.phi"]),
                 ("reference system", lambda: reference_system(fmus), REF_SIGNALS)]
    ok = True
    for title, factory, signals in cases:
        ok &= bench(title, factory, signals, stop, a)
    return 0 if ok else 1


REF_SIGNALS = ["robot.x", "robot.y", "robot.phi", "odo_exact.x", "odo_exact.y"]


def native_pair(fmus):
    from co_sim.system import System
    s = System("native_pair")
    s.add_fmu("dd", fmus["DiffDrive"], parameters={"omega_L": 8.0, "omega_R": 12.0})
    s.add_fmu("uni", fmus["Unicycle"])
    s.connect("dd.v", "uni.v")
    s.connect("dd.omega", "uni.omega")
    return s


def two_fmu_system(fmus):
    from co_sim.system import System
    from wmr_fmu.apps.demo import PATH, ROBOT
    s = System("two_fmus")
    s.add_fmu("traj", fmus["Trajectory"], parameters=dict(r=ROBOT["r"], L=ROBOT["b"], **PATH))
    s.add_fmu("robot", fmus["DiffDrive"], parameters=dict(r=ROBOT["r"], L=ROBOT["b"]))
    for side in "LR":
        s.connect(f"traj.omega_{side}_ref", f"robot.omega_{side}")
    return s


def bench(title, factory, signals, stop, a) -> bool:
    from co_sim.reference import run_fmpy_ssp, run_libcosim
    from co_sim.ssp import export_ssp

    system = factory()
    n_inst, n_steps = len(system.instances), int(round(stop / a.step))
    rows = {}
    with tempfile.TemporaryDirectory(prefix="bench_cosim_") as tmp:
        ssp = export_ssp(system, Path(tmp) / "system.ssp", step=a.step, stop=stop)
        res = system.run(stop=stop, step=a.step, algorithm="jacobi")
        rows["co_sim"] = res.wall_time
        # the FMUs' own doStep time, from a second run that times every doStep call
        prof = factory().run(stop=stop, step=a.step, algorithm="jacobi", profile=True)
        do_step = sum(v["do_step_s"] for v in prof.profile.values())
        calls = {n: (len(c.component._in), len(c.component._out)) for n, c in system.instances.items()}
        dev = None
        if "libcosim" not in a.skip:
            lt, lc, wall = run_libcosim(ssp, stop, a.step, signals)
            rows["libcosim"] = wall
            idx = {s: np.rint(lt[s] / a.step).astype(int) for s in signals}
            dev = max(float(np.max(np.abs(lc[s] - res[s][idx[s]]))) for s in signals)
        if "fmpy" not in a.skip:
            _, fp, wall = run_fmpy_ssp(ssp, stop, a.step, signals)
            rows["fmpy.ssp"] = wall

    print(f"\n== {title}: {n_inst} FMU instances ({'native' if a.native else 'pythonfmu'}, FMI 2), "
          f"{stop:g} s at {a.step:g} s = {n_steps} steps")
    if dev is not None:
        print(f"libcosim vs co_sim (Jacobi, same step): max |difference| over {', '.join(signals)} = {dev:.3g}")
    print(f"FMUs' own doStep time (co_sim profiling run): {do_step:.3f} s "
          f"= {do_step / (n_inst * n_steps) * 1e6:.2f} us per instance and step")
    print("batched FMI calls per instance and step in co_sim (set, get): "
          + ", ".join(f"{n} {i}+{o}" for n, (i, o) in calls.items()))
    print(f"{'master':<10} {'wall [s]':>9} {'RTF':>7} {'us/step':>9} {'overhead us/(inst*step)':>24} "
          f"{'time / co_sim':>14}")
    over = {}
    for name, wall in rows.items():
        # co_sim's own overhead from its profiling run (wall and doStep time of the same run);
        # the other masters' from their wall time minus that doStep time
        base = prof.wall_time if name == "co_sim" else wall
        over[name] = (base - do_step) / (n_inst * n_steps) * 1e6
        print(f"{name:<10} {wall:>9.3f} {stop / wall:>7.2f} {wall / n_steps * 1e6:>9.1f} {over[name]:>24.2f} "
              f"{wall / rows['co_sim']:>14.2f}")
    ok = True
    if "fmpy.ssp" in rows:
        r = over["fmpy.ssp"] / over["co_sim"]
        target = 5.0 if a.native else 1.5
        print(f"master overhead: fmpy.ssp / co_sim = {r:.2f} (target >= {target}), "
              f"wall time ratio {rows['fmpy.ssp'] / rows['co_sim']:.2f}: {'met' if r >= target else 'NOT met'}")
        ok &= r >= target
    if "libcosim" in rows:
        r = rows["libcosim"] / rows["co_sim"]
        print(f"libcosim / co_sim wall time = {r:.2f} (target >= 1): {'met' if r >= 1 else 'NOT met'}")
    return ok


if __name__ == "__main__":
    sys.exit(main())
